"""Sweeps: the TOML format and its checks, run ids, running and resuming, the summary table."""

import dataclasses
import json
import shutil
import subprocess
import sys

import pyarrow.parquet as pq
import pytest
from sweep_helpers import TINY, assert_same_sweep, tiny_configs, write_toml
from typer.testing import CliRunner

from ferl.experiments.config import RunConfig, resolve_config
from ferl.experiments.sweep import (
    build_summary,
    checkpoint_path,
    expand_spec,
    finished_runs,
    load_sweep_spec,
    preset_names,
    preset_path,
    read_sweep_spec,
    run_id,
    run_name,
    run_sweep,
)

runner = CliRunner()


# --- the sweep file -------------------------------------------------------------------------------


def test_spec_parsing(tmp_path):
    spec = read_sweep_spec(write_toml(tmp_path))
    assert spec.task == "gridworld"
    assert spec.methods == ("scaled-ferl", "ferl")
    assert spec.seeds == (0, 1)
    assert spec.episodes == 20
    assert spec.grid == {"tau0": (0.5, 1.0)}
    seeds = read_sweep_spec(write_toml(tmp_path, TINY.replace("runs = 2", "seeds = [3, 7, 11]")))
    assert seeds.seeds == (3, 7, 11)
    configs = expand_spec(seeds)
    assert sorted({c.seed for c in configs}) == [3, 7, 11]
    assert {c.method for c in configs} == {"scaled-ferl", "ferl"}
    assert {c.tau0 for c in configs} == {0.5, 1.0}
    # keys left out take each method's Table 1 setting
    assert {(c.method, round(c.alpha, 9)) for c in configs} == {("scaled-ferl", 0.28), ("ferl", 0.001)}


@pytest.mark.parametrize(
    ("edit", "key"),
    [
        (lambda t: "foo = 1\n" + t, "foo"),
        (lambda t: t.replace("tau0 = [0.5, 1.0]", "taux = [0.5]"), "grid.taux"),
        (lambda t: t.replace("tau0 = [0.5, 1.0]", "tau0 = [0.5, -1.0]"), "grid.tau0"),
        (lambda t: t.replace("tau0 = [0.5, 1.0]", "tau0 = []"), "grid.tau0"),
        (lambda t: t.replace("tau0 = [0.5, 1.0]", "tauk = [0.01, 0.01]"), "grid.tauk"),
        (lambda t: t.replace("tau0 = [0.5, 1.0]", 'hidden = [20, "many"]'), "grid.hidden"),
        (lambda t: t.replace("tau0 = [0.5, 1.0]", 'dtype = "float16"'), "grid.dtype"),
        (lambda t: t.replace("tau0 = [0.5, 1.0]", "gamma = 1.5"), "grid.gamma"),
        (lambda t: t.replace('"ferl"]', '"nnrl"]').replace("tau0 = [0.5, 1.0]", "scale = 2.0"), "grid.scale"),
        (lambda t: t.replace('"ferl"]', '"sarsa"]'), "methods"),
        (lambda t: t.replace('methods = ["scaled-ferl", "ferl"]', "methods = []"), "methods"),
        (lambda t: t.replace('task = "gridworld"', 'task = "maze"'), "task"),
        (lambda t: t.replace("runs = 2", "runs = 0"), "runs"),
        (lambda t: t.replace("runs = 2", "runs = 2\nseeds = [1]"), "runs"),
        (lambda t: t.replace("runs = 2", "seeds = [1, -2]"), "seeds"),
        (lambda t: t.replace("episodes = 20", "episodes = 0"), "episodes"),
        (lambda t: t + "\n[env]\nimages_per_state = [20, 0]\n", "env.images_per_state"),
        (lambda t: t + "\n[env]\nwalls = 3\n", "env.walls"),
    ],
)
def test_bad_spec_names_the_key(tmp_path, edit, key):
    path = write_toml(tmp_path, edit(TINY), name="bad.toml")
    with pytest.raises(ValueError) as info:
        load_sweep_spec(path)
    assert str(info.value).startswith(f"bad.toml: {key}: "), str(info.value)


def test_invalid_toml_and_missing_file(tmp_path):
    with pytest.raises(ValueError, match="bad.toml: not valid TOML"):
        load_sweep_spec(write_toml(tmp_path, "task = [", name="bad.toml"))
    with pytest.raises(ValueError, match="no such sweep file"):
        load_sweep_spec(tmp_path / "nope.toml")


