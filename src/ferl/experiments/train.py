"""One learning run from a :class:`RunConfig`: build the task and the learner, learn, evaluate, save."""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import gymnasium as gym
import numpy as np

import ferl
from ferl.agents.sarsa import DivergedError, SarsaLambda
from ferl.atomic import atomic_path
from ferl.compiled import package_stamp
from ferl.engine import load_kernels
from ferl.engine import run as run_engine
from ferl.engine.checkpoint import check_compatible, load_checkpoint, restore_checkpoint, save_checkpoint
from ferl.engine.runner import empty_records
from ferl.experiments import results
from ferl.experiments.config import RunConfig, derive_seeds
from ferl.experiments.curves import plot_learning_curve
from ferl.experiments.provenance import provenance
from ferl.methods import method
from ferl.tasks import TASKS, task

#: The Gymnasium id of each task's environment (``ferl.tasks.Task.env_id``), by task name.
ENV_IDS = {name: t.env_id for name, t in TASKS.items()}


@dataclass
class RunResult:
    """What a run produced: the per-episode records, its summary (``run.json``), the learned model."""

    records: dict
    summary: dict
    approximator: object
    env: object
    trajectories: dict | None = None  # robot task: the Figure 8 paths (ferl.evaluation.robot_paths)


def make_env(config: RunConfig, **extra):
    """The Gymnasium environment of the run's task, with the run's environment options."""
    return gym.make(task(config.task).env_id, **config.env_kwargs, **extra)


def make_approximator(config: RunConfig, n_inputs, n_actions, init_seed):
    """The run's fresh approximator, built by its method (``ferl.methods``), in the run's dtype."""
    model = method(config.method).make(
        n_inputs,
        n_actions,
        config.hidden,
        seed=init_seed,
        scale=config.scale,
        bias_init_std=config.bias_init_std,
        weight_init_std=config.weight_init_std,
        scale_alpha=config.scale_alpha,
    )
    return model.astype(np.dtype(config.dtype))


def make_agent(config: RunConfig):
    """Environment, approximator and Sarsa(lambda) learner of a run, seeded from ``config.seed``."""
    env = make_env(config)
    env_seed, init_seed, policy_seed = derive_seeds(config.seed)
    n_inputs = int(np.prod(env.observation_space.shape))
    model = make_approximator(config, n_inputs, int(env.action_space.n), init_seed)
    agent = SarsaLambda(
        model,
        alpha=config.alpha,
        gamma=config.gamma,
        lam=config.lam,
        tau0=config.tau0,
        tauk=config.tauk,
        seed=policy_seed,
        traces=config.traces,
    )
    return env, agent, env_seed


def summarize(config, records, extra):
    reward = np.asarray(records["reward"])
    steps = np.asarray(records["steps"])
    last = slice(max(0, reward.size - 100), reward.size)
    return {
        "config": config.to_dict(),
        "seed": config.seed,
        "episodes_done": int(reward.size),
        "total_steps": int(steps.sum()),
        "final_mean_reward": float(reward[last].mean()) if reward.size else math.nan,
        "final_mean_steps": float(steps[last].mean()) if steps.size else math.nan,
        "ferl_version": ferl.__version__,
        "ferl_source_sha256": package_stamp(),
        "provenance": provenance(),
        **extra,
    }


def check_out_dir(directory, *, overwrite=False, resume=False) -> None:
    """Refuse, before anything runs, to replace a finished run (unless ``overwrite``) or to start an
    unfinished run with a checkpoint afresh (unless ``resume`` or ``overwrite``).

    Nothing in ``directory`` is touched here; a finished run there stays intact until the new run has
    learned and its files are written (:func:`save_run`).
    """
    directory = Path(directory)
    if directory.exists() and not directory.is_dir():
        raise ValueError(f"{directory}: exists and is not a directory")
    if overwrite:
        return
    if results.is_finished(directory):
        raise FileExistsError(
            f"{directory} holds a finished run; choose another directory, or overwrite it "
            "(ferl train --overwrite, train(..., overwrite=True))"
        )
    checkpoint = directory / results.CHECKPOINT_FILE
    if checkpoint.is_file() and not resume:
        raise FileExistsError(
            f"{directory} holds an unfinished run with a checkpoint; continue it (ferl train --resume, "
            "train(..., resume=True)) or start it again (--overwrite)"
        )


