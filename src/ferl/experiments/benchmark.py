"""Steps per second of the compiled learning engine (``ferl bench``); never a pass/fail test."""

from __future__ import annotations

import time

from ferl.engine import run as run_engine
from ferl.experiments.config import METHODS, resolve_config
from ferl.experiments.train import make_agent


def benchmark_gridworld(episodes=3000, seed=0, methods=METHODS):
    """Time ``episodes`` learning episodes of each method (after a short warm-up that compiles)."""
    rows = []
    for method in methods:
        config = resolve_config("gridworld", method, episodes=episodes, seed=seed)
        env, agent, env_seed = make_agent(config)
        run_engine(agent, env, 2, seed=env_seed)  # compile, or load from Numba's cache
        start = time.perf_counter()
        records = run_engine(agent, env, episodes, chunk=episodes)
        seconds = time.perf_counter() - start
        steps = int(records["steps"].sum())
        rows.append(
            {
                "method": method,
                "steps": steps,
                "seconds": seconds,
                "steps_per_second": steps / seconds,
                "us_per_step": 1e6 * seconds / steps,
            }
        )
    return rows
