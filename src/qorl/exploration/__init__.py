"""qorl.exploration."""
