"""ferl.data."""
