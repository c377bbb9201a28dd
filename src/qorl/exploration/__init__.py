"""qorl.exploration: action selection (Boltzmann, directed exploration, epsilon-greedy)."""
