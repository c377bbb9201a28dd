"""qorl.realtime."""
