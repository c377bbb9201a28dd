"""qorl.shaping: the potential-based transformed reward (in agents, or as a Gymnasium wrapper)."""
