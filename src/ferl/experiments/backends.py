"""Where the runs of a sweep execute: in this process, in a local process pool, or as Ray tasks.

Every backend runs the same worker, :func:`execute_run`, which learns one run and returns what it
produced (records, summary, learned model) or the error it hit; nothing is written by a worker. The
backends yield ``(index, payload)`` pairs as runs finish, in any order, and the driver
(:func:`ferl.experiments.sweep.run_sweep`) writes each run itself, so the three give identical files.

**Compiling once.** On a cold Numba cache a run spends most of its time compiling its kernels, once per
specialization (the method's model, the task, the dtype, the trace type: :func:`kernel_key`). The local
pool compiles each specialization that more than one run needs once, in one worker
(:func:`compile_kernels`), before those runs start; different specializations compile in different workers
at the same time, and the other workers load them from Numba's on-disk cache (``ferl.compiled``).
"""

from __future__ import annotations

import os
import traceback
from collections.abc import Iterator
from pathlib import Path

from ferl.experiments.config import RunConfig
from ferl.experiments.workers import MAX_ATTEMPTS, WorkerPool

BACKENDS = ("local", "ray")
RAY_MISSING = 'the ray backend needs Ray, which is not installed: pip install "ferl[ray]"'


class BackendUnavailable(RuntimeError):
    """The requested backend cannot be used here (Ray not installed, cluster unreachable)."""


def execute_run(config: RunConfig, checkpoint=None) -> dict:
    """Learn one run; ``{"ok": True, records, summary, approximator, trajectories}`` or
    ``{"ok": False, error, traceback}``.

    A run that diverges is a normal result (``summary["diverged"]``); only an exception (a bug, a
    missing data file) gives ``ok: False``. With a ``checkpoint`` path the run saves its state there as it
    goes and, if a checkpoint of the same run and code is there already, goes on from it (one of another
    run or of other code is discarded).
    """
    try:
        from ferl.engine.checkpoint import CheckpointMismatch
        from ferl.experiments.train import train

        try:
            result = train(config, checkpoint=checkpoint, resume=checkpoint is not None)
        except CheckpointMismatch:
            Path(checkpoint).unlink(missing_ok=True)
            result = train(config, checkpoint=checkpoint)
        return {
            "ok": True,
            "records": result.records,
            "summary": result.summary,
            "approximator": result.approximator,
            "trajectories": result.trajectories,
        }
    except Exception as exc:
        return failure(exc)


def compile_kernels(config: RunConfig) -> dict:
    """Compile the kernels of a run of ``config`` (or load them from Numba's cache) without learning: its
    compiled loop (``ferl.engine.load_kernels``) and its action values of an observation (what the task's
    evaluation calls), on a learner and an environment of its own; ``{"ok": True, "seconds": ...}`` or a
    :func:`failure`. Nothing of the run itself is touched: its results are those it gives without this."""
    try:
        import time

        from ferl.engine import load_kernels
        from ferl.experiments.train import make_agent

        start = time.perf_counter()
        env, agent, env_seed = make_agent(config)
        load_kernels(agent, env, seed=env_seed)
        observation, _ = env.reset(seed=env_seed)
        agent.approximator.values(observation)
        return {"ok": True, "seconds": time.perf_counter() - start}
    except Exception as exc:  # the run itself will meet it again, and report it
        return failure(exc)


def kernel_key(config: RunConfig) -> tuple:
    """What picks the specialization of a run's compiled kernels: runs with the same key use the same
    machine code. The task, the method's model (its class and fixed options), the dtype, the trace type,
    whether Z is learned and whether traces last beyond one step (``gamma * lam > 0``). Only a hint for
    scheduling: a key that is too coarse or too fine costs a compile or a cache load, never a result."""
    from ferl.methods import method

    model = method(config.method)
    return (
        config.task,
        model.approximator.__module__,
        model.approximator.__qualname__,
        tuple(sorted(model.options.items())),
        config.dtype,
        config.traces,
        bool(config.scale_alpha),
        config.gamma * config.lam > 0.0,
    )


def call(function, *args):
    """``function(*args)``: the one function of the local pool's workers, which run several kinds of task."""
    return function(*args)


def failure(exc: BaseException, tb_text: str | None = None) -> dict:
    message = f"{type(exc).__name__}: {exc}".splitlines()[0] if str(exc) else type(exc).__name__
    return {"ok": False, "error": message, "traceback": tb_text or "".join(traceback.format_exception(exc))}


