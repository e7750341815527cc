"""Which settings a result depends on: success and final reward per combination of the varied settings.

A sensitivity sweep (e.g. ``presets/gridworld-sensitivity.toml``, one factor at a time through
``[[variant]]`` tables) varies a few settings; :func:`sensitivity_rows` groups its finished runs by every
configuration value that differs between runs (other than the seed; ``episodes`` included) and reports,
per group, the success rate (section 3.1's criterion), the mean reward and steps of the last
:data:`FINAL_WINDOW` episodes (the window issue 12 measures with), and the greedy-optimal fraction (the
share of the 160 images whose greedy action is optimal at the end of learning).
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections import defaultdict
from pathlib import Path

import numpy as np

from ferl.experiments import results
from ferl.experiments.config import RunConfig

_IGNORED = {"seed"}
#: The episodes at the end of learning over which the table's final reward and steps are averaged.
FINAL_WINDOW = 1000


def _flat_config(summary):
    """The run's configuration with every field (those a run records only when not at their default
    filled in, ``RunConfig``) and its environment options as ``env.<key>``."""
    try:
        config = dataclasses.asdict(RunConfig(**summary["config"]))
    except TypeError:  # a configuration of another ferl version: as recorded
        config = dict(summary["config"])
    env = config.pop("env_kwargs", {}) or {}
    config.update({f"env.{k}": v for k, v in env.items()})
    return config


def final_means(run_dir, window=FINAL_WINDOW):
    """Mean reward and steps of the last ``window`` episodes of a run (``episodes.parquet``); NaN without
    that file."""
    path = Path(run_dir) / results.EPISODES_FILE
    if not path.is_file():
        return math.nan, math.nan
    episodes = results.read_episodes(path, columns=["reward", "steps"])
    reward, steps = episodes["reward"][-window:], episodes["steps"][-window:]
    if not reward.size:
        return math.nan, math.nan
    return float(np.mean(reward)), float(np.mean(steps))


def finished_summaries(out_dir):
    """run.json of every finished run under ``out_dir/runs``, with ``final_window_reward`` and
    ``final_window_steps`` (:func:`final_means`) added."""
    from ferl.experiments.sweep import scan_runs

    if not (Path(out_dir) / "runs").is_dir():
        raise ValueError(f"{out_dir}: no runs/ directory")
    out = []
    for run_dir, summary in scan_runs(out_dir)[0]:
        reward, steps = final_means(run_dir)
        out.append(dict(summary, final_window_reward=reward, final_window_steps=steps))
    if not out:
        raise ValueError(f"{out_dir}: no finished runs")
    return out


def varied_keys(summaries):
    """Configuration keys whose value differs between runs (seeds aside)."""
    configs = [_flat_config(s) for s in summaries]
    keys = sorted({k for c in configs for k in c} - _IGNORED)
    return [k for k in keys if len({json.dumps(c.get(k), sort_keys=True) for c in configs}) > 1]


def _mean(members, key):
    values = [m.get(key) for m in members]
    values = [float(v) for v in values if v is not None]
    return float(np.mean(values)) if values else math.nan


def sensitivity_rows(summaries):
    """One row per combination of the varied settings: the settings, runs, success rate, greedy-optimal
    fraction, final means (last 100 episodes from ``run.json``; last :data:`FINAL_WINDOW` where read)."""
    keys = varied_keys(summaries)
    groups = defaultdict(list)
    for s in summaries:
        config = _flat_config(s)
        groups[tuple(json.dumps(config.get(k)) for k in keys)].append(s)
    rows = []
    for key, members in sorted(groups.items()):
        rows.append(
            {
                **{k: json.loads(v) for k, v in zip(keys, key, strict=True)},
                "runs": len(members),
                "success_rate": float(np.mean([bool(m.get("success")) for m in members])),
                "greedy_optimal_fraction": _mean(members, "greedy_optimal_fraction"),
                "final_mean_reward": _mean(members, "final_mean_reward"),
                "final_mean_steps": _mean(members, "final_mean_steps"),
                "final_window_reward": _mean(members, "final_window_reward"),
                "final_window_steps": _mean(members, "final_window_steps"),
            }
        )
    return keys, rows


def _cell(value, fmt):
    return "n/a" if value is None or (isinstance(value, float) and math.isnan(value)) else format(value, fmt)


def sensitivity_markdown(out_dir):
    """The table of :func:`sensitivity_rows` for the runs of ``out_dir``, as Markdown."""
    keys, rows = sensitivity_rows(finished_summaries(out_dir))
    window = f"{FINAL_WINDOW:,}"
    headers = [
        *keys,
        "runs",
        "success",
        f"reward (last {window})",
        f"steps (last {window})",
        "greedy optimal",
    ]
    lines = ["| " + " | ".join(headers) + " |", "|" + "---|" * len(headers)]
    for row in rows:
        cells = [f"{row[k]:.6g}" if isinstance(row[k], float) else str(row[k]) for k in keys]
        cells += [str(row["runs"]), f"{100 * row['success_rate']:.0f}%"]
        cells += [_cell(row["final_window_reward"], ".3f"), _cell(row["final_window_steps"], ".1f")]
        cells += [_cell(row["greedy_optimal_fraction"], ".3f")]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"
