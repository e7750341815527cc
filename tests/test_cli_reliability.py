"""Issue 13's hostile-user probes of the command line: each would fail on the behaviour before the fix."""

from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from ferl.cli import app
from ferl.experiments import results
from ferl.experiments.config import resolve_config
from ferl.experiments.sweep import run_name, run_sweep
from ferl.experiments.sweep_spec import expand_spec, parse_sweep_spec

runner = CliRunner()


def invoke(*args):
    result = runner.invoke(app, [str(a) for a in args])
    assert "Traceback" not in result.output, result.output
    return result


def one_line(result):
    return " ".join(result.output.split())


def train_args(out, *extra, episodes=20):
    return ("train", "gridworld", "--episodes", episodes, "--out", out, "--no-progress", *extra)


def snapshot(directory):
    return {p.name: p.read_bytes() for p in directory.iterdir()}


def test_rejected_train_keeps_the_finished_run(tmp_path):
    out = tmp_path / "R"
    assert invoke(*train_args(out)).exit_code == 0
    before = snapshot(out)
    for extra in (("--images-per-state", "0"), ("--mnist", "/nonexistent")):
        result = invoke(*train_args(out, *extra, "--overwrite"))
        assert result.exit_code == 2 and "error:" in result.output
        assert snapshot(out) == before, extra
    result = invoke(*train_args(out, episodes=10))  # no --overwrite: refused, named
    assert result.exit_code == 2 and "holds a finished run" in one_line(result)
    assert snapshot(out) == before


