"""Steps per second of the compiled learning engine (``ferl bench``); never a pass/fail test.

Each measurement builds a fresh learner from the run configuration of Table 1 (``resolve_config``), runs two
episodes to compile (or load Numba's cache), then times the next ``episodes`` learning episodes on one core.
The full suite, with the NumPy baseline, compile times, memory and multi-core throughput, is
``benchmarks/bench.py`` in the source tree.

:func:`benchmark_frozen_lake` times the Python loop of ``SarsaLambda.learn`` on a user's environment
(FrozenLake with one-hot observations) and splits its time into the environment's and ferl's.
"""

from __future__ import annotations

import time

import gymnasium as gym
import numpy as np

from ferl import methods as methods_
from ferl import tasks
from ferl.agents.sarsa import SarsaLambda
from ferl.approximators.base import PAPER_WEIGHT_INIT_STD
from ferl.engine import run as run_engine
from ferl.experiments.config import METHODS, resolve_config
from ferl.experiments.train import make_agent

WARMUP_EPISODES = 2
#: ``ferl bench --task frozenlake``: the Python loop on a user's environment, and its episodes.
FROZEN_LAKE, FROZEN_LAKE_EPISODES = "frozenlake", 3000


def benchmark_engine(task, method, episodes, seed=0, dtype="float64", env_kwargs=None):
    """Time ``episodes`` learning episodes of one (task, method) after a short warm-up that compiles.

    Returns ``{"task", "method", "dtype", "steps", "seconds", "steps_per_second", "us_per_step",
    "cpu_seconds"}`` (wall-clock seconds, and the process's CPU time over the same episodes).
    """
    config = resolve_config(task, method, episodes=episodes, seed=seed, dtype=dtype, env_kwargs=env_kwargs)
    env, agent, env_seed = make_agent(config)
    run_engine(agent, env, WARMUP_EPISODES, seed=env_seed)
    start, cpu = time.perf_counter(), time.process_time()
    records = run_engine(agent, env, episodes, chunk=episodes)
    seconds, cpu_seconds = time.perf_counter() - start, time.process_time() - cpu
    steps = int(records["steps"].sum())
    return {
        "task": task,
        "method": method,
        "dtype": dtype,
        "steps": steps,
        "seconds": seconds,
        "steps_per_second": steps / seconds,
        "us_per_step": 1e6 * seconds / steps,
        "cpu_seconds": cpu_seconds,
    }


def benchmark_task(task, episodes, seed=0, methods=METHODS, dtype="float64", env_kwargs=None):
    """:func:`benchmark_engine` of each of ``methods`` on ``task`` (a name of ``ferl.tasks.TASKS``)."""
    return [benchmark_engine(task, m, episodes, seed, dtype, env_kwargs=env_kwargs) for m in methods]


def benchmark_cases(task, values=None) -> list[tuple[str, int, dict]]:
    """What ``ferl bench`` times of ``task``: ``(label, episodes, env_kwargs)`` per case, from the task's
    evaluation module (``benchmark_cases``); ``values``: ``{flag: [value, ...]}`` of its int options with
    choices, those not given taking the cases' own."""
    spec = tasks.task(task)
    return spec.evaluation_module.benchmark_cases(spec, dict(values or {}))


class _EnvClock(gym.Wrapper):
    """Adds up the seconds spent in ``reset`` and ``step`` of the environment it wraps."""

    def __init__(self, env):
        super().__init__(env)
        self.seconds = 0.0

    def reset(self, **kwargs):
        start = time.perf_counter()
        try:
            return self.env.reset(**kwargs)
        finally:
            self.seconds += time.perf_counter() - start

    def step(self, action):
        start = time.perf_counter()
        try:
            return self.env.step(action)
        finally:
            self.seconds += time.perf_counter() - start


def one_hot_frozen_lake():
    """``FrozenLake-v1`` (4x4, slippery) with one-hot observations: 16 inputs, 4 actions."""
    from ferl.wrappers import OneHotObservation

    return OneHotObservation(gym.make("FrozenLake-v1"))


def _frozen_lake_agent(method, seed):
    spec = methods_.method(method)
    q = spec.make(16, 4, 20, seed=seed, weight_init_std=PAPER_WEIGHT_INIT_STD)
    alpha = spec.default_alpha(q.scale if spec.has_scale else None)
    return SarsaLambda(q, alpha=alpha, gamma=0.96, lam=0.8, tau0=0.5, tauk=0.01, seed=seed + 1)


def benchmark_frozen_lake(method="scaled-ferl", episodes=FROZEN_LAKE_EPISODES, seed=0):
    """Time ``SarsaLambda.learn`` on :func:`one_hot_frozen_lake` (the Python loop) after a compiling warm-up.

    ``env_seconds`` is the time inside the environment's ``reset`` and ``step`` (the one-hot wrapper
    included), measured by a wrapper around it during the same run; ``agent_seconds`` the rest, ferl's work.
    ``env_alone_steps_per_second`` is the environment on its own with random actions, for comparison. Returns
    ``{"task", "method", "steps", "seconds", "steps_per_second", "env_seconds", "agent_seconds",
    "agent_us_per_step", "agent_steps_per_second", "env_alone_steps_per_second"}``.
    """
    agent = _frozen_lake_agent(method, seed)
    env = _EnvClock(one_hot_frozen_lake())
    agent.learn(env, 20, seed=seed)  # compiles, or loads Numba's cache
    env.seconds = 0.0
    start = time.perf_counter()
    records = agent.learn(env, episodes)
    seconds = time.perf_counter() - start
    steps = sum(r["steps"] for r in records)
    agent_seconds = seconds - env.seconds
    return {
        "task": FROZEN_LAKE,
        "method": method,
        "steps": steps,
        "seconds": seconds,
        "steps_per_second": steps / seconds,
        "env_seconds": env.seconds,
        "agent_seconds": agent_seconds,
        "agent_us_per_step": 1e6 * agent_seconds / steps,
        "agent_steps_per_second": steps / agent_seconds,
        "env_alone_steps_per_second": _env_alone_rate(one_hot_frozen_lake(), steps, seed),
    }


def _env_alone_rate(env, steps, seed):
    rng = np.random.default_rng(seed)
    actions = rng.integers(0, env.action_space.n, steps)
    env.reset(seed=seed)
    start = time.perf_counter()
    for a in actions.tolist():
        _, _, terminated, truncated, _ = env.step(a)
        if terminated or truncated:
            env.reset()
    return steps / (time.perf_counter() - start)