def default_jobs() -> int:
    """All the cores this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def run_inline(configs: list[RunConfig], checkpoints=None) -> Iterator[tuple[int, dict]]:
    """One run after the other in this process (``jobs=1``)."""
    for i, config in enumerate(configs):
        yield i, execute_run(config, checkpoints[i] if checkpoints else None)


def run_local(configs: list[RunConfig], jobs: int, checkpoints=None) -> Iterator[tuple[int, dict]]:
    """A pool of ``jobs`` worker processes (:mod:`ferl.experiments.workers`); ``jobs=1`` runs inline.

    Each :func:`kernel_key` that several runs share is compiled once first (:func:`compile_kernels`), and
    its runs start when it is done, preferably in the worker that compiled it; while one worker compiles,
    another compiles a different specialization or runs one already compiled. So no two workers compile
    the same kernels side by side on a cold cache."""
    if jobs <= 1 or len(configs) <= 1:
        yield from run_inline(configs, checkpoints)
        return
    keys = [kernel_key(config) for config in configs]
    shared = [key for key in dict.fromkeys(keys) if keys.count(key) > 1]
    first_run = {key: keys.index(key) for key in shared}
    compile_of = {key: i for i, key in enumerate(shared)}  # the compile tasks come first
    tasks = [(compile_kernels, configs[first_run[key]]) for key in shared]
    tasks += [(execute_run, c, checkpoints[i] if checkpoints else None) for i, c in enumerate(configs)]
    after = [None] * len(shared) + [compile_of.get(key) for key in keys]
    n_compiles = len(shared)

    def describe(index):
        if index < n_compiles:
            return f"the compile of the kernels of run {first_run[shared[index]] + 1}"
        return f"run {index - n_compiles + 1}"

    with WorkerPool(min(jobs, len(configs)), on_death=death_payload, describe=describe) as pool:
        for index, payload in pool.run(call, tasks, after):
            if index >= n_compiles:  # a compile's result is only that its runs may start
                yield index - n_compiles, payload


def death_payload(index, exitcode) -> dict:
    """The failure of a task whose worker died ``MAX_ATTEMPTS`` times (``WorkerPool``'s ``on_death``)."""
    reason = f"signal {-exitcode}" if exitcode is not None and exitcode < 0 else f"exit code {exitcode}"
    exc = RuntimeError(f"the worker process running this run died {MAX_ATTEMPTS} times ({reason})")
    return failure(exc, f"{exc}\n")


def import_ray():
    try:
        import ray
    except ImportError:
        raise BackendUnavailable(RAY_MISSING) from None
    return ray


def run_ray(
    configs: list[RunConfig], jobs: int | None, address: str | None, checkpoints=None
) -> Iterator[tuple[int, dict]]:
    """:func:`execute_run` as Ray tasks, on the cluster at ``address`` or on a local Ray instance.

    When Ray is already initialised in this process it is used as it is. Otherwise ``ray.init(address)``
    connects to a cluster (``"auto"`` or ``"ray://host:10001"``; ferl must be installed on its nodes) or,
    with no address, starts a local Ray with ``jobs`` CPUs (all cores if None), shut down at the end.
    ``jobs`` also caps how many runs are in flight at once on a cluster. When the sweep is interrupted the
    runs in flight are cancelled.

    ``checkpoints`` (a path per config, as for :func:`run_local`) are used only on the local Ray instance
    this function starts itself: its tasks run on this machine and see these paths, so an interrupted
    sweep resumes its runs from them. On a cluster, or a Ray the caller started, the paths may not exist
    where the tasks run; there the runs go without checkpoints.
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
    if address or not started:  # tasks elsewhere may not see this machine's paths
        checkpoints = None
    in_flight = {}  # object ref -> index of its config
    try:
        # A task whose worker or node died is run again once (as the local pool does); a run that raises is
        # not (execute_run returns its error as a result).
        task = ray.remote(num_cpus=1, max_retries=1)(execute_run)
        queue = list(enumerate(configs))[::-1]
        cap = jobs if jobs else len(configs)
        while queue or in_flight:
            while queue and len(in_flight) < cap:
                i, config = queue.pop()
                in_flight[task.remote(config, checkpoints[i] if checkpoints else None)] = i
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
