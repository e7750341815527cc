"""Rerun some runs of a committed study's ``summary.parquet`` with this checkout and compare their summaries.

``python benchmarks/rerun_summary.py docs/results/gridworld/summary.parquet [--runs 20] [--max-steps 3e6]``

Picks ``--runs`` runs at random (``--seed``) among those whose recorded ``total_steps`` is at most
``--max-steps`` (the long ones take minutes each), reruns each from its recorded configuration, and prints
whether ``total_steps``, ``final_mean_reward``, ``final_mean_steps``, ``greedy_optimal_fraction`` and
``success`` come out exactly as recorded. This is how a change to the engine that alters rounding (not the
algorithm) is checked against the studies behind the committed reports. Not part of the test run.
"""

from __future__ import annotations

import argparse
import json
import sys

import pandas as pd

from ferl.experiments.config import resolve_config
from ferl.experiments.train import train

KEYS = ("total_steps", "final_mean_reward", "final_mean_steps", "greedy_optimal_fraction", "success")
CONFIG_KEYS = ("episodes", "seed", "tau0", "tauk", "alpha", "gamma", "lam", "hidden", "scale", "dtype",
               "bias_init_std", "weight_init_std", "traces")  # fmt: skip


def config_of(row):
    kwargs = {key: row[key] for key in CONFIG_KEYS if key in row and not pd.isna(row[key])}
    for key in ("episodes", "seed", "hidden"):
        kwargs[key] = int(kwargs[key])
    env_kwargs = row.get("env_kwargs") or {}
    if isinstance(env_kwargs, str):
        env_kwargs = json.loads(env_kwargs)
    return resolve_config(row["task"], row["method"], env_kwargs=env_kwargs, **kwargs)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("summary")
    parser.add_argument("--runs", type=int, default=20)
    parser.add_argument("--max-steps", type=float, default=3e6)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    table = pd.read_parquet(args.summary)
    table = table[(table["total_steps"] <= args.max_steps) & ~table["diverged"].astype(bool)]
    rows = table.sample(n=min(args.runs, len(table)), random_state=args.seed)
    same_all = True
    for _, row in rows.iterrows():
        summary = train(config_of(row)).summary
        same = all(summary[key] == row[key] for key in KEYS)
        same_all &= same
        detail = ", ".join(f"{key} {row[key]} -> {summary[key]}" for key in KEYS if summary[key] != row[key])
        print(f"{row['run_id']} {row['method']} seed {row['seed']} K {row['hidden']}: "
              f"{'same' if same else 'DIFFERENT: ' + detail}", flush=True)  # fmt: skip
    print("all the same" if same_all else "some differ")
    return 0 if same_all else 1


if __name__ == "__main__":
    sys.exit(main())
