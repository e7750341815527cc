"""What the approximator tests share: reference NumPy formulas, test states and the finite-difference
gradient. Plain NumPy, independent of ferl's kernels, so the tests compare the kernels against it."""

from __future__ import annotations

import numpy as np

#: The number of state nodes of the small test models.
N = 12
STATE_IDS = ["binary", "real", "zeros", "ones"]


def sigmoid(z):
    return 1.0 / (1.0 + np.exp(-z))


def states(n=N, seed=0):
    """A binary, a real-valued [0, 1], an all-zero and an all-one state."""
    rng = np.random.default_rng(seed)
    binary = (rng.random(n) < 0.5).astype(np.float64)
    real = rng.uniform(0.0, 1.0, n)
    real[rng.random(n) < 0.3] = 0.0
    return [binary, real, np.zeros(n), np.ones(n)]


def finite_difference(m, s, a, name, eps=1e-6):
    """Central differences of Q(s, a) = m.values(s)[a] with respect to every entry of ``m.params[name]``."""
    p = m.params[name]
    g = np.zeros_like(p)
    for ix in np.ndindex(p.shape):
        old = p[ix]
        p[ix] = old + eps
        up = m.values(s)[a]
        p[ix] = old - eps
        down = m.values(s)[a]
        p[ix] = old
        g[ix] = (up - down) / (2 * eps)
    return g
