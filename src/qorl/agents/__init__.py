"""qorl.agents."""
