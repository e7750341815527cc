"""Learning agents: gradient-descent Sarsa(lambda) with softmax exploration (eq. 1-3, 7-14)."""

from ferl.agents.sarsa import DivergedError, SarsaLambda, temperature

__all__ = ["DivergedError", "SarsaLambda", "temperature"]
