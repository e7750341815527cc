"""Eligibility traces of Sarsa(lambda) (eq. 3 and 9) in a lazy form whose cost grows with the active inputs.

The state is binary and sparse (about 104 of the digit floor's 784 pixels are on), so the gradient of Q with
respect to the input weights ``W`` (and the state biases ``b_state``) is nonzero only in the active rows. The
dense recursion ``e <- gamma*lambda*e + g`` followed by ``W <- W + alpha*delta*e`` would still touch every row
of ``W`` at every step. Instead the learner keeps

    e = c * E_hat                 (a scalar c carries the decay: decaying multiplies c by gamma*lambda)
    W_true = W + beta * E_hat     (a scalar beta carries the update:
                                   W_true += alpha*delta*e becomes beta += alpha*delta*c)

Adding a gradient row g_i adds ``g_i / c`` to ``E_hat[i]`` and subtracts ``beta * g_i / c`` from ``W[i]`` so
that W_true is unchanged. When c falls below ``FOLD_BELOW`` (and at the end of every episode),
``beta * E_hat`` is folded into ``W`` for the rows touched since the episode began, ``E_hat`` is rescaled
by c, and c, beta go back to 1, 0. Between episodes ``W`` is exactly W_true. The small parameters (action
weights, hidden biases) keep ordinary dense traces. The tests check this against the dense recursion to 1e-10.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

#: c is folded back to 1 when it falls below this: the smaller, the rarer the folds but the larger the
#: cancellation in W - beta*E_hat. At 1e-3 (about every 26 steps with gamma*lambda = 0.768) the lazy and
#: dense updates agree to ~1e-13 relative in float64.
FOLD_BELOW = 1e-3


class Traces(NamedTuple):
    """Trace arrays for one learner; shapes follow the approximator's parameters."""

    E_w: np.ndarray  # (N_s, K) lazy trace of the input weights W
    E_bs: np.ndarray  # (N_s,) lazy trace of b_state (free energy) or (0,) (neural net)
    E_head: np.ndarray  # dense trace of U (N_a, K) or of V (K, N_a)
    E_ba: np.ndarray  # (N_a,) dense trace of b_action, or (0,)
    E_bh: np.ndarray  # (K,) dense trace of b_hidden, or (0,)
    scalars: np.ndarray  # float64 [c, beta]
    touched: np.ndarray  # bool (N_s,): row has a nonzero E_hat this episode
    touched_rows: np.ndarray  # int64 (N_s,): the touched rows, first n_touched[0] of them
    n_touched: np.ndarray  # int64 (1,)


def make_traces(params: dict[str, np.ndarray]) -> Traces:
    """Zero traces for a parameter dict of :class:`FreeEnergyQ` or :class:`NeuralNetQ`."""
    W = params["W"]
    n_inputs = W.shape[0]
    head = params["U"] if "U" in params else params["V"]

    def zeros_like(name):
        return np.zeros_like(params[name]) if name in params else np.zeros(0, dtype=W.dtype)

    return Traces(
        E_w=np.zeros_like(W),
        E_bs=zeros_like("b_state"),
        E_head=np.zeros_like(head),
        E_ba=zeros_like("b_action"),
        E_bh=zeros_like("b_hidden"),
        scalars=np.array([1.0, 0.0]),
        touched=np.zeros(n_inputs, dtype=np.bool_),
        touched_rows=np.zeros(n_inputs, dtype=np.int64),
        n_touched=np.zeros(1, dtype=np.int64),
    )


@njit(cache=True, inline="always")
def _axpy(y, a, x):
    """y <- y + a*x for contiguous arrays of any shape, in place, without temporaries."""
    yf = y.reshape(y.size)
    xf = x.reshape(x.size)
    for n in range(yf.shape[0]):
        yf[n] += a * xf[n]


@njit(cache=True, inline="always")
def _scale(y, a):
    """y <- a*y in place."""
    yf = y.reshape(y.size)
    for n in range(yf.shape[0]):
        yf[n] *= a


@njit(cache=True)
def decay(tr, gamma_lambda):
    """e <- gamma*lambda*e (first half of eq. 3/9)."""
    tr.scalars[0] *= gamma_lambda
    _scale(tr.E_head, gamma_lambda)
    _scale(tr.E_ba, gamma_lambda)
    _scale(tr.E_bh, gamma_lambda)


@njit(cache=True)
def add_input_gradient(W, b_state, tr, idx, val, nnz, row_grad, bias_grad):
    """e <- e + g for the input layer, where g_ik = s_i * row_grad_k and g_i(b_state) = s_i * bias_grad.

    Only the active rows are touched; ``W`` and ``b_state`` are shifted so that W + beta*E_hat is unchanged.
    ``bias_grad`` is ignored when the approximator has no state biases (``E_bs`` empty).
    """
    c = tr.scalars[0]
    beta = tr.scalars[1]
    inv_c = 1.0 / c
    has_bias = tr.E_bs.shape[0] > 0
    K = row_grad.shape[0]
    for n in range(nnz):
        i = idx[n]
        s = val[n]
        if not tr.touched[i]:
            tr.touched[i] = True
            tr.touched_rows[tr.n_touched[0]] = i
            tr.n_touched[0] += 1
        for k in range(K):
            g = s * row_grad[k] * inv_c
            tr.E_w[i, k] += g
            W[i, k] -= beta * g
        if has_bias:
            g = s * bias_grad * inv_c
            tr.E_bs[i] += g
            b_state[i] -= beta * g


@njit(cache=True)
def apply_update(head, b_action, b_hidden, tr, alpha_delta):
    """theta <- theta + alpha*delta*e (eq. 1/7): one scalar for the lazy layer, dense for the rest."""
    tr.scalars[1] += alpha_delta * tr.scalars[0]
    _axpy(head, alpha_delta, tr.E_head)
    _axpy(b_action, alpha_delta, tr.E_ba)
    _axpy(b_hidden, alpha_delta, tr.E_bh)


@njit(cache=True)
def fold(W, b_state, tr, reset):
    """Fold beta*E_hat into W over the touched rows; with ``reset`` also zero every trace (episode end)."""
    c = tr.scalars[0]
    beta = tr.scalars[1]
    has_bias = tr.E_bs.shape[0] > 0
    K = W.shape[1]
    for n in range(tr.n_touched[0]):
        i = tr.touched_rows[n]
        for k in range(K):
            W[i, k] += beta * tr.E_w[i, k]
            tr.E_w[i, k] = 0.0 if reset else c * tr.E_w[i, k]
        if has_bias:
            b_state[i] += beta * tr.E_bs[i]
            tr.E_bs[i] = 0.0 if reset else c * tr.E_bs[i]
        if reset:
            tr.touched[i] = False
    if reset:
        tr.n_touched[0] = 0
        _scale(tr.E_head, 0.0)
        _scale(tr.E_ba, 0.0)
        _scale(tr.E_bh, 0.0)
    tr.scalars[0] = 1.0
    tr.scalars[1] = 0.0
