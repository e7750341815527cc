"""Where the runs of a sweep execute: in this process, in a local process pool, or as Ray tasks.

Every backend runs the same worker, :func:`execute_run`, which learns one run and returns what it
produced (records, summary, learned model) or the error it hit; nothing is written by a worker. The
backends yield ``(index, payload)`` pairs as runs finish, in any order, and the driver
(:func:`ferl.experiments.sweep.run_sweep`) writes each run itself, so the three give identical files.
"""

from __future__ import annotations

import multiprocessing
import os
import traceback
from collections.abc import Iterator
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool

from ferl.experiments.config import RunConfig

BACKENDS = ("local", "ray")
RAY_MISSING = 'the ray backend needs Ray, which is not installed: pip install "ferl[ray]"'


class BackendUnavailable(RuntimeError):
    """The requested backend cannot be used here (Ray not installed, cluster unreachable)."""


def execute_run(config: RunConfig) -> dict:
    """Learn one run; ``{"ok": True, records, summary, approximator, trajectories}`` or
    ``{"ok": False, error, traceback}``.

    A run that diverges is a normal result (``summary["diverged"]``); only an exception (a bug, a
    missing data file) gives ``ok: False``.
    """
    try:
        from ferl.experiments.train import train

        result = train(config)
        return {
            "ok": True,
            "records": result.records,
            "summary": result.summary,
            "approximator": result.approximator,
            "trajectories": result.trajectories,
        }
    except Exception as exc:
        return failure(exc)


def failure(exc: BaseException, tb_text: str | None = None) -> dict:
    message = f"{type(exc).__name__}: {exc}".splitlines()[0] if str(exc) else type(exc).__name__
    return {"ok": False, "error": message, "traceback": tb_text or "".join(traceback.format_exception(exc))}


def default_jobs() -> int:
    """All the cores this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def _mp_context():
    # fork is unsafe once threads exist (numba, rich's refresh thread); forkserver starts workers from a
    # clean server process with ferl already imported, so a worker starts fast and loads the numba cache.
    if "forkserver" in multiprocessing.get_all_start_methods():
        ctx = multiprocessing.get_context("forkserver")
        ctx.set_forkserver_preload(["ferl.experiments.train"])
        return ctx
    return multiprocessing.get_context("spawn")


def run_inline(configs: list[RunConfig]) -> Iterator[tuple[int, dict]]:
    """One run after the other in this process (``jobs=1``)."""
    for i, config in enumerate(configs):
        yield i, execute_run(config)


def run_local(configs: list[RunConfig], jobs: int) -> Iterator[tuple[int, dict]]:
    """A ``ProcessPoolExecutor`` of ``jobs`` worker processes."""
    if jobs <= 1 or len(configs) <= 1:
        yield from run_inline(configs)
        return
    pool = ProcessPoolExecutor(max_workers=min(jobs, len(configs)), mp_context=_mp_context())
    try:
        futures = {pool.submit(execute_run, c): i for i, c in enumerate(configs)}
        pending = set(futures)
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for fut in done:
                try:
                    payload = fut.result()
                except BrokenProcessPool as exc:  # a worker was killed (out of memory, signal)
                    payload = failure(exc, f"a worker process died while running this run: {exc}\n")
                except Exception as exc:  # the result could not be sent back (pickling)
                    payload = failure(exc)
                yield futures[fut], payload
    except BaseException:  # interrupted (Ctrl-C, the driver stopped reading): stop the workers now
        for process in (getattr(pool, "_processes", None) or {}).values():
            process.terminate()
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    pool.shutdown(wait=True)


def import_ray():
    try:
        import ray
    except ImportError:
        raise BackendUnavailable(RAY_MISSING) from None
    return ray


def run_ray(configs: list[RunConfig], jobs: int | None, address: str | None) -> Iterator[tuple[int, dict]]:
    """:func:`execute_run` as Ray tasks, on the cluster at ``address`` or on a local Ray instance.

    When Ray is already initialised in this process it is used as it is. Otherwise ``ray.init(address)``
    connects to a cluster (``"auto"`` or ``"ray://host:10001"``; ferl must be installed on its nodes) or,
    with no address, starts a local Ray with ``jobs`` CPUs (all cores if None), shut down at the end.
    ``jobs`` also caps how many runs are in flight at once on a cluster. When the sweep is interrupted the
    runs in flight are cancelled.
    """
    ray = import_ray()
    started = False
    if not ray.is_initialized():
        kwargs = {"address": address} if address else {"num_cpus": jobs, "include_dashboard": False}
        try:
            ray.init(**kwargs, log_to_driver=False)
        except Exception as exc:
            raise BackendUnavailable(f"cannot start or reach Ray ({address or 'local'}): {exc}") from None
        started = True
    in_flight = {}  # object ref -> index of its config
    try:
        task = ray.remote(num_cpus=1, max_retries=0)(execute_run)
        queue = list(enumerate(configs))[::-1]
        cap = jobs if jobs else len(configs)
        while queue or in_flight:
            while queue and len(in_flight) < cap:
                i, config = queue.pop()
                in_flight[task.remote(config)] = i
            done, _ = ray.wait(list(in_flight), num_returns=1)
            for ref in done:
                i = in_flight.pop(ref)
                try:
                    payload = ray.get(ref)
                except Exception as exc:  # the worker died, or the task could not run
                    payload = failure(getattr(exc, "cause", None) or exc, str(exc))
                yield i, payload
    except BaseException:  # interrupted (Ctrl-C, SIGTERM, the driver stopped reading)
        for ref in in_flight:  # cancel the runs in flight: on a cluster they would go on after the sweep
            try:
                ray.cancel(ref, force=True)
            except Exception:  # already finished, or the cluster is gone: nothing left to stop
                pass
        raise
    finally:
        if started:
            ray.shutdown()
