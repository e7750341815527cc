"""What the two RBM action values share: the network of section 2.2, its pre-activations, its head traces and
the scale Z, fixed or learned.

Free-energy RL (``free_energy.py``, Q = -F/Z) and expected-energy RL (``expected_energy.py``, Q = -<E>/Z)
use one restricted Boltzmann machine: state nodes s, one-hot action nodes a, K binary hidden nodes, weights
W (N_s x K) and U (N_a x K), biases b_i, b_a, b_k, and pre-activations (eq. 5)

    z_k = sum_i w_ik s_i + u_ak + b_k,      p(h_k = 1 | s, a) = sigma(z_k).

They differ only in what each hidden node contributes to Q and hence in the factor of its gradient; the
parameters, their initialisation, the state-bias term, the traces of U, b_a, b_k and the scale are here.

**The scale Z.** A number, ``"sqrt_inputs"`` (Z = sqrt(N_s), the paper's scaled FERL), ``"hidden_aware"``
(Z = sqrt(N_s) * K / 20, see :func:`resolve_scale`) or ``"learnable"``: Z starts at sqrt(N_s) and is a
parameter of its own, learned by the same Sarsa(lambda) rule with its own step size ``scale_alpha`` and the
gradient that the paper's discussion gives, dQ/dZ = F/Z^2 = -Q/Z (the same for the expected energy), with an
eligibility trace like every other parameter. Z is kept at ``scale_floor`` (1, plain FERL's Z) or above:
below 1 it would magnify the energies, the opposite of what scaling is for, and at Z -> 0 Q diverges.
"""

from __future__ import annotations

import math
from typing import Literal, NamedTuple

import numpy as np

from ferl.approximators import protocol
from ferl.approximators.activations import sigmoid
from ferl.approximators.base import (
    PAPER_WEIGHT_INIT_STD,
    ActionValueFunction,
    HeadTraces,
    Seed,
    State,
    as_sparse,
)
from ferl.compiled import axpy1, axpy2, kernel

#: The named rules of ``scale``: Z = sqrt(N_s); Z = sqrt(N_s) * K / 20; Z learned from sqrt(N_s).
SCALE_RULES = ("sqrt_inputs", "hidden_aware", "learnable")
#: The paper's K, at which the hidden-aware rule equals sqrt(N_s).
HIDDEN_AWARE_REFERENCE_K = 20
#: Default step size and lower bound of a learned Z (module docstring).
DEFAULT_SCALE_ALPHA = 0.01
SCALE_FLOOR = 1.0


class RBMModel(NamedTuple):
    """The small live arrays of an RBM action value and their dense traces, for the compiled kernels
    (``protocol``); the traces are views of the learner's head-trace buffers (``base.HeadTraces``)."""

    U: np.ndarray  # (N_a, K)
    b_action: np.ndarray  # (N_a,)
    b_hidden: np.ndarray  # (K,)
    scale: np.ndarray  # float64 (1,): Z
    scale_learning: np.ndarray  # float64 [step size of Z (0: Z fixed), lower bound of Z]
    E_U: np.ndarray  # (N_a, K) trace of U
    E_ba: np.ndarray  # (N_a,) trace of b_action
    E_bh: np.ndarray  # (K,) trace of b_hidden
    E_scale: np.ndarray  # float64 (1,) trace of a learned Z (zero, unused, for a fixed Z)


def resolve_scale(scale, n_inputs, n_hidden) -> tuple[float, bool]:
    """``(Z, learnable)`` for a ``scale`` argument: a positive number or one of :data:`SCALE_RULES`.

    ``"hidden_aware"`` is Z = sqrt(N_s) * K / 20. The paper's discussion (section 4) notes that the initial
    |F| grows with the number of hidden nodes (about 16 with K = 20, 80 with 100, 160 with 200: each hidden
    node adds about softplus(0) = log 2 ... 0.8 at the initial weights), so a scale meant to keep -F/Z in the
    range of the rewards should grow with K as well; linear in K, calibrated to the paper's sqrt(N_s) at its
    K = 20.
    """
    if isinstance(scale, str):
        if scale == "sqrt_inputs":
            return math.sqrt(n_inputs), False
        if scale == "hidden_aware":
            return math.sqrt(n_inputs) * n_hidden / HIDDEN_AWARE_REFERENCE_K, False
        if scale == "learnable":
            return math.sqrt(n_inputs), True
    elif not isinstance(scale, bool) and isinstance(scale, int | float | np.integer | np.floating):
        if not math.isfinite(scale):
            raise ValueError(f"scale must be finite, got {scale!r}")
        if scale > 0:
            return float(scale), False
    rules = ", ".join(repr(r) for r in SCALE_RULES)
    raise ValueError(f"scale must be a positive number or one of {rules}, got {scale!r}")


