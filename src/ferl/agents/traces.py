"""Eligibility traces of Sarsa(lambda) (eq. 3 and 9) in a lazy form whose cost grows with the active inputs.

The state is binary and sparse (about 104 of the digit floor's 784 pixels are on), so the gradient of Q with
respect to the input weights ``W`` (and any other per-input parameter) is nonzero only in the active rows. The
dense recursion ``e <- gamma*lambda*e + g`` followed by ``W <- W + alpha*delta*e`` would still touch every row
of ``W`` at every step. Instead the learner keeps

    e = c * E_hat                 (a scalar c carries the decay: decaying multiplies c by gamma*lambda)
    W_true = W + beta * E_hat     (a scalar beta carries the update:
                                   W_true += alpha*delta*e becomes beta += alpha*delta*c)

Adding a gradient row g_i adds ``g_i / c`` to ``E_hat[i]`` and subtracts ``beta * g_i / c`` from ``W[i]`` so
that W_true is unchanged. When c falls below ``FOLD_BELOW`` (and at the end of every episode),
``beta * E_hat`` is folded into ``W`` for the rows touched since the episode began, ``E_hat`` is rescaled
by c, and c, beta go back to 1, 0. Between episodes ``W`` is exactly W_true. The tests check this against the
dense recursion to 1e-10.

The other parameters, the method's *head* (the RBM's U, b_a, b_k and a learned Z; the net's V), keep
ordinary dense traces, which the method owns: its kernel model carries them as views of two flat buffers
(``ferl.approximators.base.HeadTraces``), and its kernels add its gradient to them and its update from them
(``ferl.approximators.protocol``). The learner holds the buffers (``Traces.head``, ``Traces.head_f64``) and
only decays and clears them, whatever is in them.

**Memory layout.** The stored input parameters and their lazy traces sit side by side in one array, the
*input layer* ``Traces.layer`` of shape (N_s, 2M): row i is ``[W[i], p[i] | E_hat[i], E_p[i]]`` where p are
the method's other per-input columns (``ActionValueFunction.input_params``: the RBM's state biases b_i,
M = K + 1; none for the net, M = K); in float32 an odd M gets one more, always zero, column per half so
that each row starts on a 16-byte boundary. Every per-row operation of a step is then one loop over 2M
contiguous numbers: the forward pass adds the row to a (2M,) sum, the gradient adds a (2M,) vector to it.
That is faster than separate arrays, whose 20-wide loops spend much of their time in loop set-up and
remainders (benchmarks/README.md). The approximator's input parameters become views of the layer
(:func:`make_traces`), so they are the learner's parameters, exact between episodes.

The row arithmetic (the sums of :func:`input_sums`, the row changes of :func:`add_input_gradient`, the
:func:`fold`, with c and beta rounded to the layer's dtype for it) runs in the layer's dtype: float64 by
default, float32 with float32 parameters (benchmarks/README.md has how much faster). Everything else
(exponentials, TD error, c and beta themselves) stays float64.

The forward pass reads the lazy layer through :func:`input_sums`, which keeps ``sum_i s_i W[i]`` and
``sum_i s_i E_hat[i]`` apart: an update changes only beta, so the learner gets the pre-activations of the
next state under theta_t (for delta) and under theta_{t+1} (for the next step) from one pass over its rows.
The learner keeps the state it learns from next, s_t, in ``Traces.state_*`` (its own copy), and
``Traces.fwd``/``fwd_info`` hold that state's pre-activations between steps (``ferl.agents.sarsa``).

**Trace type.** :class:`Traces` are the paper's accumulating traces, e <- gamma*lambda*e + grad (eq. 3/9).
:class:`ReplacingTraces` (the same arrays, another class) are replacing traces after Singh & Sutton (1996),
"Reinforcement learning with replacing eligibility traces", Machine Learning 22:123-158 (also Sutton &
Barto 1998, sections 7.8 and 8.4). They define them for binary features: the trace of a feature that is on
at step t is *set* to 1, the gradient of a linear Q in it, instead of increased by it; the traces of the
other features decay. ferl applies that rule to every parameter whose input node is on at (s_t, a_t),
i.e. whose gradient is not identically zero there::

    e_j <- dQ_t(s_t, a_t)/dtheta_j     if theta_j's input node is on
    e_j <- gamma*lambda*e_j            otherwise

In the input layer these are the rows of the active state nodes (s_i != 0): replacing such a row's trace
is folding the row (W[i] += beta*E_hat[i], E_hat[i] = 0), then adding the gradient as an accumulating trace
would. Which head parameters have their input node on is the method's to say (its ``add_head_gradient``,
to which the learner passes :func:`is_replacing`). The kernels tell the two classes apart at compile time,
so each gets its own machine code and that of accumulating traces has no test of the trace type in it.

**Other forms of the same traces.** The learner reaches the input layer only through :func:`input_sums`,
:func:`add_input_gradient`, :func:`fold`, :func:`state_sums`, :func:`remember` and :func:`declare`, which
Numba resolves at compile time from the traces' class: the row kernels here (``row_*``) for :class:`Traces`
and :class:`ReplacingTraces`, or those another class registers with :func:`register_layer`.
``ferl.agents.image_traces`` is one: the same lazy traces kept per visited state, which the digit floor's
loop uses (most of a step's row work disappears there).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import numpy as np
from numba.extending import overload

from ferl.compiled import in_dtype_of, kernel, scale1

#: The trace types of ``SarsaLambda(traces=...)``: the paper's (eq. 3/9), and Singh & Sutton's (1996).
TRACE_TYPES = ("accumulating", "replacing")

#: c is folded back to 1 when it falls below this: the smaller, the rarer the folds but the larger the
#: cancellation in W - beta*E_hat. At 1e-3 (about every 26 steps with gamma*lambda = 0.768) the lazy and
#: dense updates agree to ~1e-13 relative in float64.
FOLD_BELOW = 1e-3


class Traces(NamedTuple):
    """Trace arrays for one learner; shapes follow the approximator's parameters."""

    layer: np.ndarray  # (N_s, 2M): stored input weights (and other input columns) | their lazy traces E_hat
    head: np.ndarray  # flat dense traces of the head parameters, in their dtype (laid out by the method)
    head_f64: np.ndarray  # flat float64 dense traces of a method's own state (a learned Z), or (0,)
    scalars: np.ndarray  # float64 [c, beta]
    touched: np.ndarray  # bool (N_s,): row has a nonzero E_hat this episode
    touched_rows: np.ndarray  # int64 (N_s + 1,): the touched rows, first n_touched[0] of them
    n_touched: np.ndarray  # int64 (1,)
    state_idx: np.ndarray  # int64 (N_s,): s_t, the state the next step learns from (its first state_nnz)
    state_val: np.ndarray  # float64 (N_s,): the values of s_t's nonzero inputs
    state_nnz: np.ndarray  # int64 (1,): the number of nonzero inputs of s_t
    fwd: np.ndarray  # float64 (K,): hidden pre-activations of s_t under the current parameters
    fwd_info: np.ndarray  # float64 [valid, state-bias term] of fwd
    sums: np.ndarray  # (2M,) scratch of input_sums, in the layer's dtype
    step: np.ndarray  # (2M,) scratch of add_input_gradient, in the layer's dtype

    @property
    def width(self):
        """M: the columns of each half of a layer row (K, +1 for the free energy's state bias, +1 padding)."""
        return self.layer.shape[1] // 2

    @property
    def E_w(self):
        """The lazy trace E_hat of the input weights W, (N_s, K) (a view)."""
        return self.layer[:, self.width : self.width + self.fwd.shape[0]]


