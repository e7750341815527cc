"""Each Numba specialization of ferl compiled by one process of a test run; the others load it.

ferl's kernels keep their machine code in an on-disk cache (``ferl.compiled.PackageCache``), so a
specialization (a kernel for one combination of argument types) that one process has compiled and saved is
loaded by every later one. Under pytest-xdist the workers start together, cold, and would compile the same
specializations side by side: a run of the digit floor's loop takes 15-60 s of compiling, all but one of
them wasted. :func:`install` makes a process that misses the cache wait while another process is compiling
that specialization, then load what it saved, instead of compiling it too.

How: a cache miss takes an exclusive lock (``flock``) named after the function's cache index and the
signature, looks in the cache again (another process may have saved it meanwhile), and keeps the lock while
it compiles; saving the result, or a failed compile, releases it. (Two processes saving specializations of
one function at once are serialised by ``ferl.compiled.PackageCache.save_overload`` itself.) A lock waits
at most :data:`WAIT_SECONDS`, then compiles anyway: never slower than no lock, except for that wait.

Only processes that import this module (the pytest workers, through ``tests/conftest.py``) take the locks;
commands that tests start in a subprocess use the cache as they always do. Nothing here changes what is
compiled or what any kernel computes.
"""

from __future__ import annotations

import fcntl
import hashlib
import os
import tempfile
import time
from pathlib import Path

from numba.core import event

from ferl import compiled

#: Longest wait for a specialization that another process is compiling (the slowest take about a minute).
WAIT_SECONDS = 300.0
LOCK_DIR = Path(tempfile.gettempdir()) / f"ferl-compile-locks-{os.getuid()}"

_held: dict[str, int] = {}  # lock file -> open descriptor, for the locks this process holds
_compiling: dict[int, list[str]] = {}  # id of a PackageCache -> its specializations' locks, innermost last


def _lock_path(cache, what: str) -> str:
    index = os.path.join(cache.cache_path, cache._cache_file._index_name)
    return str(LOCK_DIR / hashlib.sha256(f"{index}\0{what}".encode()).hexdigest()[:32])


def _acquire(path: str) -> bool:
    """Take the lock ``path`` (waiting at most :data:`WAIT_SECONDS`); False if it could not be had."""
    if path in _held:
        return False  # this process holds it already
    LOCK_DIR.mkdir(parents=True, exist_ok=True)
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o600)
    deadline = time.monotonic() + WAIT_SECONDS
    while True:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            _held[path] = fd
            return True
        except BlockingIOError:
            if time.monotonic() > deadline:
                os.close(fd)
                return False
            time.sleep(0.05)


def _release(path: str) -> None:
    fd = _held.pop(path, None)
    if fd is not None:
        fcntl.flock(fd, fcntl.LOCK_UN)
        os.close(fd)


class _FailedCompile(event.Listener):
    """Releases the lock of a compile that raised (a kernel that a test expects Numba to refuse)."""

    def on_start(self, _event):
        pass

    def on_end(self, ev):
        if ev.data is None or getattr(ev, "_exc_details", None) is None:  # (Numba's is_failed is inverted)
            return
        cache = getattr(ev.data.get("dispatcher"), "_cache", None)
        locks = _compiling.get(id(cache))
        if locks:
            _release(locks.pop())


def install() -> None:
    """Wrap ``PackageCache.load_overload`` and ``save_overload`` as the module docstring says (once)."""
    cls = compiled.PackageCache
    if getattr(cls, "_compile_once", False):
        return
    load, save = cls.load_overload, cls.save_overload

    def load_overload(self, sig, target_context):
        data = load(self, sig, target_context)
        if data is not None or not self._enabled:
            return data
        path = _lock_path(self, str(sig))
        if not _acquire(path):
            return None
        data = load(self, sig, target_context)  # saved by the process that held the lock?
        if data is not None:
            _release(path)
            return data
        _compiling.setdefault(id(self), []).append(path)
        return None  # compile, holding the lock until save_overload

    def save_overload(self, sig, data):
        try:
            save(self, sig, data)
        finally:
            path = _lock_path(self, str(sig))
            locks = _compiling.get(id(self), [])
            if path in locks:
                locks.remove(path)
                _release(path)

    cls.load_overload, cls.save_overload = load_overload, save_overload
    cls._compile_once = True
    event.register("numba:compile", _FailedCompile())
