"""A pool of worker processes for the runs of a sweep that stops cleanly, whatever happens to it.

Written for what ``concurrent.futures.ProcessPoolExecutor`` does not survive:

- **Ctrl-C or SIGTERM to the driver** (or to its whole process group): the driver only notes the signal
  (:func:`ferl.experiments.interrupts.deferred_interrupts`) and, at most ``POLL_SECONDS`` later, stops every
  worker and raises ``KeyboardInterrupt`` / ``Terminated`` from its own loop. Workers ignore SIGINT, so a
  Ctrl-C to the process group prints no traceback from them.
- **The driver killed outright** (``kill -9``, the out-of-memory killer): every worker notices its
  parent's death and exits (Linux: ``PR_SET_PDEATHSIG``; everywhere: a thread that watches the parent pid,
  and the end of file on its task pipe). Workers write nothing (the driver writes each run), so nothing is
  left half-written. No helper process (forkserver, executor thread) is left behind.
- **A worker killed** (out of memory, a signal): its run is started again in a new worker, once; only a
  run whose worker dies twice is reported as failed, and every other run goes on.

Each worker is a ``spawn``-ed process (no ``fork`` of a driver that has threads) that runs tasks one at a
time over its own pipe.

A task may wait for another (``after``): it starts only once that one has finished, preferably in the
worker that ran it. A sweep uses this to compile each specialization of its kernels once, in one worker,
before the runs that need it (:func:`ferl.experiments.backends.run_local`). This module imports nothing
of the layers above it (the backends give it what to run and what a death gives).
"""

from __future__ import annotations

import ctypes
import multiprocessing
import os
import signal
import sys
import threading
import time
import warnings
from collections import deque
from collections.abc import Callable, Iterator
from multiprocessing import resource_tracker
from multiprocessing.connection import wait

from ferl.experiments.interrupts import deferred_interrupts

__all__ = ["MAX_ATTEMPTS", "POLL_SECONDS", "WorkerDied", "WorkerPool"]

POLL_SECONDS = 0.2  # how often the driver looks at a received signal while it waits for results
MAX_ATTEMPTS = 2  # a run whose worker dies is started again once
STOP_GRACE_SECONDS = 2.0  # a stopped worker is killed if it has not exited by then
PR_SET_PDEATHSIG = 1


def _die_with_parent(parent_pid: int) -> None:
    """Exit as soon as the process ``parent_pid`` is gone (it may be killed without a word)."""
    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(PR_SET_PDEATHSIG, signal.SIGKILL)
        except (OSError, AttributeError):  # no prctl: the watcher thread below still works
            pass

    def watch():
        while True:
            if os.getppid() != parent_pid:
                os._exit(1)
            time.sleep(1.0)

    if os.getppid() != parent_pid:  # died before the death signal was armed
        os._exit(1)
    threading.Thread(target=watch, name="ferl-parent-watch", daemon=True).start()


def _block_sigint() -> bool:
    if not hasattr(signal, "pthread_sigmask"):
        return False
    return signal.SIGINT not in signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})


def _worker_main(conn, parent_pid: int, function: Callable) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the driver decides what a Ctrl-C stops
    if hasattr(signal, "pthread_sigmask"):
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})  # blocked by the driver for the start
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    _die_with_parent(parent_pid)
    while True:
        try:
            task = conn.recv()
        except (EOFError, OSError):  # the driver is gone
            return
        if task is None:
            return
        index, args = task
        result = function(*args)
        try:
            conn.send((index, result))
        except (BrokenPipeError, OSError):
            return


class _Worker:
    def __init__(self, ctx, function):
        self.function = function
        self.conn, child = ctx.Pipe(duplex=True)
        self.process = ctx.Process(
            target=_worker_main, args=(child, os.getpid(), function), name="ferl-worker", daemon=True
        )
        # Ctrl-C blocked while the child starts: it inherits the mask, so a Ctrl-C to the process group
        # during its start-up stays pending until it ignores SIGINT (no traceback from its imports); here
        # a Ctrl-C that arrived meanwhile is delivered once the mask is put back.
        blocked = _block_sigint()
        try:
            self.process.start()
        finally:
            if blocked:
                signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
        child.close()
        self.index = None  # the task it is running
        self.prepared = set()  # the tasks it has run, and those they waited for (see WorkerPool.run)

    def give(self, index, args):
        self.index = index
        try:
            self.conn.send((index, args))
        except (BrokenPipeError, OSError):  # it died meanwhile: the pool sees its sentinel and replaces it
            pass

    def stop(self):
        """Ask the worker to exit; terminate it when it is busy."""
        try:
            if self.index is None:
                self.conn.send(None)
            else:
                self.process.terminate()
        except (BrokenPipeError, OSError):
            pass


class WorkerDied(RuntimeError):
    """The default result of a task whose worker died ``MAX_ATTEMPTS`` times (see ``on_death``)."""


