"""The one way ferl compiles its inner loops: :func:`jit` and :func:`kernel`, Numba's ``njit`` with ferl's
settings and with a compile cache that knows when any of ferl's compiled sources has changed.

**Why not plain** ``njit(cache=True)``. Numba keys each cached function on its own source file only. A kernel
that calls (or inlines) a kernel of another file keeps its cached machine code when only that other file
changes, so after an edit or a ``git pull`` the engine would go on running the old code of the kernels it
calls, silently. :class:`PackageCache` stamps every cache entry of ferl with one hash of all the sources
that can hold compiled code (:func:`source_stamp`), so any change to them recompiles every kernel once. The
cache files stay where Numba puts them (``__pycache__`` beside the source, ``NUMBA_CACHE_DIR`` when set, or
Numba's user-wide directory when the package folder is read-only).

**Calling a kernel from a Python loop.** :func:`machine_code` gives a kernel's compiled function without
Numba's per-call type dispatch, and :func:`generator_handle` passes a ``numpy.random.Generator`` as the
addresses of its bit generator, which convert cheaply; ``SarsaLambda.learn`` calls its step through both.
"""

from __future__ import annotations

import ctypes
import functools
import hashlib
from contextlib import contextmanager
from pathlib import Path

import numpy as np
from numba import config, njit, types
from numba.core import caching, cgutils, event
from numba.core.dispatcher import Dispatcher
from numba.extending import intrinsic, overload

PACKAGE_DIR = Path(__file__).resolve().parent

#: Parts of the package that hold no compiled code and are left out of :func:`source_stamp`, so that editing
#: a plot or the CLI does not recompile the engine. A test checks that none of them uses Numba.
NO_COMPILED_CODE = (
    *("analysis", "evaluation", "experiments", "presets", "cli"),  # the layers above the engine
    *("__main__.py", "methods.py", "tasks.py", "checks.py"),
)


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
    """Locator mix-in: the package-wide :func:`source_stamp` instead of the function's own file's hash, and
    for a kernel outside ferl (a task or method of one's own) both: its own file can change too."""

    def get_source_stamp(self):
        if Path(self._py_file).resolve().is_relative_to(PACKAGE_DIR):
            return source_stamp()
        return (source_stamp(), super().get_source_stamp())


class _UserProvidedLocator(_PackageStamp, _numba_class("UserProvidedCacheLocator")):
    pass


class _InTreeLocator(_PackageStamp, _numba_class("InTreeCacheLocator")):
    pass


class _UserWideLocator(_PackageStamp, _numba_class("UserWideCacheLocator")):
    pass


class _PackageCacheImpl(caching.CompileResultCacheImpl):
    _locator_classes = [_UserProvidedLocator, _InTreeLocator, _UserWideLocator]  # Numba's order


class PackageCache(caching.FunctionCache):
    """Numba's function cache, stamped with :func:`source_stamp` (module docstring). Its saves take a lock
    on the cache folder: Numba rereads, extends and rewrites a function's index, so two processes saving
    two specializations of one function at once (a sweep's workers) could lose one or number both alike."""

    _impl_class = _PackageCacheImpl

    def save_overload(self, sig, data):
        if not self._enabled:
            return super().save_overload(sig, data)
        try:
            import fcntl

            self._impl.locator.ensure_cache_path()
            lock = open(Path(self._cache_path) / "ferl-save.lock", "a")  # noqa: SIM115
        except (ImportError, OSError):  # no fcntl (Windows), or no lock file: save as Numba does
            return super().save_overload(sig, data)
        with lock:
            fcntl.flock(lock, fcntl.LOCK_EX)  # released when the file closes
            super().save_overload(sig, data)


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


