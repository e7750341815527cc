"""Which settings a result depends on: success and final reward per combination of the varied settings.

A sensitivity sweep (e.g. ``presets/gridworld-sensitivity.toml``) varies a few settings one at a time or on
a grid; :func:`sensitivity_rows` groups its finished runs by every configuration value that differs between
runs (other than the seed) and reports, per group, the success rate and the mean final reward and steps.
"""

from __future__ import annotations

import json
from collections import defaultdict
from pathlib import Path

import numpy as np

from ferl.experiments import results

_IGNORED = {"seed"}


def _flat_config(summary):
    config = dict(summary["config"])
    env = config.pop("env_kwargs", {}) or {}
    config.update({f"env.{k}": v for k, v in env.items()})
    return config


def finished_summaries(out_dir):
    """run.json of every finished run under ``out_dir/runs``."""
    from ferl.experiments.sweep import finished_runs

    if not (Path(out_dir) / "runs").is_dir():
        raise ValueError(f"{out_dir}: no runs/ directory")
    out = [results.check_finished(run_dir) for run_dir in finished_runs(out_dir)]
    if not out:
        raise ValueError(f"{out_dir}: no finished runs")
    return out


def varied_keys(summaries):
    """Configuration keys whose value differs between runs (seeds aside)."""
    configs = [_flat_config(s) for s in summaries]
    keys = sorted({k for c in configs for k in c} - _IGNORED)
    return [k for k in keys if len({json.dumps(c.get(k), sort_keys=True) for c in configs}) > 1]


def sensitivity_rows(summaries):
    """One row per combination of the varied settings: the settings, runs, success rate, final means."""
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
                "final_mean_reward": float(np.mean([m["final_mean_reward"] for m in members])),
                "final_mean_steps": float(np.mean([m["final_mean_steps"] for m in members])),
            }
        )
    return keys, rows


def sensitivity_markdown(out_dir):
    """The table of :func:`sensitivity_rows` for the runs of ``out_dir``, as Markdown."""
    keys, rows = sensitivity_rows(finished_summaries(out_dir))
    headers = [*keys, "runs", "success", "final reward", "final steps"]
    lines = ["| " + " | ".join(headers) + " |", "|" + "---|" * len(headers)]
    for row in rows:
        cells = [str(row[k]) for k in keys]
        cells += [str(row["runs"]), f"{100 * row['success_rate']:.0f}%"]
        cells += [f"{row['final_mean_reward']:.3f}", f"{row['final_mean_steps']:.1f}"]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"
