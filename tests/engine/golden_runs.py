"""Golden runs: hashes of the episodes and final parameters of short learning runs, one per method and task.

The hashes in ``golden_runs.json`` were written by ``python tests/engine/golden_runs.py --write`` at commit
1267064, before the restructuring of issue 23; ``test_golden_runs.py`` recomputes them on every test run,
so any change to the engine's arithmetic, its summation order, its random draws or a task's dynamics shows
as a changed hash. A change that is meant to change the numbers rewrites the file in its own commit, and
says why in that commit's message.
"""

from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path

import numpy as np

GOLDEN_FILE = Path(__file__).with_name("golden_runs.json")

ONE_GOAL = {"n_goals": 1}
#: (case name, task, method, options of ``resolve_config``, episodes)
CASES = [
    *[
        (f"gridworld-{m}", "gridworld", m, {}, 40)
        for m in ("scaled-ferl", "ferl", "nnrl", "eerl", "scaled-eerl", "nnrl-silu", "nnrl-dsilu")
    ],
    ("gridworld-scaled-ferl-float32", "gridworld", "scaled-ferl", {"dtype": "float32"}, 40),
    ("gridworld-scaled-ferl-replacing", "gridworld", "scaled-ferl", {"traces": "replacing"}, 40),
    ("gridworld-scaled-ferl-learned-z", "gridworld", "scaled-ferl", {"scale": "learnable"}, 40),
    ("gridworld-ferl-lam0", "gridworld", "ferl", {"lam": 0.0, "tau0": 1.0}, 40),
    *[
        (f"robot-{m}", "robot", m, {"env_kwargs": ONE_GOAL}, 2)
        for m in ("scaled-ferl", "ferl", "nnrl", "eerl", "scaled-eerl", "nnrl-silu", "nnrl-dsilu")
    ],
    ("robot-scaled-ferl-float32", "robot", "scaled-ferl", {"dtype": "float32", "env_kwargs": ONE_GOAL}, 2),
]


def digest(records: dict, params: dict) -> str:
    """SHA-256 over every record array and every parameter array, by name, in sorted order."""
    h = hashlib.sha256()
    for kind, arrays in (("records", records), ("params", params)):
        for name in sorted(arrays):
            a = np.ascontiguousarray(np.asarray(arrays[name]))
            h.update(f"{kind}:{name}:{a.dtype.str}:{a.shape}".encode())
            h.update(a.tobytes())
    return h.hexdigest()


def run_case(task, method, options, episodes, *, python_loop=False) -> str:
    """The digest of one short run through ``ferl.engine.run`` (or ``SarsaLambda.learn``)."""
    from ferl.engine import run
    from ferl.experiments.config import resolve_config
    from ferl.experiments.train import make_agent

    config = resolve_config(task, method, episodes=episodes, seed=7, **options)
    env, agent, env_seed = make_agent(config)
    if python_loop:
        out = agent.learn(env, episodes, seed=env_seed)
        records = {k: np.array([r[k] for r in out]) for k in ("episode", "reward", "steps", "tau")}
    else:
        records = run(agent, env, episodes, seed=env_seed)
    return digest(records, agent.approximator.live_arrays())


def compute_all() -> dict[str, str]:
    return {name: run_case(task, method, options, n) for name, task, method, options, n in CASES}


if __name__ == "__main__":
    if sys.argv[1:] != ["--write"]:
        sys.exit("usage: python tests/engine/golden_runs.py --write")
    GOLDEN_FILE.write_text(json.dumps(compute_all(), indent=1, sort_keys=True) + "\n")
    print(f"wrote {GOLDEN_FILE}")