class ReplacingTraces(Traces):
    """:class:`Traces` whose learner replaces the traces of active parameters (module docstring)."""

    __slots__ = ()


def is_replacing(tr) -> bool:
    """Whether ``tr`` are replacing traces; in a kernel a constant of the compiled type (see the overload)."""
    return isinstance(tr, ReplacingTraces)


@overload(is_replacing, inline="always")
def _is_replacing(tr):
    flag = getattr(tr, "instance_class", None) is ReplacingTraces
    return lambda tr: flag


def make_traces(approximator, traces: str = "accumulating") -> Traces:
    """Zero traces for an ``ActionValueFunction``: :class:`Traces` for ``traces="accumulating"`` (eq. 3/9),
    :class:`ReplacingTraces` for ``"replacing"``.

    Moves the approximator's input parameters (``approximator.input_params``: the weights (N_s, K), then
    (N_s,) columns) into the new input layer and replaces them in its ``params`` by views of it, so the
    approximator and the learner share one copy of them; takes fresh head traces from it
    (``new_head_traces``), whose buffers the learner decays and clears. Arrays taken from ``params`` (or
    kernel models made) before this call are no longer the live ones.
    """
    if traces not in TRACE_TYPES:
        raise ValueError(f"traces must be one of {', '.join(TRACE_TYPES)}, got {traces!r}")
    params = approximator.params
    weights, *columns = approximator.input_params
    W = params[weights]
    n_inputs, K = W.shape
    M = K + len(columns)
    if (2 * M * W.dtype.itemsize) % 16:  # float32 with M odd: one zero column per half keeps rows
        M += 1  # 16-byte aligned, which makes the row loops about a quarter faster
    layer = np.zeros((n_inputs, 2 * M), dtype=W.dtype)
    layer[:, :K] = W
    params[weights] = layer[:, :K]
    for j, name in enumerate(columns, start=K):
        layer[:, j] = params[name]
        params[name] = layer[:, j]
    head = approximator.new_head_traces()
    cls = ReplacingTraces if traces == "replacing" else Traces
    return cls(
        layer=layer,
        head=head.flat,
        head_f64=head.flat_f64,
        scalars=np.array([1.0, 0.0]),
        touched=np.zeros(n_inputs, dtype=np.bool_),
        touched_rows=np.zeros(n_inputs + 1, dtype=np.int64),  # one spare entry for _touch_rows
        n_touched=np.zeros(1, dtype=np.int64),
        state_idx=np.zeros(n_inputs, dtype=np.int64),
        state_val=np.zeros(n_inputs),
        state_nnz=np.zeros(1, dtype=np.int64),
        fwd=np.zeros(K),
        fwd_info=np.zeros(2),
        sums=np.zeros(2 * M, dtype=W.dtype),
        step=np.zeros(2 * M, dtype=W.dtype),
    )


