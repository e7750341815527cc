"""Free-energy action values: Q(s, a) = -F(s, a) / Z (paper section 2.2, eq. 4-10).

A restricted Boltzmann machine (``rbm.py``) with binary (or [0, 1]-valued) state nodes ``s``, one-hot action
nodes ``a`` and K sigmoid hidden nodes. With ``h_k = sigma(z_k)`` and ``z_k = sum_i w_ik s_i + u_ak + b_k``
(eq. 5), the free energy of eq. 4 collapses to

    -F(s, a) = sum_i b_i s_i + b_a + sum_k softplus(z_k),

because ``z h - (h log h + (1 - h) log(1 - h)) = log(1 + e^z)`` at ``h = sigma(z)``; its gradient (eq. 10)
has the factor ``h_k / Z`` for W_ik (times s_i), U_ak and b_k, ``1/Z`` for b_i (times s_i) and b_a. The
kernels below use that closed form; the tests check it against eq. 4 written out and against brute-force
enumeration of the 2^K hidden configurations. ``Z = 1`` is plain FERL (Sallans & Hinton 2004),
``Z = sqrt(N_s)`` is scaled FERL; ``rbm.py`` has the other scale rules.

The method is this module: its kernel model :class:`FreeEnergyModel` and the five kernels registered for it
(``ferl.approximators.protocol``), which the learner calls; :class:`FreeEnergyQ` is the Python face over the
same kernels.
"""

from __future__ import annotations

import math

import numpy as np

from ferl.approximators import protocol
from ferl.approximators.activations import exp_neg
from ferl.approximators.base import State
from ferl.approximators.rbm import (
    RBMActionValues,
    RBMModel,
    rbm_add_head_gradient,
    rbm_apply_update,
    rbm_pre_activations,
)
from ferl.compiled import kernel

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


@kernel(inline="always")
def fe_value_and_hidden(U, b_action, scale, x, bias, a, h):
    """``fe_action_value`` and the hidden activations sigma(z_k) into ``h``, in one pass over the same
    exponentials."""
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


class FreeEnergyModel(RBMModel):
    """The kernel model of the free-energy method (``protocol``)."""

    __slots__ = ()


@kernel(inline="always")
def fe_action_values(m, x, bias, h, q):
    """Q(s, a) = -F(s, a) / Z for every action (``protocol.action_values``)."""
    scale = m.scale[0]
    for a in range(q.shape[0]):
        q[a] = fe_action_value(m.U, m.b_action, scale, x, bias, a, h)


@kernel(inline="always")
def fe_value_and_gradient(m, x, bias, a, g, grad_in):
    """Q(s, a) and the gradient factors of eq. 10: ``g_k = grad_in_k = h_k / Z``, ``grad_in_K = 1/Z``."""
    scale = m.scale[0]
    q_sa = fe_value_and_hidden(m.U, m.b_action, scale, x, bias, a, g)
    K = g.shape[0]
    for k in range(K):
        g[k] = g[k] / scale  # dQ/dW_ik = s_i h_k / Z, dQ/du_ak = dQ/db_k = h_k / Z (eq. 10)
        grad_in[k] = g[k]
    grad_in[K] = 1.0 / scale  # dQ/db_i = s_i / Z
    return q_sa


protocol.register(
    FreeEnergyModel,
    pre_activations=rbm_pre_activations,
    action_values=fe_action_values,
    value_and_gradient=fe_value_and_gradient,
    add_head_gradient=rbm_add_head_gradient,
    apply_update=rbm_apply_update,
)


def free_energy_eq4(W, U, b_state, b_action, b_hidden, s, a):
    """Eq. 4 written out term by term (NumPy, dense), the reference for the compiled closed form."""
    a_vec = np.zeros(U.shape[0])
    a_vec[a] = 1.0
    h = 1.0 / (1.0 + np.exp(-(s @ W + a_vec @ U + b_hidden)))
    interaction = np.sum((s @ W) * h + (a_vec @ U) * h)
    entropy_terms = np.sum(h * np.log(h) + (1.0 - h) * np.log(1.0 - h))
    return -interaction - s @ b_state - a_vec @ b_action - b_hidden @ h + entropy_terms


@protocol.approximator
class FreeEnergyQ(RBMActionValues):
    """Action values as scaled negative free energy of an RBM, Q = -F/Z (eq. 4-10).

    Parameters
    ----------
    n_inputs : int
        Number of state nodes N_s (784 for the digit floor, 738 * (5 + G) + 3 for the robot task).
    n_actions : int
        Number of one-hot action nodes N_a.
    n_hidden : int, default 20
        Number of hidden nodes K (20 in all of the paper's experiments).
    scale : float, "sqrt_inputs", "hidden_aware" or "learnable", default 1.0
        The scaling factor Z. 1 is plain FERL; ``"sqrt_inputs"`` is the paper's scaled FERL, Z = sqrt(N_s);
        ``"hidden_aware"`` is sqrt(N_s) * K / 20; ``"learnable"`` starts at sqrt(N_s) and learns Z
        (``ferl.approximators.rbm``; ``scale`` is then its current value).
    seed : int or numpy Generator, optional
        Initialisation as in section 3: W ~ N(0, 0.001) and U ~ N(0, 1) (variances, not standard
        deviations; see ``weight_init_std``). The paper does not say how the biases b_i, b_j, b_k start;
        they start at 0 here (``bias_init_std`` > 0 draws them from N(0, bias_init_std^2) instead).
    bias_init_std : float, default 0.0
        Standard deviation of the Gaussian the three bias vectors are drawn from; 0 means all zeros.
    weight_init_std : float, default sqrt(0.001)
        Standard deviation of the initial W. The default reads section 3's "variance equal to 0.001" as
        a variance; 0.001 is the reading of 0.001 as the standard deviation (docs/decisions.md).
    scale_alpha : float, default 0.01
        Step size of a learned Z (``scale="learnable"`` only).

    ``params`` holds the live arrays ``W`` (N_s x K), ``U`` (N_a x K), ``b_state`` (N_s), ``b_action`` (N_a)
    and ``b_hidden`` (K); the learner updates them in place (and a learned Z, ``scale``).
    """

    model_class = FreeEnergyModel

    def free_energy(self, state: State, action: int) -> float:
        """F(s, a) of eq. 4 (unscaled)."""
        return -self.values(state)[self._check_action(action)] * self.scale
