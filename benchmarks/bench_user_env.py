"""The Python loop on a user's environment: ``python benchmarks/bench_user_env.py [--rounds R] [--json F]``.

``SarsaLambda.learn`` steps any Gymnasium environment from Python and calls compiled code once per step. This
times it on FrozenLake-v1 with one-hot observations (``ferl.experiments.benchmark.benchmark_frozen_lake``)
and splits each run's time into the environment's (``reset`` and ``step``, measured around them in the same
run) and ferl's (the rest: ferl's steps/s is steps / that time). Each method runs ``rounds`` times; the best
round is the figure (the least disturbed by other work on the machine), the median beside it. Not part of the
test run; timings are never asserted.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench import machine_info  # noqa: E402
from ferl.experiments.benchmark import benchmark_frozen_lake  # noqa: E402
from ferl.experiments.results import atomic_write_bytes  # noqa: E402
from ferl.methods import PAPER_METHODS as METHODS  # noqa: E402  (the paper's three)


def measure(methods=METHODS, episodes=3000, rounds=5):
    """Per method the rows of every round and the best and median ferl and environment figures."""
    out = []
    for method in methods:
        rows = [benchmark_frozen_lake(method, episodes, seed=0) for _ in range(rounds)]
        agent = [r["agent_us_per_step"] for r in rows]
        env = [1e6 * r["env_seconds"] / r["steps"] for r in rows]
        out.append(
            {
                "method": method,
                "steps": rows[0]["steps"],
                "ferl_us_per_step_best": min(agent),
                "ferl_us_per_step_median": statistics.median(agent),
                "ferl_steps_per_second_best": 1e6 / min(agent),
                "env_us_per_step_median": statistics.median(env),
                "env_alone_steps_per_second_best": max(r["env_alone_steps_per_second"] for r in rows),
                "rounds": rows,
            }
        )
    return out


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--episodes", type=int, default=3000)
    parser.add_argument("--json", type=Path, help="also write the results to this JSON file")
    args = parser.parse_args(argv)
    machine = machine_info()
    rows = measure(episodes=args.episodes, rounds=args.rounds)
    print(f"FrozenLake-v1, one-hot observations, {args.episodes} episodes, best of {args.rounds} rounds")
    load = machine["load_average_1min"]
    print(f"{machine['cpu']}, {machine['cores']} cores, load {load:.2f}, commit {machine['commit']}")
    print(f"{'method':>12} {'ferl us/step':>13} {'(median)':>9} {'ferl steps/s':>13} {'env us/step':>12} "
          f"{'env alone steps/s':>18}")  # fmt: skip
    for r in rows:
        print(
            f"{r['method']:>12} {r['ferl_us_per_step_best']:13.2f} {r['ferl_us_per_step_median']:9.2f} "
            f"{r['ferl_steps_per_second_best']:13,.0f} {r['env_us_per_step_median']:12.2f} "
            f"{r['env_alone_steps_per_second_best']:18,.0f}"
        )
    if args.json:
        result = {"machine": machine, "episodes": args.episodes, "rounds": args.rounds, "rows": rows}
        atomic_write_bytes(args.json, (json.dumps(result, indent=1) + "\n").encode())


if __name__ == "__main__":
    main()
