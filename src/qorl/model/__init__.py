"""qorl.model."""