@kernel(inline="always")
def _row(i):
    """A row index as unsigned: Numba then skips the wrap-around code of negative indices."""
    return np.uint64(i)


@kernel(inline="always")
def decay(tr, gamma_lambda):
    """e <- gamma*lambda*e (first half of eq. 3/9): c for the input layer, every dense head trace."""
    tr.scalars[0] *= gamma_lambda
    scale1(tr.head, gamma_lambda)
    scale1(tr.head_f64, gamma_lambda)


@kernel(inline="always")
def row_input_sums(tr, idx, val, nnz):
    """Row sums of the input layer over the sparse state ``(idx, val)[:nnz]``, into ``tr.sums`` (2M,).

    ``sums[:M]`` gets ``sum_i s_i [W[i], p[i]]`` and ``sums[M:]`` ``sum_i s_i [E_hat[i], E_p[i]]``; the
    true pre-activation under any beta is ``sums[k] + beta * sums[M + k]``. Rows not touched this episode
    have E_hat = 0 and add nothing to the second half (reading it costs less than a test per row).

    The leading binary rows are added four at a time, ``sums += (row0 + row1) + (row2 + row3)``: the sums live
    in memory (their length is known only at run time), so each addition into them waits for the previous
    one to be stored; one such addition per four rows instead of per row takes 20-30 % (float64) and 17-19 %
    (float32) off the pass. This fixes the order of the floating-point additions, the same in every caller.
    """
    layer = tr.layer
    sums = tr.sums
    width2 = layer.shape[1]
    for k in range(width2):
        sums[k] = 0.0
    n_binary = 0  # leading entries with s_i = 1: all of a digit, all but the robot's proximity values
    while n_binary < nnz and val[n_binary] == 1.0:
        n_binary += 1
    n = add_binary_rows(sums, layer, idx, n_binary, width2)
    while n < nnz:
        i = _row(idx[n])
        s = val[n]
        for k in range(width2):
            sums[k] += layer[i, k] * s  # exact for s = 1
        n += 1


