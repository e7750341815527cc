"""ferl.approximators."""
