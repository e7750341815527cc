"""Ctrl-C and SIGTERM: the two ways a user (or a batch scheduler) stops a run or a sweep.

Both stop the work the same way and leave what was finished: Ctrl-C raises ``KeyboardInterrupt``, SIGTERM
raises :class:`Terminated` (a ``KeyboardInterrupt`` too, so one ``except`` handles both).

Raising from a signal handler is only safe where Python code of one's own is running. A driver of worker
processes spends its time elsewhere (in a ``select``, in a weakref callback, in a pickle), where an exception
from a handler can be swallowed ("Exception ignored in ...") or leave the driver half torn down. So
:func:`deferred_interrupts` turns both signals into a flag that the driver's loop checks at a point of its
choosing (:meth:`Deferred.check`).
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager

__all__ = ["Deferred", "Terminated", "deferred_interrupts", "raise_on_sigterm"]


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised where Ctrl-C raises KeyboardInterrupt."""


@contextmanager
def raise_on_sigterm() -> Iterator[None]:
    """Within the block, SIGTERM raises :class:`Terminated` (as Ctrl-C raises KeyboardInterrupt)."""

    def handler(signum, frame):
        raise Terminated

    if threading.current_thread() is not threading.main_thread():  # signals reach the main thread only
        yield
        return
    previous = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


class Deferred:
    """The signal received inside :func:`deferred_interrupts`, if any."""

    def __init__(self):
        self.signum = None

    def set(self, signum, frame=None):
        if self.signum is None:
            self.signum = signum

    def check(self) -> None:
        """Raise ``KeyboardInterrupt`` (SIGINT) or :class:`Terminated` (SIGTERM) if one was received."""
        if self.signum == signal.SIGTERM:
            raise Terminated
        if self.signum is not None:
            raise KeyboardInterrupt


@contextmanager
def deferred_interrupts() -> Iterator[Deferred]:
    """Within the block SIGINT and SIGTERM only set a flag; call ``.check()`` where raising is safe.

    Outside the main thread (where handlers cannot be installed) the flag never gets set.
    """
    deferred = Deferred()
    if threading.current_thread() is not threading.main_thread():
        yield deferred
        return
    previous = {}
    for s in (signal.SIGINT, signal.SIGTERM):
        if (
            signal.getsignal(s) is not signal.SIG_IGN
        ):  # an ignored signal (a background job's SIGINT) stays so
            previous[s] = signal.signal(s, deferred.set)
    try:
        yield deferred
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