class WorkerPool:
    """``with WorkerPool(n) as pool: for index, result in pool.run(f, tasks): ...``

    ``f`` must be importable by name (a module-level function); ``tasks`` is a list of argument tuples.
    Results come as the runs finish, in any order, as ``(index into tasks, f(*task))``. If a worker dies
    while running a task, the task is run again in a new worker; after ``MAX_ATTEMPTS`` deaths the result
    is ``on_death(index, exitcode)`` (by default a :class:`WorkerDied`). ``describe(index)`` names a task
    in the warning of a death (default ``"run <index + 1>"``).
    """

    def __init__(self, n_workers: int, on_death=None, describe=None):
        if n_workers < 1:
            raise ValueError(f"n_workers must be at least 1, got {n_workers}")
        self.n_workers = n_workers
        self.on_death = on_death or _worker_died
        self.describe = describe or (lambda index: f"run {index + 1}")
        self._ctx = multiprocessing.get_context("spawn")
        self._workers: list[_Worker] = []

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def run(
        self, function: Callable, tasks: list[tuple], after: list[int | None] | None = None
    ) -> Iterator[tuple[int, object]]:
        """``(index, f(*tasks[index]))`` as the tasks finish. ``after[i]``, when given and not None, is the
        index of an earlier task (``after[i] < i``) that must have finished (with any result) before task
        ``i`` starts; a worker takes such a task preferably after the one it waits for ran in it (what it
        loaded stays loaded there). Tasks that others wait for go first."""
        plan = _Plan(len(tasks), after)
        # multiprocessing's resource tracker starts with the first worker, and its start unblocks SIGINT
        # (see _Worker): start it first, so that every worker starts with Ctrl-C blocked.
        resource_tracker.ensure_running()
        with deferred_interrupts() as interrupt:
            self._workers = [_Worker(self._ctx, function) for _ in range(min(self.n_workers, len(tasks)))]
            self._feed_idle(plan, tasks)
            while any(w.index is not None for w in self._workers):
                busy = [w for w in self._workers if w.index is not None]
                wait([w.conn for w in busy] + [w.process.sentinel for w in busy], timeout=POLL_SECONDS)
                interrupt.check()
                outcomes = []
                for worker in busy:
                    outcome = self._collect(worker, function, plan)
                    if outcome is not None:
                        plan.finished[outcome[0]] = True
                        outcomes.append(outcome)
                self._feed_idle(plan, tasks)  # before the caller handles the results: no worker waits for it
                for outcome in outcomes:
                    yield outcome
                    interrupt.check()

    def _collect(self, worker, function, plan):
        """``(index, result)`` if ``worker`` has finished its task, else None (still running, or died and
        its task queued again)."""
        if worker.conn.poll():
            try:
                index, result = worker.conn.recv()
            except (EOFError, OSError):  # the pipe closed: the worker died
                return self._replace(worker, function, plan)
            worker.index = None
            return index, result
        if not worker.process.is_alive():
            return self._replace(worker, function, plan)
        return None

    def _feed_idle(self, plan, tasks):
        for i, worker in enumerate(self._workers):
            if worker.index is not None:
                continue
            if not worker.process.is_alive():  # died while idle: nothing of it to redo
                worker.conn.close()
                worker = self._workers[i] = _Worker(self._ctx, worker.function)
            index = plan.take(worker.prepared)
            if index is None:
                return
            plan.attempts[index] += 1
            worker.prepared.add(index)
            if plan.after[index] is not None:
                worker.prepared.add(plan.after[index])
            worker.give(index, tasks[index])

    def _replace(self, worker, function, plan):
        """A worker died running its task: a new worker in its place; None when the task is queued again,
        ``(index, failure)`` when it has died ``MAX_ATTEMPTS`` times."""
        worker.process.join(timeout=1.0)
        index, code = worker.index, worker.process.exitcode
        worker.conn.close()
        self._workers[self._workers.index(worker)] = _Worker(self._ctx, function)
        if plan.attempts[index] < MAX_ATTEMPTS:
            warnings.warn(
                f"a worker process died (exit code {code}) while running {self.describe(index)}; "
                "it is started again in a new worker",
                stacklevel=2,
            )
            plan.requeue(index)
            return None
        return index, self.on_death(index, code)

    def close(self):
        """Stop every worker (at once, busy or not) and wait for them; idempotent."""
        for worker in self._workers:
            worker.stop()
        deadline = time.monotonic() + STOP_GRACE_SECONDS
        for worker in self._workers:
            worker.process.join(timeout=max(0.0, deadline - time.monotonic()))
            if worker.process.is_alive():
                worker.process.kill()
                worker.process.join(timeout=1.0)
            worker.conn.close()
        self._workers = []


class _Plan:
    """The tasks of a :meth:`WorkerPool.run` not started yet, what each waits for, and which have finished."""

    def __init__(self, n_tasks, after):
        after = [None] * n_tasks if after is None else list(after)
        if len(after) != n_tasks:
            raise ValueError(f"after has {len(after)} entries for {n_tasks} tasks")
        for i, first in enumerate(after):
            if first is not None and not 0 <= first < i:
                raise ValueError(f"task {i} waits for task {first}: it must wait for an earlier task")
        self.after = after
        self.awaited = {first for first in after if first is not None}
        self.queue = deque(range(n_tasks))
        self.awaited_queued = len(self.awaited)  # how many of the queue others wait for
        self.attempts = [0] * n_tasks
        self.finished = [False] * n_tasks

    def take(self, prepared) -> int | None:
        """The next task to start in a worker that has run the tasks ``prepared``, out of the queue; None
        when every task left waits for one not finished. First a task that others wait for, then one whose
        wait was on a task of ``prepared``, then the first in order."""
        best, best_rank = None, 3
        for index in self.queue:
            first = self.after[index]
            if first is not None and not self.finished[first]:
                continue
            rank = 0 if index in self.awaited else 1 if first in prepared else 2
            if rank < best_rank:
                best, best_rank = index, rank
                if rank == 0 or (rank == 1 and not self.awaited_queued):
                    break
        if best is not None:
            self.queue.remove(best)
            self.awaited_queued -= best in self.awaited
        return best

    def requeue(self, index):
        """Put a started task back at the front of the queue (its worker died)."""
        self.queue.appendleft(index)
        self.awaited_queued += index in self.awaited


def _worker_died(index, exitcode):
    reason = f"signal {-exitcode}" if exitcode is not None and exitcode < 0 else f"exit code {exitcode}"
    return WorkerDied(f"the worker process running this task died {MAX_ATTEMPTS} times ({reason})")
