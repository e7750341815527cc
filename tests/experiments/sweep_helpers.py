"""What the sweep tests share (test_sweep*.py): a tiny sweep file, its run configurations, and the
comparison of two sweep directories file by file."""

import json

import numpy as np
import pyarrow.parquet as pq

from ferl.experiments import results
from ferl.experiments.config import resolve_config
from ferl.experiments.sweep import finished_runs, run_sweep

TINY = """
task = "gridworld"
methods = ["scaled-ferl", "ferl"]
runs = 2
episodes = 20

[grid]
tau0 = [0.5, 1.0]
"""


def write_toml(tmp_path, text=TINY, name="sweep.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def tiny_configs(episodes=20, methods=("scaled-ferl", "ferl"), seeds=(0, 1), tau0s=(0.5, 1.0)):
    return [
        resolve_config("gridworld", m, episodes=episodes, seed=s, tau0=t)
        for m in methods
        for t in tau0s
        for s in seeds
    ]


def run_files(out):
    """Every finished run of a sweep directory: run.json (minus the timings and the time and command line
    of its provenance), episodes, parameters."""
    runs = {}
    for directory in finished_runs(out):
        summary = json.loads((directory / results.RUN_FILE).read_text())
        summary.pop("wall_seconds")
        summary.pop("cpu_seconds")
        summary.pop("kernel_load_seconds")
        del summary["provenance"]["utc"], summary["provenance"]["command"]
        with np.load(directory / results.PARAMS_FILE) as params:
            arrays = {k: params[k] for k in params.files}
        runs[directory.name] = (summary, results.read_episodes(directory / results.EPISODES_FILE), arrays)
    return runs


def assert_same_sweep(a, b):
    runs_a, runs_b = run_files(a), run_files(b)
    assert sorted(runs_a) == sorted(runs_b)
    for name in runs_a:
        (sum_a, ep_a, par_a), (sum_b, ep_b, par_b) = runs_a[name], runs_b[name]
        assert json.dumps(sum_a, sort_keys=True) == json.dumps(sum_b, sort_keys=True), name
        assert sorted(ep_a) == sorted(ep_b)
        for col in ep_a:
            np.testing.assert_array_equal(ep_a[col], ep_b[col], err_msg=f"{name}: {col}")
        assert sorted(par_a) == sorted(par_b)
        for key in par_a:
            np.testing.assert_array_equal(par_a[key], par_b[key], err_msg=f"{name}: {key}")
    for out in (a, b):
        assert not list((out / "runs").glob(".tmp-*")), "temporary run directories left behind"
    timings = ["wall_seconds", "cpu_seconds", "kernel_load_seconds"]
    table_a = pq.read_table(a / "summary.parquet").drop_columns(timings)
    table_b = pq.read_table(b / "summary.parquet").drop_columns(timings)
    assert table_a.equals(table_b)


def reference_sweep(out):
    """The tiny sweep of TINY, uninterrupted, in this process, into ``out``: ``(out, outcome)``."""
    outcome = run_sweep(tiny_configs(), out, jobs=1, progress=False)
    return out, outcome
