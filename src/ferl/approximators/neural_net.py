"""The NNRL baseline: a two-layer feedforward network with linear Q outputs (paper section 3, eq. 15), with
the hidden activation of the paper (sigmoid) or of Elfwing, Uchibe & Doya (2018): SiLU or dSiLU.

Hidden nodes ``delta_k = f(z_k)``, ``z_k = sum_i w_ik s_i`` (no biases, as in the paper's text), outputs
``Q(s, a) = sum_k w_ka delta_k``, with derivatives

    dQ/dw_ik = f'(z_k) w_ka s_i,      dQ/dw_ka = delta_k                         (eq. 15 for f = sigma)

where f' = sigma (1 - sigma) for the sigmoid, dSiLU for SiLU and d dSiLU / dz for dSiLU
(``ferl.approximators.activations``).

The method is this module: a kernel model per activation and the five kernels registered for them
(``ferl.approximators.protocol``); :class:`NeuralNetQ` is the Python face over the same kernels.
"""

from __future__ import annotations

from typing import Literal, NamedTuple

import numpy as np
from numba.extending import overload

from ferl.approximators import protocol
from ferl.approximators.activations import dsilu, dsilu_derivative, sigmoid, silu
from ferl.approximators.base import (
    PAPER_WEIGHT_INIT_STD,
    ActionValueFunction,
    HeadTraces,
    Seed,
    State,
    as_sparse,
)
from ferl.compiled import axpy2, kernel


class NeuralNetModel(NamedTuple):
    """The small live array of the network and its dense trace, for the compiled kernels: the output weights
    V (K, N_a) and their trace E_V (a view of the learner's head-trace buffer, ``base.HeadTraces``)."""

    V: np.ndarray
    E_V: np.ndarray


class SigmoidNetModel(NeuralNetModel):
    __slots__ = ()


class SiLUNetModel(NeuralNetModel):
    __slots__ = ()


class DSiLUNetModel(NeuralNetModel):
    __slots__ = ()


@kernel(inline="always")
def _sigmoid_slope(z, h):
    return h * (1.0 - h)  # sigma' from sigma itself, as eq. 15 writes it


@kernel(inline="always")
def _silu_slope(z, h):
    return dsilu(z)


@kernel(inline="always")
def _dsilu_slope(z, h):
    return dsilu_derivative(z)


#: activation name -> (kernel model, f, f'(z, f(z))).
ACTIVATIONS = {
    "sigmoid": (SigmoidNetModel, sigmoid, _sigmoid_slope),
    "silu": (SiLUNetModel, silu, _silu_slope),
    "dsilu": (DSiLUNetModel, dsilu, _dsilu_slope),
}
_BY_MODEL = {model: (f, slope) for model, f, slope in ACTIVATIONS.values()}


def activation(m, z):
    """f(z), the hidden activation of the network ``m``; a compile-time choice in a kernel."""
    return _BY_MODEL[type(m)][0](z)


def activation_slope(m, z, h):
    """f'(z) given h = f(z)."""
    return _BY_MODEL[type(m)][1](z, h)


@overload(activation, inline="always")
def _activation(m, z):
    f = _BY_MODEL[m.instance_class][0]
    return lambda m, z: f(z)


@overload(activation_slope, inline="always")
def _activation_slope(m, z, h):
    f = _BY_MODEL[m.instance_class][1]
    return lambda m, z, h: f(z, h)


@kernel(inline="always")
def nn_action_value(V, h, a):
    """Q(s, a) = sum_k w_ka delta_k."""
    total = 0.0
    for k in range(h.shape[0]):
        total += V[k, a] * h[k]
    return total


@kernel(inline="always")
def nn_pre_activations(m, sums, beta, x):
    """z_k = sum_i w_ik s_i into ``x``; no state-bias term (returns 0)."""
    width = sums.shape[0] // 2
    for k in range(x.shape[0]):
        x[k] = sums[k] + beta * sums[width + k]
    return 0.0


@kernel(inline="always")
def nn_action_values(m, x, bias, h, q):
    """Q(s, a) for every action; ``h`` gets the hidden activations."""
    for k in range(x.shape[0]):
        h[k] = activation(m, x[k])
    for a in range(q.shape[0]):
        q[a] = nn_action_value(m.V, h, a)


@kernel(inline="always")
def nn_value_and_gradient(m, x, bias, a, g, grad_in):
    """Q(s, a) and the factors of eq. 15: ``g_k = delta_k`` (for w_ka), ``grad_in_k = f'(z_k) w_ka``."""
    K = x.shape[0]
    for k in range(K):
        g[k] = activation(m, x[k])
    q_sa = nn_action_value(m.V, g, a)
    for k in range(K):
        grad_in[k] = activation_slope(m, x[k], g[k]) * m.V[k, a]
    return q_sa


@kernel(inline="always")
def nn_add_head_gradient(m, a, g, q_sa, replace):
    """e += dQ/dw_ka = delta_k for the taken action's column V_.a (eq. 15), set instead with ``replace``
    (replacing traces: the output node of the taken action is the one that is on)."""
    if replace:  # a compile-time constant of the learner's trace type
        for k in range(g.shape[0]):
            m.E_V[k, a] = g[k]
    else:
        for k in range(g.shape[0]):
            m.E_V[k, a] += g[k]