def train(
    config: RunConfig,
    out_dir: str | os.PathLike | None = None,
    *,
    on_progress: Callable[[dict[str, np.ndarray]], None] | None = None,
    chunk: int = 500,
    on_compile: Callable[[], None] | None = None,
    on_evaluate: Callable[[], None] | None = None,
    overwrite: bool = False,
    resume: bool = False,
    checkpoint: str | os.PathLike | None = None,
    checkpoint_every: float = 30.0,
) -> RunResult:
    """Run one learning run; write its files into ``out_dir`` when given.

    ``on_progress(records)`` is called every ``chunk`` episodes with the records so far; ``on_compile()``
    when the learning loop is compiled before the first episode (it was not in Numba's cache);
    ``on_evaluate()`` when learning is over and the task's evaluation of the policy begins (seconds on the
    robot task, more when its kernels compile on first use: nothing else reports progress then). A run that
    diverges stops there and is reported with ``diverged`` and ``diverged_episode`` in its summary.

    A finished run in ``out_dir`` is never replaced unless ``overwrite``; every check of the configuration
    and the environment happens before anything there changes. The state at an episode boundary is saved
    to ``checkpoint`` (default ``out_dir/checkpoint.npz``) at most every ``checkpoint_every`` seconds of
    learning; ``resume=True`` goes on from it, giving the episodes and parameters of an uninterrupted run
    bit for bit (``CheckpointMismatch`` when it belongs to another configuration or other code).
    """
    directory = Path(out_dir) if out_dir is not None else None
    if directory is not None:
        check_out_dir(directory, overwrite=overwrite, resume=resume)
        checkpoint = directory / results.CHECKPOINT_FILE if checkpoint is None else checkpoint
    checkpoint = Path(checkpoint) if checkpoint is not None else None
    env, agent, env_seed = make_agent(config)  # every check of the config and the environment
    stamp = {"config": config.to_dict(), "ferl_source_sha256": package_stamp()}
    previous, earlier_wall, earlier_cpu = None, 0.0, 0.0
    if resume and checkpoint is not None and checkpoint.is_file():
        previous = load_checkpoint(checkpoint)
        check_compatible(previous, checkpoint, stamp)
        earlier_wall = float(previous.meta.get("wall_seconds", 0.0))
        earlier_cpu = float(previous.meta.get("cpu_seconds", 0.0))
    load_seconds = load_kernels(agent, env, seed=env_seed, on_compile=on_compile)  # not in the learning time
    if previous is not None:
        restore_checkpoint(previous, agent, env, env_seed)
    if directory is not None:
        directory.mkdir(parents=True, exist_ok=True)
    diverged_at = None
    start = last_save = time.perf_counter()
    cpu_start = time.process_time()  # this process's CPU time: the wall time counts pauses and other work too

    def clocks():
        """(wall, CPU) seconds of learning so far, the time before a resume included."""
        return earlier_wall + time.perf_counter() - start, earlier_cpu + time.process_time() - cpu_start

    def so_far(new):
        return new if previous is None else _concat(previous.records, new)

    def on_chunk(new):
        nonlocal last_save
        records_now = so_far(new)
        now = time.perf_counter()
        if checkpoint is not None and now - last_save >= checkpoint_every:
            wall, cpu = clocks()
            meta = dict(stamp, wall_seconds=wall, cpu_seconds=cpu)
            save_checkpoint(checkpoint, agent, env, records_now, meta)
            last_save = now
        if on_progress is not None:
            on_progress(records_now)

    remaining = config.episodes - (previous.episodes_done if previous is not None else 0)
    try:
        records = run_engine(
            agent, env, remaining, seed=env_seed, chunk=chunk, on_chunk=on_chunk, resume=previous is not None
        )
    except DivergedError as err:
        records = getattr(err, "records", None) or empty_records(task(config.task).record_keys)
        diverged_at = err.episode
    records = results.episode_table(so_far(records))  # as episodes.parquet holds them (robot goals by name)
    wall, cpu = clocks()
    extra = {
        "wall_seconds": wall,
        "cpu_seconds": cpu,
        "kernel_load_seconds": load_seconds,
        "diverged": diverged_at is not None,
        "diverged_episode": diverged_at,
        "data_source": getattr(env.unwrapped, "data_source", "simulation"),
    }
    if previous is not None:
        extra["resumed_at_episode"] = previous.episodes_done
    if getattr(agent.approximator, "learns_scale", False):
        extra["final_scale"] = agent.approximator.scale  # the learned Z at the end (ferl.approximators.rbm)
    if on_evaluate is not None:
        on_evaluate()
    evaluation = task(config.task).evaluation_module.evaluate_learning(
        agent.approximator, env, agent, records, diverged_at is not None
    )
    extra.update(evaluation.summary)
    trajectories = evaluation.trajectories
    summary = summarize(config, records, extra)
    if directory is not None:
        save_run(directory, config, records, summary, agent.approximator, trajectories)
    if checkpoint is not None:
        checkpoint.unlink(missing_ok=True)
    return RunResult(records, summary, agent.approximator, env, trajectories)


