"""ferl.engine."""