@kernel(inline="always")
def nn_apply_update(m, alpha_delta, delta):
    """V += alpha * delta * e (eq. 1); the net has no biases."""
    axpy2(m.V, alpha_delta, m.E_V)


for _model, _, _ in ACTIVATIONS.values():
    protocol.register(
        _model,
        pre_activations=nn_pre_activations,
        action_values=nn_action_values,
        value_and_gradient=nn_value_and_gradient,
        add_head_gradient=nn_add_head_gradient,
        apply_update=nn_apply_update,
    )


@kernel
def nn_hidden_inputs(W, idx, val, nnz, x):
    """z_k = sum_i w_ik s_i of the sparse state ``(idx, val)[:nnz]`` from a plain weight array."""
    K = x.shape[0]
    for k in range(K):
        x[k] = 0.0
    for n in range(nnz):
        i = idx[n]
        s = val[n]
        for k in range(K):
            x[k] += W[i, k] * s


@protocol.approximator
class NeuralNetQ(ActionValueFunction):
    """Two-layer network action values of the NNRL baseline (eq. 15).

    Parameters
    ----------
    n_inputs, n_actions, n_hidden : int
        State nodes, Q outputs and hidden nodes (K = 20 in the paper).
    activation : "sigmoid", "silu" or "dsilu", default "sigmoid"
        The hidden activation: the paper's sigmoid (NNRL), or SiLU z sigma(z) or dSiLU
        sigma(z)(1 + z(1 - sigma(z))) of Elfwing, Uchibe & Doya (2018).
    seed : int or numpy Generator, optional
        Initialisation as in section 3 ("for all three methods"): input weights ``W`` ~ N(0, 0.001), output
        weights ``V`` ~ N(0, 1) (variances; see ``weight_init_std``).
    weight_init_std : float, default sqrt(0.001)
        Standard deviation of the initial W: 0.001 read as a variance (default) or, with 0.001, as the std.

    ``params`` holds the live arrays ``W`` (n_inputs x n_hidden) and ``V`` (n_hidden x n_actions).
    """

    def __init__(
        self,
        n_inputs: int,
        n_actions: int,
        n_hidden: int = 20,
        activation: Literal["sigmoid", "silu", "dsilu"] = "sigmoid",
        seed: Seed = None,
        weight_init_std: float = PAPER_WEIGHT_INIT_STD,
    ) -> None:
        if isinstance(activation, int | np.integer | np.random.Generator) and not isinstance(
            activation, bool
        ):
            raise ValueError(f"activation must be one of {', '.join(ACTIVATIONS)} (pass the seed as seed=)")
        if activation not in ACTIVATIONS:
            raise ValueError(f"activation must be one of {', '.join(ACTIVATIONS)}, got {activation!r}")
        super().__init__(n_inputs, n_actions, n_hidden, seed)
        self.activation = activation
        weight_init_std = self._check_nonnegative("weight_init_std", weight_init_std)
        rng = self._init_rng
        self.params = {
            "W": rng.normal(0.0, weight_init_std, (n_inputs, n_hidden)),
            "V": rng.normal(0.0, 1.0, (n_hidden, n_actions)),
        }

    def kernel_model(self, traces: HeadTraces | None = None) -> NeuralNetModel:
        e = (self.live_head_traces() if traces is None else traces).views
        return ACTIVATIONS[self.activation][0](self.params["V"], e["V"])

    def _inputs(self, state):
        idx, val = as_sparse(state, self.n_inputs)
        x = np.empty(self.n_hidden)
        nn_hidden_inputs(self.params["W"], idx, val, idx.size, x)
        return idx, val, x

    def hidden(self, state: State, action: int | None = None) -> np.ndarray:
        """Hidden activations delta_k(s), shape (n_hidden,); they do not depend on the action."""
        if action is not None:
            self._check_action(action)
        _, _, x = self._inputs(state)
        h = np.empty(self.n_hidden)
        nn_action_values(self.kernel_model(), x, 0.0, h, np.empty(self.n_actions))
        return h

    def values(self, state: State) -> np.ndarray:
        """Q(s, a) for every action a, shape (n_actions,)."""
        _, _, x = self._inputs(state)
        q = np.empty(self.n_actions)
        protocol.action_values(self.kernel_model(), x, 0.0, np.empty(self.n_hidden), q)
        return q

    def gradient(self, state: State, action: int) -> dict[str, np.ndarray]:
        """dQ(s, a)/dtheta of eq. 15, a dict shaped like ``params``, from the learner's own kernels."""
        action = self._check_action(action)
        idx, val, x = self._inputs(state)
        traces = self.head_traces(np.float64)  # zero float64 traces, not the live ones
        model = self.kernel_model(traces)
        g, grad_in = np.empty(self.n_hidden), np.empty(self.n_hidden)
        q_sa = protocol.value_and_gradient(model, x, 0.0, action, g, grad_in)
        protocol.add_head_gradient(model, action, g, q_sa, False)
        s = np.zeros(self.n_inputs)
        s[idx] = val
        return {"W": np.outer(s, grad_in), "V": traces.views["V"].copy()}

    def _extra_state(self):
        return {} if self.activation == "sigmoid" else {"activation": self.activation}

    @classmethod
    def _from_saved(cls, meta):
        return cls(meta["n_inputs"], meta["n_actions"], meta["n_hidden"],
                   activation=meta.get("activation", "sigmoid"), seed=0)  # fmt: skip