@kernel(inline="always")
def rbm_pre_activations(m, sums, beta, x):
    """z_k - u_ak = b_k + sum_i w_ik s_i (eq. 5) into ``x``; returns the state-bias term sum_i b_i s_i."""
    K = x.shape[0]
    width = sums.shape[0] // 2
    b_hidden = m.b_hidden
    for k in range(K):
        x[k] = b_hidden[k] + (sums[k] + beta * sums[width + k])
    return sums[K] + beta * sums[width + K]


@kernel(inline="always")
def rbm_add_head_gradient(m, a, g, q_sa, replace):
    """e += dQ/dtheta for U_a., b_k (factor ``g_k`` = h_k / Z, eq. 10), b_a (1/Z) and a learned Z
    (dQ/dZ = -Q/Z); set instead of added with ``replace`` (replacing traces).

    Under the replacing rule (``ferl.agents.traces``) the trace of a parameter is set where its input node
    is on at (s_t, a_t): the row U_a., b_a of the taken action (a_j = 1) and the hidden biases b_k, whose
    input is the constant bias node (value 1, section 2.2), on at every step: the extreme case of the revisits
    that Singh & Sutton's argument is about (an accumulating trace grows to 1/(1 - gamma*lambda), 4.3 times
    its gradient at gamma*lambda = 0.768); replaced, they keep only the current gradient. A learned Z is
    replaced too, so that one rule covers every parameter with no exception. (The rows W_i., b_i of the
    active state nodes, gradient s_i h_k / Z and s_i / Z, are the learner's input layer.)"""
    inv_z = 1.0 / m.scale[0]
    K = g.shape[0]
    learn_z = m.scale_learning[0] > 0.0
    if replace:  # a compile-time constant of the learner's trace type
        for k in range(K):
            m.E_U[a, k] = g[k]
            m.E_bh[k] = g[k]
        m.E_ba[a] = inv_z
        if learn_z:
            m.E_scale[0] = -q_sa * inv_z
    else:
        for k in range(K):
            m.E_U[a, k] += g[k]
            m.E_bh[k] += g[k]
        m.E_ba[a] += inv_z
        if learn_z:
            m.E_scale[0] += -q_sa * inv_z


@kernel(inline="always")
def rbm_apply_update(m, alpha_delta, delta):
    """theta += alpha * delta * e for U, b_a, b_k (eq. 7), and Z += scale_alpha * delta * e_Z for a learned Z,
    kept at its lower bound or above."""
    axpy2(m.U, alpha_delta, m.E_U)
    axpy1(m.b_action, alpha_delta, m.E_ba)
    axpy1(m.b_hidden, alpha_delta, m.E_bh)
    step = m.scale_learning[0]
    if step > 0.0:
        m.scale[0] = max(m.scale[0] + step * delta * m.E_scale[0], m.scale_learning[1])


@kernel
def rbm_state_terms(W, b_state, b_hidden, idx, val, nnz, x):
    """The action-independent part of the forward pass for the sparse state ``(idx, val)[:nnz]`` from
    plain parameter arrays: ``x_k = sum_i w_ik s_i + b_k`` into ``x``; returns ``sum_i b_i s_i``. (The
    learner reads its lazy parameters through its input layer's row sums and :func:`rbm_pre_activations`
    instead.)"""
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


@kernel
def rbm_hidden(U, x, a, h):
    """Hidden activations h_k = p(h_k = 1 | s, a) = sigma(z_k) for action ``a`` (eq. 5)."""
    for k in range(x.shape[0]):
        h[k] = sigmoid(x[k] + U[a, k])