@kernel(inline="always")
def add_binary_rows(sums, layer, idx, n_rows, n_columns):
    """``sums[:n_columns] += layer[i, :n_columns]`` for the rows ``i`` of ``idx[:n_rows]``, four rows per
    addition into ``sums`` (:func:`row_input_sums` says why, and that this fixes the order of the
    additions); returns how many rows it added, the largest multiple of four up to ``n_rows``: the caller
    adds the rest."""
    n = 0
    while n + 4 <= n_rows:
        i0, i1, i2, i3 = _row(idx[n]), _row(idx[n + 1]), _row(idx[n + 2]), _row(idx[n + 3])
        for k in range(n_columns):
            sums[k] += (layer[i0, k] + layer[i1, k]) + (layer[i2, k] + layer[i3, k])
        n += 4
    return n


@kernel(inline="always")
def row_add_input_gradient(tr, idx, val, nnz):
    """e <- e + g for the input layer, where g_i = s_i * grad and ``grad = tr.step[M:]`` (M numbers: the
    gradient factors of a layer row, the method's ``grad_in``).

    Only the active rows are touched; their stored weights are shifted so that W + beta*E_hat is unchanged.
    ``tr.step`` is overwritten with ``[-beta * grad / c | grad / c]``, the change of a binary input's row.
    For :class:`ReplacingTraces` the active rows' traces are set to g_i instead (e_i <- g_i).
    """
    step = tr.step
    c = tr.scalars[0]
    beta = tr.scalars[1]
    inv_c = 1.0 / c
    layer = tr.layer
    width = layer.shape[1] // 2
    for k in range(width):
        step[width + k] *= inv_c
        step[k] = -(beta * step[width + k])
    if is_replacing(tr):  # a compile-time constant: accumulating traces compile without this branch
        _replace_input_rows(tr, idx, val, nnz, beta)
        return
    _touch_rows(tr, idx, nnz)
    n_binary = 0  # leading entries with s_i = 1, as in input_sums: their rows need no test of s
    while n_binary < nnz and val[n_binary] == 1.0:
        n_binary += 1
    for n in range(n_binary):  # binary pixels: g = grad exactly, and the shift is beta * g
        i = _row(idx[n])
        for k in range(2 * width):
            layer[i, k] += step[k]
    for n in range(n_binary, nnz):
        i = _row(idx[n])
        s = val[n]
        if s == 1.0:
            for k in range(2 * width):
                layer[i, k] += step[k]
        else:
            for k in range(width):
                g = s * step[width + k]
                layer[i, width + k] += g
                layer[i, k] -= beta * g


@kernel(inline="always")
def _touch_rows(tr, idx, nnz):
    """:func:`_touch` for the rows ``idx[:nnz]``, in that order, without a branch per row: the row index is
    written at the end of the list every time and the count grows only for a row not yet touched (the
    flag is read once per row, so a repeated index counts once). The count stays in a register over the
    loop; ``touched_rows`` has one spare entry for the write after the list is full."""
    touched = tr.touched
    rows = tr.touched_rows
    count = tr.n_touched[0]
    for n in range(nnz):
        i = _row(idx[n])
        rows[_row(count)] = i
        count += 1 - np.int64(touched[i])
        touched[i] = True
    tr.n_touched[0] = count


