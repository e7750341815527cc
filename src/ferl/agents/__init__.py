"""ferl.agents."""