def test_default_out_directory_is_not_replaced_silently(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert invoke("train", "gridworld", "--episodes", "30", "--no-progress").exit_code == 0
    run_dir = tmp_path / "runs" / "gridworld-scaled-ferl-seed0"
    assert json.loads((run_dir / "run.json").read_text())["episodes_done"] == 30
    result = invoke("train", "gridworld", "--episodes", "10", "--no-progress")
    assert result.exit_code == 2 and "--overwrite" in result.output
    assert json.loads((run_dir / "run.json").read_text())["episodes_done"] == 30
    assert invoke("train", "gridworld", "--episodes", "10", "--no-progress", "--overwrite").exit_code == 0
    assert json.loads((run_dir / "run.json").read_text())["episodes_done"] == 10


@pytest.mark.parametrize(
    "args",
    [
        ("train", "gridworld", "--method", "nnrl", "--alpha", "1e6", "--episodes", "500"),
        ("train", "gridworld", "--scale", "1e-300", "--episodes", "50"),
        ("train", "robot", "--scale", "1e-300", "--episodes", "5"),
    ],
    ids=["nnrl-alpha", "grid-scale", "robot-scale"],
)
def test_first_episode_divergence_is_a_recorded_result(tmp_path, args):
    result = invoke(*args, "--out", tmp_path / "X")  # with the progress bar: its callback saw no records
    assert result.exit_code == 0, result.output
    summary = results.check_finished(tmp_path / "X")
    assert summary["diverged"] is True and summary["diverged_episode"] == 0
    assert summary["episodes_done"] == 0


def test_paths_with_brackets_are_printed_literally(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    result = invoke(*train_args("out[/x]"))
    assert result.exit_code == 0 and "out[/x]" in result.output
    assert results.is_finished(tmp_path / "out[" / "x]")
    result = invoke(*train_args(tmp_path / "Y", "--mnist", "my [data]/mnist"))
    assert result.exit_code == 2 and "my [data]/mnist" in one_line(result)


@pytest.mark.parametrize("content", ["{}", "[1, 2]", '{"config": {"task": "gridworld"}}', "{not json"])
def test_report_and_sweep_treat_a_bad_run_json_as_unfinished(tmp_path, content):
    spec = parse_sweep_spec({"task": "gridworld", "methods": ["nnrl"], "runs": 2, "episodes": 5})
    configs = expand_spec(spec)
    run_sweep(configs, tmp_path, jobs=1, progress=False)
    broken = tmp_path / "runs" / run_name(configs[0])
    (broken / "run.json").write_text(content)
    assert not results.is_finished(broken)
    result = invoke("report", tmp_path)
    assert "left out of the report" in one_line(result) and result.exit_code in (0, 2)
    outcome = run_sweep(configs, tmp_path, jobs=1, progress=False)
    assert (outcome.done, outcome.skipped) == (1, 1)  # the broken run redone, the other kept
    assert results.is_finished(broken)


def test_a_truncated_parquet_makes_a_run_unfinished(tmp_path):
    config = resolve_config("gridworld", "nnrl", episodes=5)
    run_sweep([config], tmp_path, jobs=1, progress=False)
    run_dir = tmp_path / "runs" / run_name(config)
    episodes = run_dir / results.EPISODES_FILE
    episodes.write_bytes(episodes.read_bytes()[:-20])
    with pytest.raises(ValueError, match="truncated"):
        results.check_finished(run_dir)
    assert run_sweep([config], tmp_path, jobs=1, progress=False).done == 1
    assert results.is_finished(run_dir)


def test_huge_and_negative_values_are_refused_with_a_message(tmp_path):
    cases = [
        (("--hidden", "1000000000"), "GiB"),
        (("--episodes", str(2**70)), "episodes must be in [1, 1000000000]"),
    ]
    for extra, message in cases:
        result = invoke("train", "gridworld", "--out", tmp_path / "H", "--no-progress", *extra)
        assert result.exit_code == 2 and message in one_line(result), result.output
    run = tmp_path / "R"
    invoke(*train_args(run))
    result = invoke("animate", run, "--seed=-1")
    assert result.exit_code == 2 and "--seed" in result.output


def test_sweep_file_problems_name_the_file(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_bytes(b'task = "gridworld"\nmethods = ["ferl"]\nruns = 1\n# caf\xe9\n')
    result = invoke("sweep", bad, "--out", tmp_path / "out")
    assert result.exit_code == 2 and "bad.toml: not UTF-8" in one_line(result)
    big = tmp_path / "big.toml"
    big.write_text('task = "gridworld"\nmethods = ["ferl"]\nruns = 100000\n[grid]\ntau0 = [0.1, 0.2, 0.3]\n')
    result = invoke("sweep", big, "--out", tmp_path / "out")
    assert result.exit_code == 2 and "300,000 runs" in one_line(result) and "--yes" in result.output
    huge = tmp_path / "huge.toml"
    huge.write_text(
        'task = "gridworld"\nmethods = ["ferl"]\nruns = 10000\n[grid]\ntau0 = [0.1, 0.2, 0.3]\n'
        "alpha = [0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0]\ngamma = [0.1, 0.2, 0.3, 0.4]\n"
    )
    result = invoke("sweep", huge, "--out", tmp_path / "out", "--yes")
    assert result.exit_code == 2 and "more than the limit of 1,000,000" in one_line(result)


def test_a_text_file_named_npz_is_named_as_such(tmp_path):
    from ferl.approximators.base import load_approximator

    fake = tmp_path / "mnist.npz"
    fake.write_text("hello")
    result = invoke(*train_args(tmp_path / "Y", "--mnist", fake))
    assert result.exit_code == 2 and "not a NumPy .npz archive" in result.output
    with pytest.raises(ValueError, match="not a NumPy .npz archive"):
        load_approximator(fake)


def test_failed_writes_leave_no_temporary_files(tmp_path, monkeypatch):
    import ferl.experiments.train as train_module

    def no_space(*args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(train_module, "plot_learning_curve", no_space)
    out = tmp_path / "R"
    result = invoke(*train_args(out))
    assert result.exit_code == 2
    assert f"cannot write {out / 'learning_curve.png'}: No space left on device" in one_line(result)
    assert sorted(p.name for p in out.iterdir()) == ["episodes.parquet", "params.npz"]  # no .tmp, no run.json


def test_train_and_sweep_give_the_same_run_the_same_id():
    """ferl train passes images_per_state=20 (robot: collision_rule='slide') explicitly, a sweep does not."""
    from ferl.experiments.sweep_spec import run_id

    by_train = resolve_config("gridworld", "ferl", env_kwargs={"images_per_state": 20})
    by_sweep = expand_spec(parse_sweep_spec({"task": "gridworld", "methods": ["ferl"], "runs": 1}))[0]
    assert by_train.env_kwargs == by_sweep.env_kwargs == {}
    assert run_id(by_train) == run_id(by_sweep)
    robot_train = resolve_config("robot", "ferl", env_kwargs={"n_goals": 2, "collision_rule": "slide"})
    robot_sweep = expand_spec(
        parse_sweep_spec({"task": "robot", "methods": ["ferl"], "runs": 1, "env": {"n_goals": 2}})
    )[0]
    assert robot_train.env_kwargs == robot_sweep.env_kwargs == {"n_goals": 2}
    assert run_id(robot_train) == run_id(robot_sweep)
    # a value that differs from the default is kept, and the robot's n_goals always is
    assert resolve_config("gridworld", "ferl", env_kwargs={"images_per_state": 5}).env_kwargs == {
        "images_per_state": 5
    }
    assert resolve_config("robot", "ferl").env_kwargs == {"n_goals": 4}


def test_the_default_presets_keep_their_run_ids():
    """Normalising must not rename the runs of the shipped studies (a resumed study would redo them)."""
    from ferl.experiments.sweep import preset_path, read_sweep_spec

    grid = expand_spec(read_sweep_spec(preset_path("gridworld-quick")))
    assert all(c.env_kwargs == {} for c in grid)
    robot = expand_spec(read_sweep_spec(preset_path("robot-quick")))
    assert sorted({c.env_kwargs["n_goals"] for c in robot}) == [1, 2]
    assert all(set(c.env_kwargs) == {"n_goals"} for c in robot)


def test_run_files_are_made_durable(tmp_path, monkeypatch):
    """Every write fsyncs the file, renames it and then fsyncs the directory (after a power cut a renamed
    file could otherwise vanish)."""
    import os

    from ferl import atomic

    events = []
    real_fsync, real_replace = os.fsync, os.replace

    def fsync(fd):
        events.append(("fsync", os.path.realpath(f"/proc/self/fd/{fd}")))
        real_fsync(fd)

    def replace(src, dst):
        events.append(("rename", os.path.realpath(dst)))
        real_replace(src, dst)

    monkeypatch.setattr(atomic.os, "fsync", fsync)
    monkeypatch.setattr(atomic.os, "replace", replace)
    from ferl.experiments.train import train

    train(resolve_config("gridworld", "nnrl", episodes=5), tmp_path / "R")
    run_dir = os.path.realpath(tmp_path / "R")
    for name in ("episodes.parquet", "params.npz", "learning_curve.png", "run.json"):
        target = os.path.join(run_dir, name)
        i = events.index(("rename", target))
        assert events[i - 1][0] == "fsync" and events[i - 1][1].endswith(".tmp" + os.path.splitext(name)[1])
        assert events[i + 1] == ("fsync", run_dir), name
    np.testing.assert_equal(results.is_finished(tmp_path / "R"), True)


def test_sweep_takes_a_preset_by_name(tmp_path, monkeypatch):
    from pathlib import Path

    from ferl.cli.sweep import _sweep_file
    from ferl.experiments.sweep_spec import preset_path

    monkeypatch.chdir(tmp_path)
    assert _sweep_file(Path("gridworld-scale")) == preset_path("gridworld-scale")
    (tmp_path / "gridworld-scale").write_text("a file of that name is the file")
    assert _sweep_file(Path("gridworld-scale")) == Path("gridworld-scale")
    assert _sweep_file(Path("mine.toml")) == Path("mine.toml")  # a missing file: read_sweep_spec says so
    result = invoke("sweep", "gridworld-scal", "--out", tmp_path / "out")
    assert result.exit_code == 2
    message = one_line(result)
    assert "gridworld-scal: no such sweep file, and no preset named 'gridworld-scal'" in message
    assert "gridworld-scale" in message and "robot-extended" in message  # the names to choose from
