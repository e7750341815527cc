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
from typing import Literal

import numpy as np
from llvmlite import ir
from numba import types
from numba.extending import intrinsic, overload

from ferl.approximators.base import PAPER_WEIGHT_INIT_STD, ActionValueFunction, Seed, State, as_sparse
from ferl.compiled import kernel


@kernel(inline="always")
def softplus(z):
    """log(1 + e^z), stable for large |z|."""
    if z > 0.0:
        return z + math.log1p(math.exp(-z))
    return math.log1p(math.exp(z))


def _float64_from_bits(bits):
    """The float64 whose IEEE-754 bit pattern is the int64 ``bits`` (the compiled kernels use the
    overload below; this Python body serves ``NUMBA_DISABLE_JIT=1``)."""
    return float(np.int64(bits).view(np.float64))


@intrinsic
def _bitcast_int64_to_float64(typingctx, bits):
    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.DoubleType())

    return types.float64(types.int64), codegen


@overload(_float64_from_bits, inline="always", jit_options={"cache": True})
def _float64_from_bits_compiled(bits):
    return lambda bits: _bitcast_int64_to_float64(bits)


_LN2_HI = 6.93147180369123816490e-01  # ln 2 split so that n * _LN2_HI is exact (fdlibm's constants)
_LN2_LO = 1.90821492927058770002e-10
_INV_LN2 = 1.44269504088896338700e00
_EXP_TAYLOR = tuple(1.0 / math.factorial(k) for k in range(14))


@kernel(inline="always")
def exp_neg(t):
    """e^-t for t >= 0 within 1 ulp (NaN stays NaN), in plain arithmetic so that loops over it vectorize.

    A libm ``exp`` is a call, which keeps a loop scalar, and the action values need about a hundred
    exponentials per learning step. Cody-Waite reduction e^-t = 2^-n e^r with |r| <= ln(2)/2, a degree-13
    Taylor polynomial for e^r (truncation error < 4e-18) and the exponent bits of 2^-n; t is capped at 708,
    where e^-t is already below 1e-307.
    """
    t = min(float(t), 708.0)  # float64 whatever the argument's type
    n = math.floor(t * _INV_LN2 + 0.5)
    r = (n * _LN2_HI - t) + n * _LN2_LO
    c = _EXP_TAYLOR
    p = c[13]
    p = p * r + c[12]
    p = p * r + c[11]
    p = p * r + c[10]
    p = p * r + c[9]
    p = p * r + c[8]
    p = p * r + c[7]
    p = p * r + c[6]
    p = p * r + c[5]
    p = p * r + c[4]
    p = p * r + c[3]
    p = p * r + c[2]
    p = p * r + c[1]
    p = p * r + c[0]
    n_int = int(n) if n == n else 0  # n is NaN only when t is, and then p is NaN already
    return p * _float64_from_bits(np.int64(1023 - n_int) << 52)


@kernel(inline="always")
def sigmoid(z):
    """Eq. 6, stable for large |z|: 1 / (1 + e^-z) for z >= 0, e^z / (1 + e^z) below (a select, no branch)."""
    e = exp_neg(abs(z))
    return (1.0 if z >= 0.0 else e) / (1.0 + e)


@kernel
def fe_state_terms(W, b_state, b_hidden, idx, val, nnz, x):
    """Action-independent part of the forward pass for the sparse state ``(idx, val)[:nnz]``.

    Writes ``x_k = sum_i w_ik s_i + b_k`` into ``x`` and returns ``sum_i b_i s_i``. (The learner reads its
    lazy parameters through ``ferl.agents.traces.input_sums`` instead.)
    """
    K = x.shape[0]
    for k in range(K):
        x[k] = b_hidden[k]
    bias = 0.0
    for n in range(nnz):
        i = idx[n]
        s = val[n]
        bias += b_state[i] * s
        for k in range(K):
            x[k] += W[i, k] * s
    return bias


#: Bound on the running product of (1 + e^{-|z_k|}) factors (each <= 2) before it is folded into a log.
_PRODUCT_LIMIT = 1e250


