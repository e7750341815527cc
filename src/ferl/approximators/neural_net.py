"""The NNRL baseline: a two-layer feedforward network with linear Q outputs (paper section 3, eq. 15).

Hidden nodes ``delta_k = sigma(sum_i w_ik s_i)`` (no biases, as in the paper's text), outputs
``Q(s, a) = sum_k w_ka delta_k``, with derivatives

    dQ/dw_ik = delta_k (1 - delta_k) w_ka s_i,      dQ/dw_ka = delta_k.          (eq. 15)
"""

from __future__ import annotations

import numpy as np

from ferl.approximators.base import PAPER_WEIGHT_INIT_STD, ActionValueFunction, Seed, State, as_sparse
from ferl.approximators.free_energy import sigmoid
from ferl.compiled import kernel


@kernel
def nn_hidden(W, idx, val, nnz, h):
    """Hidden activations delta_k of the sparse state ``(idx, val)[:nnz]``."""
    K = h.shape[0]
    for k in range(K):
        h[k] = 0.0
    for n in range(nnz):
        i = idx[n]
        s = val[n]
        for k in range(K):
            h[k] += W[i, k] * s
    for k in range(K):
        h[k] = sigmoid(h[k])


@kernel(inline="always")
def nn_action_value(V, h, a):
    """Q(s, a) = sum_k w_ka delta_k."""
    total = 0.0
    for k in range(h.shape[0]):
        total += V[k, a] * h[k]
    return total


class NeuralNetQ(ActionValueFunction):
    """Two-layer network action values of the NNRL baseline (eq. 15).

    Parameters
    ----------
    n_inputs, n_actions, n_hidden : int
        State nodes, Q outputs and sigmoid hidden nodes (K = 20 in the paper).
    seed : int or numpy Generator, optional
        Initialisation as in section 3 ("for all three methods"): input weights ``W`` ~ N(0, 0.001), output
        weights ``V`` ~ N(0, 1) (variances; see ``weight_init_std``).
    weight_init_std : float, default sqrt(0.001)
        Standard deviation of the initial W: 0.001 read as a variance (default) or, with 0.001, as the std.

    ``params`` holds the live arrays ``W`` (n_inputs x n_hidden) and ``V`` (n_hidden x n_actions).
    """

    kind = 1  # the kernel switch of ferl.agents.sarsa

    def __init__(
        self,
        n_inputs: int,
        n_actions: int,
        n_hidden: int = 20,
        seed: Seed = None,
        weight_init_std: float = PAPER_WEIGHT_INIT_STD,
    ) -> None:
        super().__init__(n_inputs, n_actions, n_hidden, seed)
        weight_init_std = self._check_nonnegative("weight_init_std", weight_init_std)
        rng = self._init_rng
        self.params = {
            "W": rng.normal(0.0, weight_init_std, (n_inputs, n_hidden)),
            "V": rng.normal(0.0, 1.0, (n_hidden, n_actions)),
        }

    def hidden(self, state: State, action: int | None = None) -> np.ndarray:
        """Hidden activations delta_k(s), shape (n_hidden,); they do not depend on the action."""
        if action is not None:
            self._check_action(action)
        idx, val = as_sparse(state, self.n_inputs)
        W = self.params["W"]
        h = np.empty(self.n_hidden)
        nn_hidden(W, idx, val, idx.size, h)
        return h

    def values(self, state: State) -> np.ndarray:
        """Q(s, a) for every action a, shape (n_actions,)."""
        h = self.hidden(state)
        return np.array([nn_action_value(self.params["V"], h, a) for a in range(self.n_actions)])

    def gradient(self, state: State, action: int) -> dict[str, np.ndarray]:
        """dQ(s, a)/dtheta of eq. 15, a dict shaped like ``params``."""
        action = self._check_action(action)
        idx, val = as_sparse(state, self.n_inputs)
        s = np.zeros(self.n_inputs)
        s[idx] = val
        h = self.hidden(state)
        V = self.params["V"]
        g_v = np.zeros_like(V, dtype=np.float64)
        g_v[:, action] = h
        return {"W": np.outer(s, h * (1.0 - h) * V[:, action]), "V": g_v}