def test_grid_expansion_count(tmp_path):
    text = """
    task = "gridworld"
    methods = ["scaled-ferl", "ferl", "nnrl"]
    runs = 4
    [grid]
    tau0 = [0.5, 1.0, 2.0]
    tauk = [0.01, 0.001]
    lam = 0.7
    [env]
    images_per_state = [5, 10]
    """
    spec = read_sweep_spec(write_toml(tmp_path, text))
    configs = expand_spec(spec)
    assert len(configs) == spec.n_runs == 3 * 3 * 2 * 4 * 2
    assert len({run_id(c) for c in configs}) == len(configs)
    assert {c.lam for c in configs} == {0.7}
    assert {c.env_kwargs["images_per_state"] for c in configs} == {5, 10}
    assert {c.episodes for c in configs} == {10_000}  # the task default when episodes is left out


def test_overrides_of_a_spec(tmp_path):
    spec = read_sweep_spec(write_toml(tmp_path)).with_overrides(runs=3, episodes=7, methods=["nnrl"])
    configs = expand_spec(spec)
    assert len(configs) == 3 * 2
    assert {(c.method, c.episodes) for c in configs} == {("nnrl", 7)}


def test_presets_expand_to_the_paper_grids():
    assert {"gridworld", "gridworld-quick", "robot", "robot-quick"} <= set(preset_names())
    full = expand_spec(read_sweep_spec(preset_path("gridworld")))
    assert len(full) == 540
    assert {(c.tau0, c.tauk) for c in full} == {
        (t0, tk) for t0 in (0.5, 1.0, 2.0) for tk in (0.01, 0.001, 0.0005)
    }
    assert {c.episodes for c in full} == {50_000}
    assert {c.seed for c in full} == set(range(20))
    quick = expand_spec(read_sweep_spec(preset_path("gridworld-quick")))
    assert len(quick) == 24 and {c.episodes for c in quick} == {6000}
    # robot presets: checked as configurations only (the environment is not built here)
    robot = expand_spec(read_sweep_spec(preset_path("robot")), check_envs=False)
    assert len(robot) == 4 * 3 * 10
    assert {c.env_kwargs["n_goals"] for c in robot} == {1, 2, 3, 4}
    assert {(c.method, c.tauk) for c in robot} == {("scaled-ferl", 0.01), ("ferl", 0.002), ("nnrl", 0.002)}
    assert len(expand_spec(read_sweep_spec(preset_path("robot-quick")), check_envs=False)) == 12
    with pytest.raises(ValueError, match="no preset named"):
        preset_path("nope")


def test_run_id_is_stable_and_changes_with_every_value():
    config = resolve_config("gridworld", "ferl", episodes=20, seed=3, env_kwargs={"images_per_state": 5})
    same = resolve_config("gridworld", "ferl", episodes=20, seed=3, env_kwargs={"images_per_state": 5})
    assert run_id(config) == run_id(same)
    assert len(run_id(config)) == 12 and int(run_id(config), 16) >= 0
    assert run_name(config) == f"gridworld-ferl-{run_id(config)}"
    changes = {
        "method": "nnrl",
        "episodes": 21,
        "seed": 4,
        "tau0": 1.0,
        "tauk": 0.001,
        "alpha": 0.002,
        "gamma": 0.9,
        "lam": 0.7,
        "hidden": 10,
        "scale": 2.0,
        "dtype": "float32",
        "bias_init_std": 0.1,
        "env_kwargs": {"images_per_state": 6},
        "weight_init_std": 0.001,
        "traces": "replacing",
        "scale_alpha": 0.01,
        "task": "robot",
    }
    assert set(changes) == {f.name for f in dataclasses.fields(config)}
    ids = {run_id(dataclasses.replace(config, **{k: v})) for k, v in changes.items()}
    assert len(ids) == len(changes) and run_id(config) not in ids


# --- running, resuming, the summary -----------------------------------------------------------------


def test_sweep_writes_runs_and_skips_them_on_rerun(reference, tmp_path):
    out, outcome = reference
    assert (outcome.total, outcome.done, outcome.skipped, outcome.failed) == (8, 8, 0, 0)
    assert outcome.summary_path == out / "summary.parquet"
    dirs = finished_runs(out)
    assert [d.name for d in dirs] == sorted(run_name(c) for c in tiny_configs())
    for d in dirs:
        assert {p.name for p in d.iterdir()} == {
            "run.json",
            "episodes.parquet",
            "params.npz",
            "learning_curve.png",
        }
    stamps = {d.name: (d / "run.json").stat().st_mtime_ns for d in dirs}
    again = run_sweep(tiny_configs(), out, jobs=1, progress=False)
    assert (again.done, again.skipped, again.failed) == (0, 8, 0)
    assert stamps == {d.name: (d / "run.json").stat().st_mtime_ns for d in finished_runs(out)}


