"""Free-energy action values: Q(s, a) = -F(s, a) / Z (paper section 2.2, eq. 4-10).

A restricted Boltzmann machine with binary (or [0, 1]-valued) state nodes ``s``, one-hot action nodes ``a``
and K sigmoid hidden nodes. With ``h_k = sigma(z_k)`` and ``z_k = sum_i w_ik s_i + u_ak + b_k`` (eq. 5), the
free energy of eq. 4 collapses to

    -F(s, a) = sum_i b_i s_i + b_a + sum_k softplus(z_k),

because ``z h - (h log h + (1 - h) log(1 - h)) = log(1 + e^z)`` at ``h = sigma(z)``. The kernels below use
that closed form; the tests check it against eq. 4 written out and against brute-force enumeration of the 2^K
hidden configurations. ``Z = 1`` is plain FERL (Sallans & Hinton 2004), ``Z = sqrt(N_s)`` is scaled FERL.

The compiled kernels take the parameters as separate arrays so the learning engine can call them inside
its own compiled loop; :class:`FreeEnergyQ` is the Python face over the same kernels.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ferl.approximators.base import ActionValueFunction, as_sparse


@njit(cache=True, inline="always")
def softplus(z):
    """log(1 + e^z), stable for large |z|."""
    if z > 0.0:
        return z + math.log1p(math.exp(-z))
    return math.log1p(math.exp(z))


@njit(cache=True, inline="always")
def sigmoid(z):
    """Eq. 6, stable for large |z|."""
    if z >= 0.0:
        return 1.0 / (1.0 + math.exp(-z))
    ez = math.exp(z)
    return ez / (1.0 + ez)


@njit(cache=True)
def fe_state_terms(W, b_state, b_hidden, idx, val, nnz, E_w, E_bs, beta, x):
    """Action-independent part of the forward pass for the sparse state ``(idx, val)[:nnz]``.

    Writes ``x_k = sum_i w_ik s_i + b_k`` into ``x`` and returns ``sum_i b_i s_i``. The effective weights are
    ``W + beta * E_w`` and ``b_state + beta * E_bs`` (the lazy-trace representation of the learner, see
    ``ferl.agents.traces``); with ``beta == 0`` the trace arrays are not read and may be empty.
    """
    K = x.shape[0]
    for k in range(K):
        x[k] = b_hidden[k]
    bias = 0.0
    if beta == 0.0:
        for n in range(nnz):
            i = idx[n]
            s = val[n]
            bias += b_state[i] * s
            for k in range(K):
                x[k] += W[i, k] * s
    else:
        for n in range(nnz):
            i = idx[n]
            s = val[n]
            bias += (b_state[i] + beta * E_bs[i]) * s
            for k in range(K):
                x[k] += (W[i, k] + beta * E_w[i, k]) * s
    return bias


@njit(cache=True)
def fe_action_value(U, b_action, scale, x, bias, a):
    """Q(s, a) = -F(s, a) / Z from the state terms ``x`` and ``bias`` (eq. 4-6)."""
    total = bias + b_action[a]
    for k in range(x.shape[0]):
        total += softplus(x[k] + U[a, k])
    return total / scale


@njit(cache=True)
def fe_hidden(U, x, a, h):
    """Hidden activations h_k = sigma(z_k) for action ``a`` (eq. 5)."""
    for k in range(x.shape[0]):
        h[k] = sigmoid(x[k] + U[a, k])


@njit(cache=True)
def fe_value_and_hidden(U, b_action, scale, x, bias, a, h):
    """``fe_action_value`` and ``fe_hidden`` in one pass: one exponential per hidden node."""
    total = bias + b_action[a]
    for k in range(x.shape[0]):
        z = x[k] + U[a, k]
        if z > 0.0:
            e = math.exp(-z)
            total += z + math.log1p(e)
            h[k] = 1.0 / (1.0 + e)
        else:
            e = math.exp(z)
            total += math.log1p(e)
            h[k] = e / (1.0 + e)
    return total / scale


def free_energy_eq4(W, U, b_state, b_action, b_hidden, s, a):
    """Eq. 4 written out term by term (NumPy, dense), the reference for the compiled closed form."""
    a_vec = np.zeros(U.shape[0])
    a_vec[a] = 1.0
    h = 1.0 / (1.0 + np.exp(-(s @ W + a_vec @ U + b_hidden)))
    interaction = np.sum((s @ W) * h + (a_vec @ U) * h)
    entropy_terms = np.sum(h * np.log(h) + (1.0 - h) * np.log(1.0 - h))
    return -interaction - s @ b_state - a_vec @ b_action - b_hidden @ h + entropy_terms


class FreeEnergyQ(ActionValueFunction):
    """Action values as scaled negative free energy of an RBM, Q = -F/Z (eq. 4-10).

    Parameters
    ----------
    n_inputs : int
        Number of state nodes N_s (784 for the digit floor, 738 * (5 + G) + 3 for the robot task).
    n_actions : int
        Number of one-hot action nodes N_a.
    n_hidden : int, default 20
        Number of hidden nodes K (20 in all of the paper's experiments).
    scale : float or "sqrt_inputs", default 1.0
        The scaling factor Z. 1 is plain FERL; ``"sqrt_inputs"`` is the paper's scaled FERL, Z = sqrt(N_s).
    seed : int or numpy Generator, optional
        Initialisation as in section 3: W ~ N(0, 0.001) and U ~ N(0, 1) (variances, not standard
        deviations). The paper does not say how the biases b_i, b_j, b_k start; they start at 0 here
        (``bias_init_std`` > 0 draws them from N(0, bias_init_std^2) instead).
    bias_init_std : float, default 0.0
        Standard deviation of the Gaussian the three bias vectors are drawn from; 0 means all zeros.

    ``params`` holds the live arrays ``W`` (N_s x K), ``U`` (N_a x K), ``b_state`` (N_s), ``b_action`` (N_a)
    and ``b_hidden`` (K); the learner updates them in place.
    """

    kind = 0  # the kernel switch of ferl.agents.sarsa

    def __init__(self, n_inputs, n_actions, n_hidden=20, scale=1.0, seed=None, bias_init_std=0.0):
        super().__init__(n_inputs, n_actions, n_hidden, seed)
        self.scale = self._resolve_scale(scale, n_inputs)
        bias_init_std = self._check_nonnegative("bias_init_std", bias_init_std)
        rng = self._init_rng
        self.params = {
            "W": rng.normal(0.0, math.sqrt(0.001), (n_inputs, n_hidden)),
            "U": rng.normal(0.0, 1.0, (n_actions, n_hidden)),
            "b_state": rng.normal(0.0, bias_init_std, n_inputs) if bias_init_std else np.zeros(n_inputs),
            "b_action": rng.normal(0.0, bias_init_std, n_actions) if bias_init_std else np.zeros(n_actions),
            "b_hidden": rng.normal(0.0, bias_init_std, n_hidden) if bias_init_std else np.zeros(n_hidden),
        }

    @staticmethod
    def _resolve_scale(scale, n_inputs):
        if isinstance(scale, str):
            if scale != "sqrt_inputs":
                raise ValueError(f"scale must be a positive number or 'sqrt_inputs', got {scale!r}")
            return math.sqrt(n_inputs)
        if isinstance(scale, bool) or not isinstance(scale, int | float) or not scale > 0:
            raise ValueError(f"scale must be a positive number or 'sqrt_inputs', got {scale!r}")
        if not math.isfinite(scale):
            raise ValueError(f"scale must be finite, got {scale!r}")
        return float(scale)

    def _state_terms(self, state):
        idx, val = as_sparse(state, self.n_inputs)
        p = self.params
        x = np.empty(self.n_hidden, dtype=p["W"].dtype)
        no_trace = np.empty((0, self.n_hidden), dtype=p["W"].dtype)
        bias = fe_state_terms(
            p["W"], p["b_state"], p["b_hidden"], idx, val, idx.size, no_trace, no_trace[:, 0], 0.0, x
        )
        return idx, val, x, bias

    def values(self, state):
        """Q(s, a) for every action a, shape (n_actions,)."""
        _, _, x, bias = self._state_terms(state)
        p = self.params
        return np.array(
            [fe_action_value(p["U"], p["b_action"], self.scale, x, bias, a) for a in range(self.n_actions)]
        )

    def free_energy(self, state, action):
        """F(s, a) of eq. 4 (unscaled)."""
        return -self.values(state)[self._check_action(action)] * self.scale

    def hidden(self, state, action):
        """Hidden activations h_k(s, a) of eq. 5, shape (n_hidden,)."""
        action = self._check_action(action)
        _, _, x, _ = self._state_terms(state)
        h = np.empty(self.n_hidden)
        fe_hidden(self.params["U"], x, action, h)
        return h

    def gradient(self, state, action):
        """dQ/dtheta = (1/Z) d(-F)/dtheta (eq. 9-10), a dict shaped like ``params``."""
        action = self._check_action(action)
        idx, val, _, _ = self._state_terms(state)
        h = self.hidden(state, action)
        s = np.zeros(self.n_inputs)
        s[idx] = val
        z = self.scale
        g_action = np.zeros(self.n_actions)
        g_action[action] = 1.0 / z
        g_u = np.zeros((self.n_actions, self.n_hidden))
        g_u[action] = h / z
        return {
            "W": np.outer(s, h) / z,
            "U": g_u,
            "b_state": s / z,
            "b_action": g_action,
            "b_hidden": h / z,
        }

    def _extra_state(self):
        return {"scale": self.scale}
