"""The one way ferl compiles its inner loops: :func:`jit` and :func:`kernel`, Numba's ``njit`` with ferl's
settings and with a compile cache that knows when any of ferl's compiled sources has changed.

**Why not plain** ``njit(cache=True)``. Numba keys each cached function on its own source file only. A kernel
that calls (or inlines) a kernel of another file keeps its cached machine code when only that other file
changes, so after an edit or a ``git pull`` the engine would go on running the old code of the kernels it
calls, silently. :class:`PackageCache` stamps every cache entry of ferl with one hash of all the sources
that can hold compiled code (:func:`source_stamp`), so any change to them recompiles every kernel once. The
cache files stay where Numba puts them (``__pycache__`` beside the source, ``NUMBA_CACHE_DIR`` when set, or
Numba's user-wide directory when the package folder is read-only).
"""

from __future__ import annotations

import functools
import hashlib
from contextlib import contextmanager
from pathlib import Path

from numba import njit
from numba.core import caching, event
from numba.core.dispatcher import Dispatcher
from numba.extending import overload

PACKAGE_DIR = Path(__file__).resolve().parent

#: Parts of the package that hold no compiled code and are left out of :func:`source_stamp`, so that editing
#: a plot or the CLI does not recompile the engine. A test checks that none of them uses Numba.
NO_COMPILED_CODE = ("analysis", "experiments", "presets", "cli.py", "__main__.py")


@functools.cache
def source_stamp() -> str:
    """:func:`stamp_of` ferl's compiled sources, computed once per process (whose compiled code is that of
    the sources it imported)."""
    return stamp_of(PACKAGE_DIR)


@functools.cache
def package_stamp() -> str:
    """:func:`stamp_of` every source file of ferl: which code made a result (``ferl_source_sha256`` of a
    run's ``run.json``), where the version number alone cannot tell two checkouts apart."""
    return stamp_of(PACKAGE_DIR, left_out=())


def stamp_of(package_dir: Path, left_out=NO_COMPILED_CODE) -> str:
    """SHA-256 over the path and content of every ``.py`` file under ``package_dir`` outside ``left_out``
    (top-level folders or files of the package)."""
    digest = hashlib.sha256()
    for path in sorted(Path(package_dir).rglob("*.py")):
        relative = path.relative_to(package_dir)
        if relative.parts[0] in left_out:
            continue
        digest.update(relative.as_posix().encode() + b"\0" + path.read_bytes() + b"\0")
    return digest.hexdigest()


def _numba_class(name):
    """A class of ``numba.core.caching`` by its current name, or by the private name of earlier releases."""
    return getattr(caching, name, None) or getattr(caching, f"_{name}")


class _PackageStamp:
    """Locator mix-in: the package-wide :func:`source_stamp` instead of the function's own file's hash."""

    def get_source_stamp(self):
        return source_stamp()


class _UserProvidedLocator(_PackageStamp, _numba_class("UserProvidedCacheLocator")):
    pass


class _InTreeLocator(_PackageStamp, _numba_class("InTreeCacheLocator")):
    pass


class _UserWideLocator(_PackageStamp, _numba_class("UserWideCacheLocator")):
    pass


class _PackageCacheImpl(caching.CompileResultCacheImpl):
    _locator_classes = [_UserProvidedLocator, _InTreeLocator, _UserWideLocator]  # Numba's order


class PackageCache(caching.FunctionCache):
    """Numba's function cache, stamped with :func:`source_stamp` (module docstring)."""

    _impl_class = _PackageCacheImpl


def jit(fn=None, **options):
    """``njit(**options)`` with :class:`PackageCache` as its on-disk cache. Use as ``@jit`` or ``@jit(...)``.

    Under ``NUMBA_DISABLE_JIT=1`` Numba returns the Python function itself, and so does this."""

    def compile_(f):
        dispatcher = njit(**options)(f)
        if isinstance(dispatcher, Dispatcher):
            dispatcher._cache = PackageCache(dispatcher.py_func)  # what njit(cache=True) does, with our cache
        return dispatcher

    return compile_ if fn is None else compile_(fn)


def kernel(fn=None, *, inline="never"):
    """Compile a kernel: :func:`jit` with Numba's reference counting off (``_nrt=False``).

    The kernels only read and write arrays that their callers allocate. With Numba's runtime on, every array
    argument (each field of a ``Traces`` tuple too) and every view a kernel takes (a row of a 2-d array, a
    slice) is increfed and decrefed with an atomic instruction wherever the refcount pruning cannot prove it
    redundant: over a hundred per learning step, a fifth of its time, and a quarter of the robot camera's.
    Off, a kernel cannot allocate an array (Numba refuses to compile one that does); scratch space comes from
    the caller. Use as ``@kernel`` or ``@kernel(inline="always")``.
    """
    return jit(fn, inline=inline, _nrt=False)


class _FirstCompile(event.Listener):
    """Calls ``callback()`` when the first compilation of the block starts; nothing after it."""

    def __init__(self, callback):
        self.callback = callback

    def on_start(self, _event):
        callback, self.callback = self.callback, None
        if callback is not None:
            callback()

    def on_end(self, _event):
        pass


@contextmanager
def on_compile(callback):
    """Within the block, call ``callback()`` once, when Numba starts to compile a function: only on a
    cache miss (Numba announces a compilation after it has looked in its cache), so a load from the cache
    calls nothing. For telling a user that the next seconds are the compiler's."""
    with event.install_listener("numba:compile", _FirstCompile(callback)):
        yield


def in_dtype_of(array, x):
    """The number ``x`` in the dtype of ``array``: a float32 scalar for a float32 array, so that a kernel's
    arithmetic with it stays in float32 instead of widening every element to float64 and back.

    Usable in Python and, through its Numba overload, in compiled kernels."""
    return array.dtype.type(x)


@overload(in_dtype_of, inline="always")
def _in_dtype_of(array, x):
    dtype = array.dtype  # a Numba number type, which converts when called, as numpy's scalar types do
    return lambda array, x: dtype(x)
