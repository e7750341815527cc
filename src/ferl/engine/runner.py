"""Chunked driver of the compiled loops, with progress callbacks and divergence reporting.

Each task's compiled loop is the module its table entry names (``ferl.tasks.Task.loop``, e.g.
``ferl.engine.loops.digit_floor``), imported by name when the task first runs; its ``run_chunk(agent, env,
traces, first_episode, n, reset_first, max_steps) -> (done, records)`` runs one chunk of episodes through
the generic episode loop of :mod:`ferl.engine.loop`.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import gymnasium as gym
import numpy as np

from ferl import compiled
from ferl.agents import image_traces
from ferl.agents.sarsa import DivergedError, SarsaLambda, check_env
from ferl.checks import episode_count
from ferl.tasks import TASKS, load, task_of_env
from ferl.wrappers import neutral_step_limit

RECORD_KEYS = ("episode", "reward", "steps", "tau")
#: The dtype of each record: episode and step counts, and every task's own records (codes, counts), are
#: integers.
RECORD_DTYPES = {
    "episode": np.int64,
    "reward": np.float64,
    "steps": np.int64,
    "tau": np.float64,
    **{key: np.int64 for spec in TASKS.values() for key in spec.record_keys},
}


def empty_records(task_keys=()):
    """The records of no episode: an empty array of its dtype for each of :data:`RECORD_KEYS` and the
    task's own ``task_keys`` (``ferl.tasks.Task.record_keys``)."""
    return {key: np.zeros(0, dtype=RECORD_DTYPES[key]) for key in RECORD_KEYS + tuple(task_keys)}


#: Whether a loop whose states have keys (the digit floor's: its module's ``state_keys``) keeps the input
#: layer's traces per state (``ferl.agents.image_traces``) where they apply; False runs the row traces that
#: every other loop uses (the tests compare the two).
IMAGE_TRACES = True


def loop_module(spec):
    """The compiled-loop module of task ``spec`` (``ferl.tasks.Task.loop``, a module name, loaded here so
    that the task table imports nothing above it)."""
    return load(spec.loop)


def chunk_traces(module, agent, env):
    """The traces the loop of ``module`` learns with: per-state traces (``ferl.agents.image_traces``) when
    the module's states have keys (its ``state_keys``), :data:`IMAGE_TRACES` is on and they apply to the
    learner; the learner's own otherwise."""
    keys = getattr(module, "state_keys", None)
    traces = agent.traces
    if keys is not None and IMAGE_TRACES and image_traces.applies(traces, agent.gamma, agent.lam):
        traces = image_traces.image_traces(traces, keys(env.unwrapped))  # the states are binary images
    return traces


#: The step limit of the compiled loops for an environment without a ``TimeLimit``: none, in effect.
NO_STEP_LIMIT = np.iinfo(np.int64).max


def _compiled_loop(env):
    """``(compiled-loop module, step limit)`` of the compiled loop for ``env``, or ``(None, None)``.

    The loop runs on ``env.unwrapped`` (a paper task itself, not a subclass), below the wrappers, so it is
    used only when every wrapper is one whose effect it reproduces (``ferl.wrappers.NEUTRAL_WRAPPERS``): the
    step limit is that of the shortest ``TimeLimit``. The loop is the task's (``ferl.tasks.Task.loop``).
    """
    spec = task_of_env(env.unwrapped)
    if spec is None or not spec.loop:
        return None, None
    module = loop_module(spec)
    neutral, limit = neutral_step_limit(env)
    if not neutral:
        return None, None
    return module, NO_STEP_LIMIT if limit is None else limit


def uses_compiled_loop(env) -> bool:
    """Whether :func:`run` takes the compiled loop for ``env`` (a paper task whose wrappers are all neutral:
    ``ferl.wrappers.NEUTRAL_WRAPPERS``); otherwise it runs ``SarsaLambda.learn``, through every wrapper."""
    return _compiled_loop(env)[0] is not None


