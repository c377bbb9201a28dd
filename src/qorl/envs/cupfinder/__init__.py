"""qorl.envs.cupfinder."""
