"""qorl.experiments."""