@kernel(inline="always")
def _touch(tr, i):
    """Mark row ``i`` as holding a lazy trace this episode (the rows :func:`fold` visits)."""
    if not tr.touched[i]:
        tr.touched[i] = True
        tr.touched_rows[tr.n_touched[0]] = i
        tr.n_touched[0] += 1


@kernel(inline="always")
def _replace_input_rows(tr, idx, val, nnz, beta):
    """e_i <- g_i for the active rows (replacing traces): fold the row's beta*E_hat[i] into its weights, then
    add the gradient as :func:`add_input_gradient` does, so that W + beta*E_hat is unchanged; ``tr.step`` as
    prepared there."""
    step = tr.step
    layer = tr.layer
    width = layer.shape[1] // 2
    beta_ = in_dtype_of(layer, beta)  # the fold's arithmetic, in the layer's dtype as in fold()
    for n in range(nnz):
        i = _row(idx[n])
        s = val[n]
        _touch(tr, i)
        if s == 1.0:
            for k in range(width):
                layer[i, k] = (layer[i, k] + beta_ * layer[i, width + k]) + step[k]
                layer[i, width + k] = step[width + k]
        else:
            for k in range(width):
                g = s * step[width + k]
                layer[i, k] = (layer[i, k] + beta_ * layer[i, width + k]) - beta * g
                layer[i, width + k] = g


@kernel(inline="always")
def apply_update(tr, alpha_delta):
    """theta <- theta + alpha*delta*e (eq. 1/7) for the input layer: beta += alpha*delta*c, one scalar (the
    method updates its head parameters, ``protocol.apply_update``)."""
    tr.scalars[1] += alpha_delta * tr.scalars[0]


@kernel(inline="always")
def row_fold(tr, reset):
    """Fold beta*E_hat into the stored weights over the touched rows; with ``reset`` also zero every trace
    (episode end). A reset also drops the cached forward pass (``fwd_info[0] = 0``).
    """
    layer = tr.layer
    c = in_dtype_of(layer, tr.scalars[0])  # a float32 layer is folded in float32 arithmetic: converting
    beta = in_dtype_of(layer, tr.scalars[1])  # every number to float64 and back made the fold slower
    width = layer.shape[1] // 2
    for n in range(tr.n_touched[0]):
        i = _row(tr.touched_rows[n])
        if reset:
            for k in range(width):
                layer[i, k] += beta * layer[i, width + k]
                layer[i, width + k] = 0.0
            tr.touched[i] = False
        else:
            for k in range(width):
                layer[i, k] += beta * layer[i, width + k]
                layer[i, width + k] *= c
    if reset:
        tr.n_touched[0] = 0
        clear_small_traces(tr)
    tr.scalars[0] = 1.0
    tr.scalars[1] = 0.0


@kernel(inline="always")
def clear_small_traces(tr):
    """Zero the dense head traces and drop the cached forward pass: what every fold with ``reset`` does
    besides clearing the input layer's traces."""
    scale1(tr.head, 0.0)
    scale1(tr.head_f64, 0.0)
    tr.fwd_info[0] = 0.0


@kernel(inline="always")
def row_state_sums(tr):
    """:func:`row_input_sums` over the learner's own copy of s_t."""
    row_input_sums(tr, tr.state_idx, tr.state_val, tr.state_nnz[0])


@kernel(inline="always")
def _nothing(tr):
    pass


@kernel(inline="always")
def _nothing_key(tr, key):
    pass


# The input layer's operations, by trace class. Traces and ReplacingTraces use the row kernels above; another
# representation of the same lazy traces registers its own (``ferl.agents.image_traces``). The learner calls
# the generic functions below, which Numba resolves at compile time from the traces' type, as
# ``ferl.approximators.protocol`` does for the methods. Their overloads are not inline="always" (Numba's
# IR inlining): inlined into sarsa.q_values, input_sums then _remember's copy loop wrote nothing (Numba
# 0.68.1), a wrong s_t that the tests caught. LLVM still inlines the small compiled functions.
LAYER_OPERATIONS = ("input_sums", "add_input_gradient", "fold", "state_sums", "remember", "declare")
_ROW_KERNELS = {
    "input_sums": row_input_sums,
    "add_input_gradient": row_add_input_gradient,
    "fold": row_fold,
    "state_sums": row_state_sums,
    "remember": _nothing,
    "declare": _nothing_key,
}
_LAYER_KERNELS: dict[type, dict[str, Callable]] = {}


