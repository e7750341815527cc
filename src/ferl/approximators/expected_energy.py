"""Expected-energy action values: Q(s, a) = -<E(s, a, h)>/Z under p(h | s, a) (Elfwing, Uchibe & Doya 2016,
"From free energy to expected energy: improving energy-based value function approximation in reinforcement
learning", Neural Networks 84).

The same RBM as free-energy RL (``rbm.py``), with the energy of eq. 4 without its entropy term,

    E(s, a, h) = -sum_ik w_ik s_i h_k - sum_k u_ak h_k - sum_i b_i s_i - b_a - sum_k b_k h_k,

averaged over the hidden states given (s, a). The hidden nodes are independent given (s, a), with
p(h_k = 1 | s, a) = sigma(z_k) and z_k = sum_i w_ik s_i + u_ak + b_k (eq. 5), and E is linear in each h_k, so

    -<E> = sum_k z_k sigma(z_k) + sum_i b_i s_i + b_a = sum_k silu(z_k) + sum_i b_i s_i + b_a.

Every parameter that enters z_k gets the factor d silu(z_k) / dz_k = dSiLU(z_k) = sigma(z_k)(1 + z_k(1 -
sigma(z_k))) (``activations.py``):

    dQ/dw_ik = s_i dSiLU(z_k) / Z,  dQ/du_ak = dQ/db_k = dSiLU(z_k) / Z,  dQ/db_i = s_i / Z,  dQ/db_a = 1/Z.

(Whereas -F = -<E> + the entropy of p(h | s, a) = sum_k softplus(z_k) + ..., whose factor is sigma(z_k).)
The tests check the closed form against the average of E over all 2^K hidden configurations and every
gradient against finite differences.

The method is this module: its kernel model :class:`ExpectedEnergyModel` and the two kernels of its own
registered for it (``ferl.approximators.protocol``; the pre-activations, head traces and update are the
RBM's); :class:`ExpectedEnergyQ` is the Python face over the same kernels.
"""

from __future__ import annotations

import numpy as np

from ferl.approximators import protocol
from ferl.approximators.activations import exp_neg, sigmoid_given_exp
from ferl.approximators.base import State
from ferl.approximators.rbm import (
    RBMActionValues,
    RBMModel,
    rbm_add_head_gradient,
    rbm_apply_update,
    rbm_pre_activations,
)
from ferl.compiled import kernel


class ExpectedEnergyModel(RBMModel):
    """The kernel model of the expected-energy method (``protocol``)."""

    __slots__ = ()


@kernel(inline="always")
def ee_action_value(U, b_action, scale, x, bias, a, e):
    """Q(s, a) = (sum_k z_k sigma(z_k) + sum_i b_i s_i + b_a) / Z from the state terms; ``e`` is K scratch."""
    K = x.shape[0]
    for k in range(K):
        e[k] = exp_neg(abs(x[k] + U[a, k]))
    total = bias + b_action[a]
    for k in range(K):
        z = x[k] + U[a, k]
        total += z * sigmoid_given_exp(z, e[k])
    return total / scale


@kernel(inline="always")
def ee_action_values(m, x, bias, h, q):
    """Q(s, a) = -<E(s, a, h)> / Z for every action (``protocol.action_values``)."""
    scale = m.scale[0]
    for a in range(q.shape[0]):
        q[a] = ee_action_value(m.U, m.b_action, scale, x, bias, a, h)


@kernel(inline="always")
def ee_value_and_gradient(m, x, bias, a, g, grad_in):
    """Q(s, a) and its gradient factors: ``g_k = grad_in_k = dSiLU(z_k) / Z``, ``grad_in_K = 1/Z``."""
    scale = m.scale[0]
    U = m.U
    K = g.shape[0]
    for k in range(K):
        g[k] = exp_neg(abs(x[k] + U[a, k]))
    total = bias + m.b_action[a]
    for k in range(K):
        z = x[k] + U[a, k]
        s = sigmoid_given_exp(z, g[k])
        total += z * s
        g[k] = s * (1.0 + z * (1.0 - s)) / scale  # dSiLU(z_k) / Z
        grad_in[k] = g[k]
    grad_in[K] = 1.0 / scale
    return total / scale


protocol.register(
    ExpectedEnergyModel,
    pre_activations=rbm_pre_activations,
    action_values=ee_action_values,
    value_and_gradient=ee_value_and_gradient,
    add_head_gradient=rbm_add_head_gradient,
    apply_update=rbm_apply_update,
)


def expected_energy_bruteforce(W, U, b_state, b_action, b_hidden, s, a):
    """<E(s, a, h)> by enumeration of all 2^K hidden configurations (NumPy, dense; K up to ~16), the
    reference for the closed form."""
    K = W.shape[1]
    z = s @ W + U[a] + b_hidden
    p_on = 1.0 / (1.0 + np.exp(-z))
    configs = ((np.arange(2**K)[:, None] >> np.arange(K)) & 1).astype(np.float64)
    prob = np.prod(np.where(configs == 1.0, p_on, 1.0 - p_on), axis=1)
    energy = -(configs @ (s @ W + U[a] + b_hidden)) - s @ b_state - b_action[a]
    return float(prob @ energy)


@protocol.approximator
class ExpectedEnergyQ(RBMActionValues):
    """Action values as scaled negative expected energy of an RBM, Q = -<E>/Z (module docstring).

    Parameters are those of :class:`~ferl.approximators.FreeEnergyQ`: ``n_inputs``, ``n_actions``,
    ``n_hidden`` (default 20), ``scale`` (a number, ``"sqrt_inputs"``, ``"hidden_aware"`` or
    ``"learnable"``; default 1), ``seed``, ``bias_init_std``, ``weight_init_std``, ``scale_alpha``; the same
    initialisation, and the same ``params``: ``W``, ``U``, ``b_state``, ``b_action``, ``b_hidden``.
    """

    model_class = ExpectedEnergyModel

    def expected_energy(self, state: State, action: int) -> float:
        """<E(s, a, h)> under p(h | s, a) (unscaled)."""
        return -self.values(state)[self._check_action(action)] * self.scale
