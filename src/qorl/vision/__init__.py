"""qorl.vision."""
