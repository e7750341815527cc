"""The lazy traces of the input layer kept per state, for tasks whose episodes visit a few binary states.

On the digit floor an episode sees at most 9 different images (one per floor cell, drawn at the reset), each
a binary vector with about 104 of its 784 pixels on. The gradient of Q in an input row is ``s_i * grad``
(eq. 10 / 15) with one vector ``grad`` for every active row, so the step of :func:`ferl.agents.traces.
row_add_input_gradient` adds the *same* row change ``v = [-beta*grad/c | grad/c]`` to each of the ~104 rows
of s_t, and the next state's forward pass sums ~104 rows again. Both are ~90 % of a step's memory traffic.

:class:`ImageTraces` keeps the same lazy traces (``ferl.agents.traces``: e = c * E_hat, theta = W + beta *
E_hat) without touching the rows during an episode. For every state j visited so far it holds

    V_j = the sum of the row changes v of the steps taken from j    (pending, not yet in the layer's rows)
    S_j = sum_{i in j} (layer row i + sum_l [i in l] V_l)             (j's row sums, what input_sums gives)
    O_jl = |j & l|, the number of pixels the two images share        (counted once, at j's first visit)

so that a step from state j costs ``V_j += v`` and ``S_l += O_lj * v`` for each visited l (at most 9 x 2M
numbers instead of ~104 x 2M read-modify-writes), and the forward pass of the next state is one copy of
its S. The fold of :func:`ferl.agents.traces.row_fold` (W += beta*E_hat, E_hat *= c) is linear, so it is
done on every V and S instead of the rows; at the episode's end the V_j (with beta*E_hat folded in) are
added to the rows of their images, which leaves the layer exact, with zero traces, as the row traces do.

The arithmetic is the same algorithm in another order, so the parameters agree with the row traces' to
rounding (~1e-14 after a whole run), not bit for bit; the episodes (the per-episode steps and rewards of a
learning run) are those of the row traces, which the tests check over whole runs of every method.

Made for the digit floor's loop (``ferl.engine.loops.digit_floor``), which declares each state's key (its
floor cell) before the learner sums it (:func:`ferl.agents.traces.declare`). The conditions (:func:`applies`):
accumulating traces (replacing ones set rows, which per-state sums cannot express), gamma * lambda > 0
(Sarsa(0) resets the traces at every step), binary states, and folded traces (an episode boundary) at the
start.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ferl.agents import traces as tr_
from ferl.compiled import in_dtype_of, kernel


class ImageTraces(NamedTuple):
    """The arrays of :class:`ferl.agents.traces.Traces` (shared) and the per-state sums of the module
    docstring."""

    layer: np.ndarray
    head: np.ndarray
    head_f64: np.ndarray
    scalars: np.ndarray
    touched: np.ndarray
    touched_rows: np.ndarray
    n_touched: np.ndarray
    state_idx: np.ndarray
    state_val: np.ndarray
    state_nnz: np.ndarray
    fwd: np.ndarray
    fwd_info: np.ndarray
    sums: np.ndarray
    step: np.ndarray
    key: np.ndarray  # int64 [key of the state the next input_sums sums, slot in tr.sums, slot of s_t]
    slot_of: np.ndarray  # int64 (n_keys + 1,): each key's slot this episode, -1 if none; the last key is
    #                      for a state of unknown key (after a reset of the traces mid-step, see state_sums)
    slot_key: np.ndarray  # int64 (n_keys + 1,): the key of each slot
    n_slots: np.ndarray  # int64 (1,)
    slot_rows: np.ndarray  # int64 (n_keys + 1, N_s): the active inputs of each slot's state
    slot_nnz: np.ndarray  # int64 (n_keys + 1,)
    overlap: np.ndarray  # (n_keys + 1, n_keys + 1), the layer's dtype: O_jl
    S: np.ndarray  # (n_keys + 1, 2M): row sums of each slot's state
    V: np.ndarray  # (n_keys + 1, 2M): pending row changes of each slot's state
    mask: np.ndarray  # int64 (N_s,): bit l set where slot l's state has the input on


#: At most this many keys: a row's slots are the bits of one int64.
MAX_KEYS = 62


def applies(traces, gamma, lam) -> bool:
    """Whether :class:`ImageTraces` can stand in for ``traces`` (module docstring; binary states are the
    caller's to know)."""
    return type(traces) is tr_.Traces and gamma * lam > 0.0 and traces.n_touched[0] == 0


def image_traces(traces: tr_.Traces, n_keys: int) -> ImageTraces:
    """:class:`ImageTraces` over the arrays of the folded ``traces`` (shared, not copied) for a task with
    ``n_keys`` states."""
    if not 0 < n_keys <= MAX_KEYS:
        raise ValueError(f"n_keys must be in 1..{MAX_KEYS}, got {n_keys}")
    n_inputs, width2 = traces.layer.shape
    slots = n_keys + 1
    dtype = traces.layer.dtype
    return ImageTraces(
        *traces,
        key=np.full(3, -1, dtype=np.int64),
        slot_of=np.full(slots, -1, dtype=np.int64),
        slot_key=np.zeros(slots, dtype=np.int64),
        n_slots=np.zeros(1, dtype=np.int64),
        slot_rows=np.zeros((slots, n_inputs), dtype=np.int64),
        slot_nnz=np.zeros(slots, dtype=np.int64),
        overlap=np.zeros((slots, slots), dtype=dtype),
        S=np.zeros((slots, width2), dtype=dtype),
        V=np.zeros((slots, width2), dtype=dtype),
        mask=np.zeros(n_inputs, dtype=np.int64),
    )


@kernel(inline="always")
def _new_slot(tr, key, idx, nnz):
    """A slot for state ``key`` with the binary inputs ``idx[:nnz]``: its overlaps with the visited states,
    and its row sums, those of the layer's weights plus the pending changes of the states it shares pixels
    with."""
    slot = tr.n_slots[0]
    tr.n_slots[0] = slot + 1
    tr.slot_of[key] = slot
    tr.slot_key[slot] = key
    tr.slot_nnz[slot] = nnz
    overlap = tr.overlap
    mask = tr.mask
    bit = np.int64(1) << slot
    for n in range(nnz):
        i = idx[n]
        tr.slot_rows[slot, n] = i
        m = mask[i]
        other = 0
        while m != 0:
            if m & 1:
                overlap[slot, other] += 1.0
            m >>= 1
            other += 1
        mask[i] = mask[i] | bit
    overlap[slot, slot] = nnz
    for other in range(slot):
        overlap[other, slot] = overlap[slot, other]
    S = tr.S
    V = tr.V
    layer = tr.layer
    width = layer.shape[1] // 2
    row_sums = S[slot]
    for k in range(2 * width):
        row_sums[k] = 0.0
    # The rows' traces are zero (they stay in V until the episode ends): only their weights are summed.
    n = tr_.add_binary_rows(row_sums, layer, idx, nnz, width)
    while n < nnz:
        i = tr_._row(idx[n])
        for k in range(width):
            row_sums[k] += layer[i, k]
        n += 1
    for other in range(slot):
        o = overlap[slot, other]
        if o != 0.0:
            for k in range(2 * width):
                S[slot, k] += o * V[other, k]
    return slot


@kernel(inline="always")
def _sums_of(tr, slot):
    """Slot ``slot``'s row sums into ``tr.sums``, which now hold that slot's."""
    S = tr.S
    sums = tr.sums
    for k in range(sums.shape[0]):
        sums[k] = S[slot, k]
    tr.key[1] = slot


@kernel(inline="always")
def image_input_sums(tr, idx, val, nnz):
    """The row sums of the declared state (``idx[:nnz]``, binary) into ``tr.sums``, from its slot."""
    key = tr.key[0]
    slot = tr.slot_of[key]
    if slot < 0:
        slot = _new_slot(tr, key, idx, nnz)
    _sums_of(tr, slot)


@kernel(inline="always")
def image_state_sums(tr):
    """The row sums of s_t into ``tr.sums``: from its slot or, when a reset dropped the slots, from a new
    slot under the key of unknown states (the learner's copy of s_t gives its inputs)."""
    if tr.key[2] < 0:
        tr.key[2] = _new_slot(tr, tr.slot_of.shape[0] - 1, tr.state_idx, tr.state_nnz[0])
    _sums_of(tr, tr.key[2])


@kernel(inline="always")
def image_remember(tr):
    tr.key[2] = tr.key[1]


@kernel(inline="always")
def image_declare(tr, key):
    tr.key[0] = key


@kernel(inline="always")
def image_add_input_gradient(tr, idx, val, nnz):
    """e <- e + g for the rows of s_t (binary): the row change ``v`` of
    :func:`ferl.agents.traces.row_add_input_gradient` added to V of s_t's slot and, times the overlap, to
    every visited state's S."""
    step = tr.step
    c = tr.scalars[0]
    beta = tr.scalars[1]
    inv_c = 1.0 / c
    width = tr.layer.shape[1] // 2
    for k in range(width):
        step[width + k] *= inv_c
        step[k] = -(beta * step[width + k])
    j = tr.key[2]
    S = tr.S
    V = tr.V
    overlap = tr.overlap
    for k in range(2 * width):
        V[j, k] += step[k]
    for slot in range(tr.n_slots[0]):
        o = overlap[slot, j]
        if o != 0.0:
            for k in range(2 * width):
                S[slot, k] += o * step[k]


@kernel(inline="always")
def image_fold(tr, reset):
    """:func:`ferl.agents.traces.row_fold` on every slot's V and S; with ``reset`` the V (their traces folded
    in) are added to the rows of their states, and every trace and slot is cleared."""
    layer = tr.layer
    c = in_dtype_of(layer, tr.scalars[0])
    beta = in_dtype_of(layer, tr.scalars[1])
    width = layer.shape[1] // 2
    S = tr.S
    V = tr.V
    n_slots = tr.n_slots[0]
    for slot in range(n_slots):
        for k in range(width):
            V[slot, k] += beta * V[slot, width + k]
            V[slot, width + k] *= c
            S[slot, k] += beta * S[slot, width + k]
            S[slot, width + k] *= c
    if reset:
        for slot in range(n_slots):
            for n in range(tr.slot_nnz[slot]):
                i = tr.slot_rows[slot, n]
                for k in range(width):
                    layer[i, k] += V[slot, k]
                tr.mask[i] = 0
            tr.slot_of[tr.slot_key[slot]] = -1
            for k in range(2 * width):
                V[slot, k] = 0.0
            for other in range(n_slots):
                tr.overlap[slot, other] = 0.0
        tr.n_slots[0] = 0
        tr.key[1] = -1
        tr.key[2] = -1
        tr_.clear_small_traces(tr)
    tr.scalars[0] = 1.0
    tr.scalars[1] = 0.0


tr_.register_layer(
    ImageTraces,
    input_sums=image_input_sums,
    add_input_gradient=image_add_input_gradient,
    fold=image_fold,
    state_sums=image_state_sums,
    remember=image_remember,
    declare=image_declare,
)