def register_layer(traces_class: type, **kernels: Callable) -> None:
    """Make ``kernels`` (one per name of :data:`LAYER_OPERATIONS`) the input-layer operations of
    ``traces_class``."""
    missing = sorted(set(LAYER_OPERATIONS) - set(kernels))
    extra = sorted(set(kernels) - set(LAYER_OPERATIONS))
    if missing or extra:
        raise TypeError(f"register_layer({traces_class.__name__}): missing {missing}, unknown {extra}")
    _LAYER_KERNELS[traces_class] = dict(kernels)


def _layer_kernel(tr_type, name):
    """The kernel ``name`` for traces of Numba type ``tr_type``."""
    return _LAYER_KERNELS.get(getattr(tr_type, "instance_class", None), _ROW_KERNELS)[name]


def _python_kernel(tr, name):
    return _LAYER_KERNELS.get(type(tr), _ROW_KERNELS)[name]


def input_sums(tr, idx, val, nnz):
    """The row sums of the state ``(idx, val)[:nnz]`` into ``tr.sums`` (:func:`row_input_sums`)."""
    return _python_kernel(tr, "input_sums")(tr, idx, val, nnz)


def add_input_gradient(tr, idx, val, nnz):
    """e <- e + g for the input rows of s_t = ``(idx, val)[:nnz]`` (:func:`row_add_input_gradient`)."""
    return _python_kernel(tr, "add_input_gradient")(tr, idx, val, nnz)


def state_sums(tr):
    """:func:`input_sums` of the learner's s_t (its own copy, or whatever the traces keep of it)."""
    return _python_kernel(tr, "state_sums")(tr)


def remember(tr):
    """The state whose sums are in ``tr.sums`` becomes s_t (the row traces need nothing beyond the copy of
    its indices that ``sarsa._remember`` makes)."""
    return _python_kernel(tr, "remember")(tr)


def declare(tr, key):
    """Tell the traces which of the task's states the next :func:`input_sums` sums (``image_traces`` keys
    its cache on it; the row traces ignore it)."""
    return _python_kernel(tr, "declare")(tr, key)


@overload(input_sums)
def _input_sums(tr, idx, val, nnz):
    f = _layer_kernel(tr, "input_sums")
    return lambda tr, idx, val, nnz: f(tr, idx, val, nnz)


@overload(add_input_gradient)
def _add_input_gradient(tr, idx, val, nnz):
    f = _layer_kernel(tr, "add_input_gradient")
    return lambda tr, idx, val, nnz: f(tr, idx, val, nnz)


@overload(state_sums)
def _state_sums(tr):
    f = _layer_kernel(tr, "state_sums")
    return lambda tr: f(tr)


@overload(remember)
def _remember(tr):
    f = _layer_kernel(tr, "remember")
    return lambda tr: f(tr)


@overload(declare)
def _declare(tr, key):
    f = _layer_kernel(tr, "declare")
    return lambda tr, key: f(tr, key)


def _fold_any(tr, reset):
    return _python_kernel(tr, "fold")(tr, reset)


@overload(_fold_any)
def _fold_any_overload(tr, reset):
    f = _layer_kernel(tr, "fold")
    return lambda tr, reset: f(tr, reset)


@kernel
def fold(tr, reset):
    """Fold beta*E_hat into the stored weights (:func:`row_fold` for the row traces); with ``reset`` also
    zero every trace (episode end) and drop the cached forward pass."""
    _fold_any(tr, reset)
