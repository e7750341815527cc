"""The timing protocol of the multi-process rows of ``bench.py``, and the machine's own scaling.

:func:`paired_rounds` runs a batch of workers together at a barrier and the same runs one after the other,
round by round, so that both halves see the same machine; :func:`machine_scaling` times, with that
protocol, work that shares nothing between processes (:data:`CEILING_WORK`), which tells how far this
machine lets any batch scale. See README.md beside this file.
"""

from __future__ import annotations

import time

import numba
import numpy as np


def timed(chunk, seconds, barrier):
    """Wait at ``barrier``, then call ``chunk`` (which returns its units of work) for ``seconds``.

    Returns (units, start, end, CPU seconds)."""
    barrier.wait()
    start, cpu = time.time(), time.process_time()
    units = 0
    while time.time() - start < seconds:
        units += chunk()
    return units, start, time.time(), time.process_time() - cpu


def paired_rounds(barriers, workers, submit, repeats):
    """The aggregate protocol of ``bench.aggregate_rate``, for any ``submit(barrier, i)`` -> future of the
    ``i``-th run of a batch.

    Returns the rounds: [(together: [(units, start, end, cpu)], alone: [...])]."""
    rounds = []
    for _ in range(repeats):
        together = [f.result() for f in [submit(barriers[workers], i) for i in range(workers)]]
        alone = [submit(barriers[1], i).result() for i in range(workers)]
        rounds.append((together, alone))
    return rounds


def totals(together, alone):
    """(units, wall-clock span from the first start to the last end) of the runs together, and (units,
    summed seconds) of the same runs alone, in one round."""
    wall = max(r[2] for r in together) - min(r[1] for r in together)
    return sum(r[0] for r in together), wall, sum(r[0] for r in alone), sum(r[2] - r[1] for r in alone)


def scaling(together, alone):
    """One round's aggregate rate over its one-core rate."""
    units, wall, one_units, one_seconds = totals(together, alone)
    return (units / wall) / (one_units / one_seconds)


# ------------------------------------------------------------------------- the machine's own scaling

#: Work for the machine's own scaling: a chain of dependent multiply-adds (registers only), and adds over
#: two arrays that stay in the L1 cache (2 x 16 KB) or the L2 cache (2 x 512 KB). Each is perfectly
#: independent between processes, so with a real core per process each scales by the number of processes.
CEILING_WORK = {"alu": 0, "l1": 2048, "l2": 65536}


@numba.njit(cache=True)
def _multiply_add_chain(n):
    x = 0.0
    for _ in range(n):
        x = x * 0.999999 + 1.0
    return x


@numba.njit(cache=True)
def _add_arrays(a, b, reps):
    for _ in range(reps):
        for k in range(a.shape[0]):
            a[k] += b[k]
    return a[0]


def _timed_ceiling(kind, seconds, barrier):
    """Worker: the machine-ceiling work ``kind`` of :data:`CEILING_WORK` for ``seconds``; units are
    multiply-adds or array elements."""
    n = CEILING_WORK[kind]
    if n == 0:
        units = 1_000_000

        def chunk():
            _multiply_add_chain(units)
            return units
    else:
        a, b, reps = np.zeros(n), np.ones(n), max(1, 1_000_000 // n)

        def chunk():
            _add_arrays(a, b, reps)
            return n * reps

    chunk()  # compile or load
    return timed(chunk, seconds, barrier)


def machine_scaling(pool, barriers, workers, seconds, repeats, kinds=tuple(CEILING_WORK)):
    """{kind: each round's scaling} of the work ``kinds`` of :data:`CEILING_WORK`, timed like the engine's
    aggregate.

    What this machine gives to work that shares nothing: on a machine with a real core per worker every
    round is close to ``workers``. On a virtual machine whose cores share physical cores or are lent to
    others, it is lower and drifts, and the engine's scaling is to be read against it."""
    result = {}
    for kind in kinds:
        rounds = paired_rounds(
            barriers,
            workers,
            lambda barrier, _, k=kind: pool.submit(_timed_ceiling, k, seconds, barrier),
            repeats,
        )
        result[kind] = [scaling(together, alone) for together, alone in rounds]
    return result