def _concat(first: dict, second: dict) -> dict:
    """The records of two stretches of a run (the second may be empty, without the task's own columns)."""
    return {k: np.concatenate([np.asarray(first[k]), np.asarray(second.get(k, first[k][:0]))]) for k in first}


def save_run(directory: Path, config, records, summary, approximator, trajectories=None):
    """Write the run's files, ``run.json`` last (with the list of the files and their sizes, which is
    what makes the run finished: :func:`ferl.experiments.results.check_finished`).

    An earlier run's ``run.json`` in ``directory`` is removed first, so that no moment has the old
    marker beside new files.
    """
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    (directory / results.RUN_FILE).unlink(missing_ok=True)
    names = [results.EPISODES_FILE, results.PARAMS_FILE]
    results.write_episodes(directory / results.EPISODES_FILE, records)
    if trajectories is not None:
        results.write_episodes(directory / results.TRAJECTORIES_FILE, trajectories)
        names.append(results.TRAJECTORIES_FILE)
    approximator.save(directory / results.PARAMS_FILE)
    if len(records["reward"]):
        title = f"{config.method} on the {config.task}, seed {config.seed}"
        with atomic_path(directory / results.CURVE_FILE) as tmp:
            plot_learning_curve(records, tmp, title=title)
    summary = dict(summary, files=results.file_list(directory, names))
    results.write_json(directory / results.RUN_FILE, summary)


@dataclass
class StoredRun:
    """A finished run read back from its directory, with its environment rebuilt as it was."""

    config: RunConfig
    summary: dict
    records: dict
    approximator: object
    env: object  # reset with the run's environment seed: the same image sets (digit floor) as in learning


def load_run(directory: str | os.PathLike) -> StoredRun:
    """Read a run directory written by :func:`train` and rebuild its environment and learned model."""
    from ferl.approximators.base import load_approximator

    directory = Path(directory)
    summary = results.check_finished(directory)
    config = RunConfig(**summary["config"])
    records = results.read_episodes(directory / results.EPISODES_FILE)
    approximator = load_approximator(directory / results.PARAMS_FILE)
    env = make_env(config)
    env_seed, _, _ = derive_seeds(config.seed)
    env.reset(seed=env_seed)
    return StoredRun(config, summary, records, approximator, env)
