"""ferl.analysis."""
