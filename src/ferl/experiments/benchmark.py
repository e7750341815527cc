"""Steps per second of the compiled learning engine (``ferl bench``); never a pass/fail test.

Each measurement builds a fresh learner from the run configuration of Table 1 (``resolve_config``), runs two
episodes to compile (or load Numba's cache), then times the next ``episodes`` learning episodes on one core.
The full suite, with the NumPy baseline, compile times, memory and multi-core throughput, is
``benchmarks/bench.py`` in the source tree.
"""

from __future__ import annotations

import time

from ferl.engine import run as run_engine
from ferl.experiments.config import METHODS, resolve_config
from ferl.experiments.train import make_agent

WARMUP_EPISODES = 2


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


def benchmark_gridworld(episodes=3000, seed=0, methods=METHODS, dtype="float64"):
    """Time ``episodes`` learning episodes of each method on the digit floor (after a compiling warm-up)."""
    return [benchmark_engine("gridworld", m, episodes, seed, dtype) for m in methods]


def benchmark_robot(episodes=20, seed=0, methods=METHODS, dtype="float64", n_goals=4):
    """Time ``episodes`` learning episodes of each method on the robot task with ``n_goals`` goals.

    The whole step is timed: camera, proximity sensors, kinematics and learning.
    """
    kw = {"n_goals": n_goals}
    return [benchmark_engine("robot", m, episodes, seed, dtype, env_kwargs=kw) for m in methods]
