"""ferl.experiments."""
