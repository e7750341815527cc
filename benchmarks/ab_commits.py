"""Paired A/B timing of the learning engine against an earlier commit, in one process.

``python benchmarks/ab_commits.py COMMIT [--task gridworld] [--methods scaled-ferl nnrl] [--rounds 10]``

On a shared or throttled machine the speed of the same code drifts by 2x within minutes, so two timings
taken minutes apart (or in two processes) cannot show a 10 % change. This script loads the package at
``COMMIT`` next to the working tree's, as ``ferl_ref`` (a copy of ``src/ferl`` from ``git archive`` with its
imports and environment ids renamed), and times both on the same configuration in alternating order,
round after round. It prints the median and quartiles of the per-round ratio ``ref time / new time``
(above 1: the working tree is faster) and the best microseconds per step of each. Every run starts from
a fresh learner (Table 1 settings, seed 0) and times ``--episodes`` episodes after two warm-up episodes,
by CPU time. Not part of the test run.
"""

from __future__ import annotations

import argparse
import io
import re
import statistics
import subprocess
import sys
import tarfile
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
ENV_IDS = ("ferl/DigitFloor-v0", "ferl/VisualNavigation-v0")


def export_reference(commit, dest):
    """Write the package of ``commit`` to ``dest/ferl_ref`` with every self-reference renamed."""
    archive = subprocess.run(
        ["git", "-C", str(REPO), "archive", "--format=tar", commit, "src/ferl"],
        capture_output=True,
        check=True,
    ).stdout
    with tarfile.open(fileobj=io.BytesIO(archive)) as tar:
        # the "data" filter exists from Python 3.11.4 on (Debian's 3.11.2 lacks it); the archive is this
        # repository's own, so extracting without it is safe there
        tar.extractall(dest, **({"filter": "data"} if hasattr(tarfile, "data_filter") else {}))
    package = Path(dest) / "ferl_ref"
    (Path(dest) / "src" / "ferl").rename(package)
    for path in package.rglob("*.py"):
        text = path.read_text()
        text = re.sub(r"\bfrom ferl\b", "from ferl_ref", text)
        text = re.sub(r"\bimport ferl\b", "import ferl_ref as ferl", text)
        text = re.sub(
            r"\bferl\.(agents|approximators|envs|engine|experiments|data|analysis|presets)\b",
            r"ferl_ref.\1",
            text,
        )
        for env_id in ENV_IDS:  # both packages register their environments; the ids must not clash
            text = text.replace(env_id, env_id.replace("ferl/", "ferlref/"))
        path.write_text(text)


def load(prefix):
    """``benchmark_engine`` of package ``prefix`` (``ferl`` or ``ferl_ref``): it builds a fresh learner, runs
    two warm-up episodes and times the next ones (``ferl.experiments.benchmark``)."""
    return __import__(f"{prefix}.experiments.benchmark", fromlist=["benchmark_engine"]).benchmark_engine


def time_once(benchmark_engine, task, method, dtype, episodes, env_kwargs):
    """CPU microseconds per step of ``episodes`` learning episodes."""
    row = benchmark_engine(task, method, episodes, seed=0, dtype=dtype, env_kwargs=env_kwargs)
    return 1e6 * row["cpu_seconds"] / row["steps"]


def compare(impls, task, method, dtype, episodes, rounds, env_kwargs):
    for impl in impls.values():  # compile (or load the cache) outside the timings
        time_once(impl, task, method, dtype, 1, env_kwargs)
    ratios, best = [], {name: float("inf") for name in impls}
    for r in range(rounds):
        order = ("ref", "new") if r % 2 == 0 else ("new", "ref")
        us = {name: time_once(impls[name], task, method, dtype, episodes, env_kwargs) for name in order}
        for name, value in us.items():
            best[name] = min(best[name], value)
        ratios.append(us["ref"] / us["new"])
    ratios.sort()
    return {
        "median": statistics.median(ratios),
        "q1": ratios[len(ratios) // 4],
        "q3": ratios[(3 * len(ratios)) // 4],
        "best_us_ref": best["ref"],
        "best_us_new": best["new"],
    }


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("commit", help="the reference commit (anything git understands)")
    parser.add_argument("--task", choices=["gridworld", "robot"], default="gridworld")
    parser.add_argument("--goals", type=int, default=4, help="robot task: number of goals")
    parser.add_argument("--methods", nargs="+", default=["scaled-ferl", "ferl", "nnrl"])
    parser.add_argument("--dtypes", nargs="+", default=["float64", "float32"])
    parser.add_argument("--episodes", type=int, default=None, help="timed episodes (500 / robot 3)")
    parser.add_argument("--rounds", type=int, default=10)
    args = parser.parse_args(argv)
    episodes = args.episodes or (500 if args.task == "gridworld" else 3)
    env_kwargs = {"n_goals": args.goals} if args.task == "robot" else None
    with tempfile.TemporaryDirectory(prefix="ferl-ab-") as tmp:
        export_reference(args.commit, tmp)
        sys.path.insert(0, tmp)
        impls = {"ref": load("ferl_ref"), "new": load("ferl")}
        print(f"{args.task}: working tree vs {args.commit}, {episodes} episodes, {args.rounds} rounds")
        for method in args.methods:
            for dtype in args.dtypes:
                out = compare(impls, args.task, method, dtype, episodes, args.rounds, env_kwargs)
                print(
                    f"  {method:12s} {dtype}: speed-up {out['median']:.2f} (quartiles {out['q1']:.2f}-"
                    f"{out['q3']:.2f}); best us/step {out['best_us_ref']:.2f} -> {out['best_us_new']:.2f}",
                    flush=True,
                )


if __name__ == "__main__":
    main()
