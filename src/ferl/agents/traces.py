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

The forward pass reads the lazy layer through :func:`input_sums`, which keeps ``sum_i s_i W[i]`` and
``sum_i s_i E_hat[i]`` apart: an update changes only beta, so the learner gets the pre-activations of the
next state under theta_t (for delta) and under theta_{t+1} (for the next step) from one pass over its rows.
``Traces.fwd``/``fwd_info`` hold the latter between steps (see ``ferl.agents.sarsa.sarsa_step``).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ferl.approximators.free_energy import kernel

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
    fwd: np.ndarray  # float64 (K,): hidden pre-activations of the state the next step starts from
    fwd_info: np.ndarray  # float64 [valid, nnz, first index, state-bias term] of that state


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
        fwd=np.zeros(W.shape[1]),
        fwd_info=np.zeros(4),
    )


# Element-wise helpers for the small dense traces, written out per rank: a reshape to 1-d costs a call.
@kernel(inline="always")
def _axpy1(y, a, x):
    """y <- y + a*x for 1-d arrays, in place."""
    for n in range(y.shape[0]):
        y[n] += a * x[n]


@kernel(inline="always")
def _axpy2(y, a, x):
    """y <- y + a*x for 2-d arrays, in place."""
    for m in range(y.shape[0]):
        for n in range(y.shape[1]):
            y[m, n] += a * x[m, n]


@kernel(inline="always")
def _scale1(y, a):
    """y <- a*y for a 1-d array, in place."""
    for n in range(y.shape[0]):
        y[n] *= a


@kernel(inline="always")
def _scale2(y, a):
    """y <- a*y for a 2-d array, in place."""
    for m in range(y.shape[0]):
        for n in range(y.shape[1]):
            y[m, n] *= a


@kernel(inline="always")
def decay(tr, gamma_lambda):
    """e <- gamma*lambda*e (first half of eq. 3/9)."""
    tr.scalars[0] *= gamma_lambda
    _scale2(tr.E_head, gamma_lambda)
    _scale1(tr.E_ba, gamma_lambda)
    _scale1(tr.E_bh, gamma_lambda)


@kernel(inline="always")
def input_sums(W, b_state, tr, idx, val, nnz, p, e):
    """Row sums of the lazy input layer over the sparse state ``(idx, val)[:nnz]``.

    Writes ``p_k = sum_i s_i W[i, k]`` and ``e_k = sum_i s_i E_hat[i, k]`` and returns the matching sums for
    the state biases, ``(sum_i s_i b_i, sum_i s_i E_bs[i])`` (zeros when ``b_state`` is empty). The true
    pre-activation under any beta is ``p + beta * e``. Rows not touched this episode have ``E_hat = 0`` and
    are not read.
    """
    K = p.shape[0]
    for k in range(K):
        p[k] = 0.0
        e[k] = 0.0
    pb = 0.0
    eb = 0.0
    has_bias = b_state.shape[0] > 0
    E_w = tr.E_w
    for n in range(nnz):
        i = idx[n]
        s = val[n]
        if s == 1.0:  # binary pixels, nearly all inputs: the same sums without the products
            for k in range(K):
                p[k] += W[i, k]
            if has_bias:
                pb += b_state[i]
            if tr.touched[i]:  # E_hat is 0 in the other rows
                for k in range(K):
                    e[k] += E_w[i, k]
                if has_bias:
                    eb += tr.E_bs[i]
        else:
            for k in range(K):
                p[k] += W[i, k] * s
            if has_bias:
                pb += b_state[i] * s
            if tr.touched[i]:
                for k in range(K):
                    e[k] += E_w[i, k] * s
                if has_bias:
                    eb += tr.E_bs[i] * s
    return pb, eb


@kernel(inline="always")
def add_input_gradient(W, b_state, tr, idx, val, nnz, row_grad, bias_grad, shift):
    """e <- e + g for the input layer, where g_ik = s_i * row_grad_k and g_i(b_state) = s_i * bias_grad.

    Only the active rows are touched; ``W`` and ``b_state`` are shifted so that W + beta*E_hat is unchanged.
    ``bias_grad`` is ignored when the approximator has no state biases (``E_bs`` empty). ``row_grad`` is
    overwritten with ``row_grad / c``, and ``shift`` (K scratch) with ``beta * row_grad / c``.
    """
    c = tr.scalars[0]
    beta = tr.scalars[1]
    inv_c = 1.0 / c
    has_bias = tr.E_bs.shape[0] > 0
    K = row_grad.shape[0]
    E_w = tr.E_w
    for k in range(K):
        row_grad[k] *= inv_c
        shift[k] = beta * row_grad[k]
    bias_g = bias_grad * inv_c
    bias_shift = beta * bias_g
    for n in range(nnz):
        i = idx[n]
        s = val[n]
        if not tr.touched[i]:
            tr.touched[i] = True
            tr.touched_rows[tr.n_touched[0]] = i
            tr.n_touched[0] += 1
        if s == 1.0:  # binary pixels: g = row_grad exactly, and beta * g = shift
            for k in range(K):
                E_w[i, k] += row_grad[k]
            for k in range(K):
                W[i, k] -= shift[k]
            if has_bias:
                tr.E_bs[i] += bias_g
                b_state[i] -= bias_shift
        else:
            for k in range(K):
                g = s * row_grad[k]
                E_w[i, k] += g
                W[i, k] -= beta * g
            if has_bias:
                g = s * bias_g
                tr.E_bs[i] += g
                b_state[i] -= beta * g


@kernel(inline="always")
def apply_update(head, b_action, b_hidden, tr, alpha_delta):
    """theta <- theta + alpha*delta*e (eq. 1/7): one scalar for the lazy layer, dense for the rest."""
    tr.scalars[1] += alpha_delta * tr.scalars[0]
    _axpy2(head, alpha_delta, tr.E_head)
    _axpy1(b_action, alpha_delta, tr.E_ba)
    _axpy1(b_hidden, alpha_delta, tr.E_bh)


@kernel
def fold(W, b_state, tr, reset):
    """Fold beta*E_hat into W over the touched rows; with ``reset`` also zero every trace (episode end).

    A reset also drops the cached forward pass (``fwd_info[0] = 0``).
    """
    c = tr.scalars[0]
    beta = tr.scalars[1]
    has_bias = tr.E_bs.shape[0] > 0
    K = W.shape[1]
    E_w = tr.E_w
    for n in range(tr.n_touched[0]):
        i = tr.touched_rows[n]
        if reset:
            for k in range(K):
                W[i, k] += beta * E_w[i, k]
                E_w[i, k] = 0.0
            tr.touched[i] = False
        else:
            for k in range(K):
                W[i, k] += beta * E_w[i, k]
                E_w[i, k] *= c
        if has_bias:
            b_state[i] += beta * tr.E_bs[i]
            tr.E_bs[i] = 0.0 if reset else c * tr.E_bs[i]
    if reset:
        tr.n_touched[0] = 0
        _scale2(tr.E_head, 0.0)
        _scale1(tr.E_ba, 0.0)
        _scale1(tr.E_bh, 0.0)
        tr.fwd_info[0] = 0.0
    tr.scalars[0] = 1.0
    tr.scalars[1] = 0.0