def machine_code(dispatcher, args):
    """The compiled function of ``dispatcher`` for arguments of the types of ``args``, as a Python callable
    that skips Numba's dispatch: compiled (or loaded from the cache) here, without running it.

    A call through a dispatcher first finds the types of all its arguments (``typeof``) to pick the machine
    code; for a learning step's 22 arguments that costs several times the step itself (a ``Traces`` tuple
    and a ``numpy.random.Generator`` are slow to type). The returned callable only converts the arguments:
    call it with arguments of exactly the types of ``args`` (the same arrays, or arrays of the same dtype,
    dimensions and layout; the same kinds of numbers). Under ``NUMBA_DISABLE_JIT=1`` it is the plain function.
    """
    if not isinstance(dispatcher, Dispatcher):
        return dispatcher
    return dispatcher.compile(tuple(dispatcher.typeof_pyval(a) for a in args))


def generator_handle(rng):
    """What a kernel takes for the ``numpy.random.Generator`` ``rng`` and turns back into it with
    :func:`generator_from`, for :func:`machine_code` callables: the addresses of its bit generator's state and
    functions (uint64 array), which convert in nanoseconds where a ``Generator`` takes microseconds (Numba
    reads them through ctypes on every call). The kernel then draws from the same state with the same
    functions, so the numbers are those of ``rng``; keep ``rng`` alive while the handle is used. Under
    ``NUMBA_DISABLE_JIT=1`` the handle is ``rng`` itself."""
    if config.DISABLE_JIT:
        return rng
    c = rng.bit_generator.ctypes
    functions = (c.next_uint64, c.next_uint32, c.next_double)
    addresses = [c.state_address, c.state.value, *(ctypes.cast(f, ctypes.c_void_p).value for f in functions)]
    return np.array(addresses, dtype=np.uint64)


def generator_from(handle):
    """The ``Generator`` of a :func:`generator_handle` in a kernel (in Python the handle is the generator)."""
    return handle


_BIT_GENERATOR = types.NumPyRandomBitGeneratorType("bit_generator")
# The fields of Numba's bit generator model that its unboxing fills, in the order of generator_handle.
_HANDLE_FIELDS = ("state_address", "state", "fnptr_next_uint64", "fnptr_next_uint32", "fnptr_next_double")


@intrinsic
def _generator_at(typingctx, handle):
    def codegen(context, builder, signature, args):
        data = context.make_array(signature.args[0])(context, builder, args[0]).data
        bit_generator = cgutils.create_struct_proxy(_BIT_GENERATOR)(context, builder)  # zero-filled
        for i, field in enumerate(_HANDLE_FIELDS):
            setattr(bit_generator, field, builder.load(cgutils.gep(builder, data, i)))
        generator = cgutils.create_struct_proxy(signature.return_type)(context, builder)
        generator.bit_generator = bit_generator._getvalue()  # no parent object, no meminfo: nothing owned
        return generator._getvalue()

    if isinstance(handle, types.Array) and handle.dtype == types.uint64 and handle.ndim == 1:
        return types.NumPyRandomGeneratorType("generator")(handle), codegen
    return None


@overload(generator_from, inline="always")
def _generator_from(handle):
    if isinstance(handle, types.NumPyRandomGeneratorType):
        return lambda handle: handle
    return lambda handle: _generator_at(handle)


# Element-wise kernels for the small dense arrays (a method's head parameters and their traces), written
# out per rank: a reshape to 1-d costs a call. The learner decays and clears the flat trace buffers
# (``ferl.agents.traces``); a method adds its traces to its parameters (``ferl.approximators``).
@kernel(inline="always")
def axpy1(y, a, x):
    """y <- y + a*x for 1-d arrays, in place."""
    for n in range(y.shape[0]):
        y[n] += a * x[n]


@kernel(inline="always")
def axpy2(y, a, x):
    """y <- y + a*x for 2-d arrays, in place."""
    for m in range(y.shape[0]):
        for n in range(y.shape[1]):
            y[m, n] += a * x[m, n]


@kernel(inline="always")
def scale1(y, a):
    """y <- a*y for a 1-d array, in place."""
    for n in range(y.shape[0]):
        y[n] *= a
