"""qorl.planning."""