def test_stale_tmp_and_unfinished_runs_are_redone(reference, tmp_path):
    ref_out, _ = reference
    out = tmp_path / "sweep"
    configs = tiny_configs()
    run_sweep(configs[:3], out, jobs=1, progress=False)
    runs_dir = out / "runs"
    # an unfinished run: its directory without run.json (as left by an older writer)
    unfinished = runs_dir / run_name(configs[0])
    (unfinished / "run.json").unlink()
    # a stale temporary directory of a dead process, and one of a live process (another sweep)
    stale = runs_dir / f".tmp-{run_name(configs[3])}-999999999"
    stale.mkdir()
    (stale / "episodes.parquet").write_bytes(b"half written")
    sleeper = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        live = runs_dir / f".tmp-{run_name(configs[4])}-{sleeper.pid}"
        live.mkdir()
        outcome = run_sweep(configs, out, jobs=1, progress=False)
        assert live.is_dir(), "the temporary directory of a running process was deleted"
    finally:
        sleeper.kill()
        sleeper.wait()
    live.rmdir()
    assert (outcome.done, outcome.skipped) == (6, 2)
    assert not stale.exists()
    assert_same_sweep(out, ref_out)


def test_checkpoints_of_finished_runs_are_deleted_and_others_kept(reference, tmp_path):
    configs = tiny_configs()
    out = tmp_path / "sweep"
    run_sweep(configs[:2], out, jobs=1, progress=False)
    runs_dir = out / "runs"
    # left by a sweep that was killed after another sweep (or ferl train) had finished the same run
    stale = checkpoint_path(runs_dir, configs[0])
    stale.write_bytes(b"a checkpoint")
    # the checkpoint of a run that no sweep has finished, which a later sweep of it resumes from
    pending = checkpoint_path(runs_dir, configs[5])
    pending.write_bytes(b"a checkpoint")
    outcome = run_sweep(configs[:3], out, jobs=1, progress=False)
    assert (outcome.done, outcome.skipped) == (1, 2)
    assert not stale.exists()
    assert pending.read_bytes() == b"a checkpoint"


def test_summary_matches_run_directories(reference, tmp_path):
    out, _ = reference
    table = pq.read_table(out / "summary.parquet")
    assert table.equals(build_summary(out))
    rows = table.to_pylist()
    assert len(rows) == 8
    for row in rows:
        summary = json.loads((out / "runs" / row["run_dir"] / "run.json").read_text())
        assert row["run_id"] == row["run_dir"].rsplit("-", 1)[1] == run_id(RunConfig(**summary["config"]))
        for key, value in summary["config"].items():
            if key == "env_kwargs":
                assert json.loads(row["env_kwargs"]) == value
            else:
                assert row[key] == value, key
        for key in (
            "success",
            "greedy_optimal_fraction",
            "final_mean_reward",
            "final_mean_steps",
            "total_steps",
            "diverged",
            "diverged_episode",
            "wall_seconds",
            "cpu_seconds",
            "kernel_load_seconds",
            "ferl_source_sha256",
        ):
            assert row[key] == summary[key], key
    assert {"run_id", "task", "method", "seed", "tau0", "tauk", "alpha", "scale"} <= set(table.column_names)


def test_summary_is_rebuilt_from_the_directories(tmp_path):
    out = tmp_path / "s"
    configs = tiny_configs(seeds=(0,), tau0s=(0.5,))
    run_sweep(configs, out, jobs=1, progress=False)
    assert pq.read_table(out / "summary.parquet").num_rows == 2
    shutil.rmtree(finished_runs(out)[0])
    run_sweep([], out, jobs=1, progress=False)
    assert pq.read_table(out / "summary.parquet").num_rows == 1


def test_diverged_and_failing_runs_do_not_stop_the_sweep(tmp_path):
    good = resolve_config("gridworld", "ferl", episodes=20, seed=0)
    diverging = resolve_config("gridworld", "nnrl", episodes=20, seed=0, alpha=100.0)
    broken = resolve_config("gridworld", "ferl", episodes=20, seed=1, env_kwargs={"mnist_path": "/no/mnist"})
    outcome = run_sweep([broken, diverging, good], tmp_path, jobs=1, progress=False)
    assert (outcome.done, outcome.diverged, outcome.failed) == (2, 1, 1)
    assert outcome.failures[0].name == run_name(broken)
    assert "/no/mnist" in outcome.failures[0].error
    assert run_name(broken) in (tmp_path / "failures.log").read_text()
    table = pq.read_table(tmp_path / "summary.parquet").to_pylist()
    assert sorted((r["method"], r["diverged"]) for r in table) == [("ferl", False), ("nnrl", True)]
    # the failed run is retried on the next call; fixed here by dropping it, which clears the log
    assert run_sweep([diverging, good], tmp_path, jobs=1, progress=False).ok
    assert not (tmp_path / "failures.log").exists()
