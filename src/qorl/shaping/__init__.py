"""qorl.shaping."""