def load_kernels(
    agent: SarsaLambda, env: gym.Env, *, seed: int | None = None, on_compile: Callable[[], None] | None = None
) -> float:
    """Compile the compiled episode loop for this learner and environment, or load it from Numba's cache,
    without running an episode; returns the seconds it took (0 for environments without one).
    ``on_compile()`` is called when it starts compiling (not when the loop is in Numba's cache).

    The first ``run`` in a process does this anyway; calling it first keeps that time (about a second from
    the cache, tens of seconds cold) out of a timing of the learning. The loop is called for zero episodes,
    after ``env.reset(seed=seed)`` (the environment's arrays exist only after a reset): pass the ``seed``
    that the following ``run`` gets, whose own first reset then starts from the same state.
    """
    module, max_steps = _compiled_loop(env)
    if module is None:
        return 0.0
    check_env(agent.approximator, env)
    with compiled.on_compile(on_compile or (lambda: None)):
        env.reset(seed=seed)
        start = time.perf_counter()
        traces = chunk_traces(module, agent, env)
        module.run_chunk(agent, env, traces, agent.episodes_done, 0, False, max_steps)
    return time.perf_counter() - start


def run(
    agent: SarsaLambda,
    env: gym.Env,
    n_episodes: int,
    *,
    seed: int | None = None,
    chunk: int = 1000,
    on_chunk: Callable[[dict[str, np.ndarray]], None] | None = None,
    resume: bool = False,
) -> dict[str, np.ndarray]:
    """Learn for ``n_episodes`` episodes; returns per-episode arrays (``episode``, ``reward``, ``steps``,
    ``tau``, and for the robot task ``goal``, ``start_area`` and ``collisions``). Counts are int64; the
    robot's ``goal`` and ``start_area`` are integer codes, indices into ``ferl.envs.robot_world.CORNERS``
    and ``START_AREAS`` (``ferl.experiments.results.episode_column`` turns them into the names that
    ``episodes.parquet`` holds).

    The compiled loop runs for the two paper tasks when their wrappers are all neutral
    (:func:`uses_compiled_loop`); any other environment, or a paper task inside another wrapper (a reward
    transform, episode statistics, an observation wrapper), runs ``agent.learn``, which steps through every
    wrapper; its records are ``episode``, ``reward``, ``steps`` and ``tau``. Both loops give the same
    episodes. ``seed`` seeds the environment's first reset (as ``SarsaLambda.learn`` does).
    ``on_chunk(records)`` is called after every ``chunk`` episodes with the arrays so far, for progress
    displays. Raises
    :class:`DivergedError` when Q becomes NaN or infinite; the episodes before it are in its ``records``.

    ``resume=True`` goes on from a state restored at an episode boundary
    (:func:`ferl.engine.checkpoint.restore_checkpoint`): no first reset, and the first episode starts as
    every later episode does (its images, or the robot's pose and goal, drawn anew).
    """
    n_episodes = episode_count(n_episodes)
    module, max_steps = _compiled_loop(env)
    check_env(agent.approximator, env)
    if module is None:
        out = agent.learn(env, n_episodes, seed=None if resume else seed)
        return {k: np.array([r[k] for r in out]) for k in RECORD_KEYS}

    parts: dict[str, list] = {key: [empty] for key, empty in empty_records().items()}

    def records():
        return {k: np.concatenate(v) for k, v in parts.items()}

    done_total = 0
    while done_total < n_episodes:
        n = min(chunk, n_episodes - done_total)
        reset_first = done_total > 0 or resume  # else the first episode starts from this reset, as in learn
        if done_total == 0 and not resume:
            env.reset(seed=seed)
        first = agent.episodes_done
        traces = chunk_traces(module, agent, env)
        done, out = module.run_chunk(agent, env, traces, first, n, reset_first, max_steps)
        parts.setdefault("episode", []).append(np.arange(first, first + done))
        for key, values in out.items():
            parts.setdefault(key, []).append(values[:done])
        agent.episodes_done += done
        done_total += done
        if on_chunk is not None:
            on_chunk(records())
        if done < n:
            err = DivergedError(agent.episodes_done)
            err.records = records()
            raise err
    return records()
