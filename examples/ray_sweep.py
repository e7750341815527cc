"""A sweep of your own on Ray: two methods x two exploration schedules x two seeds on the digit floor.

    pip install "ferl[ray]"
    python examples/ray_sweep.py [--episodes 3000] [--address auto] [--out results/example-sweep]

The grid is what a sweep TOML file holds (``ferl sweep FILE.toml --backend ray`` runs the same from the
command line); each run goes to a Ray task, on a local Ray or on the cluster at ``--address``. Finished
runs are kept, so running it again skips them. The summary table is read back with pandas.
"""

import argparse
from pathlib import Path

import pandas as pd

from ferl.experiments.sweep import run_sweep
from ferl.experiments.sweep_spec import expand_spec, parse_sweep_spec

parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
parser.add_argument("--episodes", type=int, default=3000)
parser.add_argument("--address", default=None, help="a Ray cluster ('auto', 'ray://host:10001')")
parser.add_argument("--out", type=Path, default=Path("results/example-sweep"))
args = parser.parse_args()

spec = parse_sweep_spec(
    {
        "task": "gridworld",
        "methods": ["scaled-ferl", "nnrl"],
        "seeds": [0, 1],
        "episodes": args.episodes,
        "grid": {"tau0": [0.5, 1.0], "tauk": [0.01]},
    }
)
outcome = run_sweep(expand_spec(spec), args.out, backend="ray", address=args.address, progress=False)
print(f"{outcome.done} runs done, {outcome.skipped} finished before, {outcome.failed} failed")

summary = pd.read_parquet(outcome.summary_path)  # one row per run: its configuration and results
table = summary.groupby(["method", "tau0"])[["success", "final_mean_steps"]].mean()
print(table.rename(columns={"success": "success rate", "final_mean_steps": "steps, last 100 episodes"}))
