"""The one way ferl compiles its inner loops: :func:`kernel`, Numba's ``njit`` with their shared settings."""

from __future__ import annotations

from numba import njit


def kernel(fn=None, *, inline="never"):
    """Compile a kernel: ``njit(cache=True)`` with Numba's reference counting off (``_nrt=False``).

    The kernels only read and write arrays that their callers allocate. With Numba's runtime on, every array
    argument (each field of a ``Traces`` tuple too) and every view a kernel takes (a row of a 2-d array, a
    slice) is increfed and decrefed with an atomic instruction wherever the refcount pruning cannot prove it
    redundant: over a hundred per learning step, a fifth of its time, and a quarter of the robot camera's.
    Off, a kernel cannot allocate an array (Numba refuses to compile one that does); scratch space comes from
    the caller. Use as ``@kernel`` or ``@kernel(inline="always")``.
    """
    compile_ = njit(cache=True, inline=inline, _nrt=False)
    return compile_ if fn is None else compile_(fn)