class RBMActionValues(ActionValueFunction):
    """Base of :class:`~ferl.approximators.FreeEnergyQ` and :class:`~ferl.approximators.ExpectedEnergyQ`:
    the RBM's parameters, its scale Z and the Python face over the method's compiled kernels.

    A subclass sets ``model_class``, the :class:`RBMModel` subclass its kernels are registered for
    (``ferl.approximators.protocol``). The learner's input layer holds W and the state biases b_i
    (:attr:`input_params`: column K of a layer row is b_i, which :func:`rbm_pre_activations` reads).
    """

    model_class: type[RBMModel]
    input_params = ("W", "b_state")

    def __init__(
        self,
        n_inputs: int,
        n_actions: int,
        n_hidden: int = 20,
        scale: float | Literal["sqrt_inputs", "hidden_aware", "learnable"] = 1.0,
        seed: Seed = None,
        bias_init_std: float = 0.0,
        weight_init_std: float = PAPER_WEIGHT_INIT_STD,
        scale_alpha: float = DEFAULT_SCALE_ALPHA,
    ) -> None:
        super().__init__(n_inputs, n_actions, n_hidden, seed)
        z, learnable = resolve_scale(scale, self.n_inputs, self.n_hidden)
        scale_alpha = self._check_nonnegative("scale_alpha", scale_alpha)
        if learnable and scale_alpha == 0:
            raise ValueError("scale_alpha must be > 0 for scale='learnable' (it is Z's step size)")
        self._scale = np.array([z])
        self._scale_learning = np.array([scale_alpha if learnable else 0.0, SCALE_FLOOR])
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

    @property
    def scale(self) -> float:
        """Z: fixed, or the current value of a learned Z."""
        return float(self._scale[0])

    @property
    def learns_scale(self) -> bool:
        """Whether Z is learned (``scale="learnable"``)."""
        return bool(self._scale_learning[0] > 0.0)

    @property
    def scale_alpha(self) -> float:
        """The step size of a learned Z (0 when Z is fixed)."""
        return float(self._scale_learning[0])

    def start_scale_at(self, z: float) -> None:
        """Start a learned Z at ``z`` (a positive number, at least the lower bound 1) instead of sqrt(N_s)."""
        if not self.learns_scale:
            raise ValueError("start_scale_at is for a learned Z (scale='learnable')")
        z, _ = resolve_scale(z, self.n_inputs, self.n_hidden)
        if z < SCALE_FLOOR:
            raise ValueError(f"a learned Z starts at {SCALE_FLOOR} or above, got {z!r}")
        self._scale[0] = z

    def live_arrays(self) -> dict[str, np.ndarray]:
        return {**self.params, "scale": self._scale} if self.learns_scale else dict(self.params)

    def _traced_arrays(self):
        """U, b_action, b_hidden in the parameters' dtype; Z (always float64) beside them."""
        like, _ = super()._traced_arrays()
        return like, {"scale": self._scale}

    def kernel_model(self, traces: HeadTraces | None = None) -> RBMModel:
        p = self.params
        e = (self.live_head_traces() if traces is None else traces).views
        return self.model_class(p["U"], p["b_action"], p["b_hidden"], self._scale, self._scale_learning,
                                e["U"], e["b_action"], e["b_hidden"], e["scale"])  # fmt: skip

    def _state_terms(self, state):
        idx, val = as_sparse(state, self.n_inputs)
        p = self.params
        x = np.empty(self.n_hidden, dtype=p["W"].dtype)
        bias = rbm_state_terms(p["W"], p["b_state"], p["b_hidden"], idx, val, idx.size, x)
        return idx, val, x, bias

    def values(self, state: State) -> np.ndarray:
        """Q(s, a) for every action a, shape (n_actions,)."""
        _, _, x, bias = self._state_terms(state)
        q = np.empty(self.n_actions)
        protocol.action_values(self.kernel_model(), x, bias, np.empty(self.n_hidden), q)
        return q

    def hidden(self, state: State, action: int) -> np.ndarray:
        """Hidden activations h_k(s, a) = p(h_k = 1 | s, a) of eq. 5, shape (n_hidden,)."""
        action = self._check_action(action)
        _, _, x, _ = self._state_terms(state)
        h = np.empty(self.n_hidden)
        rbm_hidden(self.params["U"], x, action, h)
        return h

    def gradient(self, state: State, action: int) -> dict[str, np.ndarray]:
        """dQ(s, a)/dtheta, a dict shaped like ``params``; for a learned Z also ``"scale"``: dQ/dZ = F/Z^2 =
        -Q/Z (for a fixed Z, ``-self.values(s)[a] / self.scale`` is what learning it would follow).

        Computed by the learner's own kernels: the factors of ``value_and_gradient`` for the input rows, and
        the head traces that ``add_head_gradient`` writes into zero float64 traces (not the live ones).
        """
        action = self._check_action(action)
        idx, val, x, bias = self._state_terms(state)
        traces = self.head_traces(np.float64)
        model = self.kernel_model(traces)
        g = np.empty(self.n_hidden)
        grad_in = np.empty(self.n_hidden + 1)
        q_sa = protocol.value_and_gradient(model, x, bias, action, g, grad_in)
        protocol.add_head_gradient(model, action, g, q_sa, False)
        s = np.zeros(self.n_inputs)
        s[idx] = val
        e = traces.views
        grad = {
            "W": np.outer(s, grad_in[: self.n_hidden]),
            "U": e["U"].copy(),
            "b_state": s * grad_in[self.n_hidden],
            "b_action": e["b_action"].copy(),
            "b_hidden": e["b_hidden"].copy(),
        }
        if self.learns_scale:
            grad["scale"] = np.array(e["scale"][0])  # -Q/Z, from add_head_gradient
        return grad

    def _extra_state(self):
        state = {"scale": self.scale}
        if self.learns_scale:
            state.update(learnable_scale=True, scale_alpha=self.scale_alpha)
        return state

    @classmethod
    def _from_saved(cls, meta):
        if meta.get("learnable_scale"):
            model = cls(meta["n_inputs"], meta["n_actions"], meta["n_hidden"], scale="learnable", seed=0,
                        scale_alpha=meta["scale_alpha"])  # fmt: skip
            model.start_scale_at(meta["scale"])
            return model
        return cls(meta["n_inputs"], meta["n_actions"], meta["n_hidden"], scale=meta["scale"], seed=0)