@kernel(inline="always")
def fe_action_value(U, b_action, scale, x, bias, a, e):
    """Q(s, a) = -F(s, a) / Z from the state terms ``x`` and ``bias`` (eq. 4-6); ``e`` is K scratch.

    ``sum_k softplus(z_k)`` is taken as ``sum_k max(z_k, 0) + log(prod_k (1 + e^{-|z_k|}))``: one exponential
    per hidden node, in a loop of its own that vectorizes, and one logarithm per action instead of K
    ``log1p`` calls. Each factor is in [1, 2], so the product loses no relative precision; its log differs
    from the sum of ``log1p`` by a few ulps of the result.
    """
    K = x.shape[0]
    for k in range(K):
        e[k] = exp_neg(abs(x[k] + U[a, k]))
    total = bias + b_action[a]
    prod = 1.0
    for k in range(K):
        total += max(x[k] + U[a, k], 0.0)  # max(NaN, 0) is NaN: a diverged learner stays visible
        prod *= 1.0 + e[k]
        if prod > _PRODUCT_LIMIT:  # only for K > ~830
            total += math.log(prod)
            prod = 1.0
    return (total + math.log(prod)) / scale


@kernel
def fe_hidden(U, x, a, h):
    """Hidden activations h_k = sigma(z_k) for action ``a`` (eq. 5)."""
    for k in range(x.shape[0]):
        h[k] = sigmoid(x[k] + U[a, k])


@kernel(inline="always")
def fe_value_and_hidden(U, b_action, scale, x, bias, a, h):
    """``fe_action_value`` and ``fe_hidden`` in one pass over the same exponentials."""
    K = x.shape[0]
    for k in range(K):
        h[k] = exp_neg(abs(x[k] + U[a, k]))
    total = bias + b_action[a]
    prod = 1.0
    for k in range(K):
        z = x[k] + U[a, k]
        e = h[k]
        d = 1.0 + e
        total += max(z, 0.0)
        prod *= d
        h[k] = (1.0 if z > 0.0 else e) / d  # sigma(z), without cancellation on either side
        if prod > _PRODUCT_LIMIT:
            total += math.log(prod)
            prod = 1.0
    return (total + math.log(prod)) / scale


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
        deviations; see ``weight_init_std``). The paper does not say how the biases b_i, b_j, b_k start;
        they start at 0 here (``bias_init_std`` > 0 draws them from N(0, bias_init_std^2) instead).
    bias_init_std : float, default 0.0
        Standard deviation of the Gaussian the three bias vectors are drawn from; 0 means all zeros.
    weight_init_std : float, default sqrt(0.001)
        Standard deviation of the initial W. The default reads section 3's "variance equal to 0.001" as
        a variance; 0.001 is the reading of 0.001 as the standard deviation (docs/decisions.md).

    ``params`` holds the live arrays ``W`` (N_s x K), ``U`` (N_a x K), ``b_state`` (N_s), ``b_action`` (N_a)
    and ``b_hidden`` (K); the learner updates them in place.
    """

    kind = 0  # the kernel switch of ferl.agents.sarsa

    def __init__(
        self,
        n_inputs: int,
        n_actions: int,
        n_hidden: int = 20,
        scale: float | Literal["sqrt_inputs"] = 1.0,
        seed: Seed = None,
        bias_init_std: float = 0.0,
        weight_init_std: float = PAPER_WEIGHT_INIT_STD,
    ) -> None:
        super().__init__(n_inputs, n_actions, n_hidden, seed)
        self.scale = self._resolve_scale(scale, n_inputs)
        bias_init_std = self._check_nonnegative("bias_init_std", bias_init_std)
        weight_init_std = self._check_nonnegative("weight_init_std", weight_init_std)
        rng = self._init_rng
        self.params = {
            "W": rng.normal(0.0, weight_init_std, (n_inputs, n_hidden)),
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
        bias = fe_state_terms(p["W"], p["b_state"], p["b_hidden"], idx, val, idx.size, x)
        return idx, val, x, bias

    def values(self, state: State) -> np.ndarray:
        """Q(s, a) for every action a, shape (n_actions,)."""
        _, _, x, bias = self._state_terms(state)
        p = self.params
        return np.array(
            [
                fe_action_value(p["U"], p["b_action"], self.scale, x, bias, a, np.empty_like(x))
                for a in range(self.n_actions)
            ]
        )

    def free_energy(self, state: State, action: int) -> float:
        """F(s, a) of eq. 4 (unscaled)."""
        return -self.values(state)[self._check_action(action)] * self.scale

    def hidden(self, state: State, action: int) -> np.ndarray:
        """Hidden activations h_k(s, a) of eq. 5, shape (n_hidden,)."""
        action = self._check_action(action)
        _, _, x, _ = self._state_terms(state)
        h = np.empty(self.n_hidden)
        fe_hidden(self.params["U"], x, action, h)
        return h

    def gradient(self, state: State, action: int) -> dict[str, np.ndarray]:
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
