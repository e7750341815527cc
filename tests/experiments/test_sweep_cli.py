"""Sweeps from the CLI (ferl sweep, reproduce, report), the API's argument checks, the progress display."""

import json
import shutil
import sys
import types
from pathlib import Path

import numpy as np
import pytest
from sweep_helpers import TINY, assert_same_sweep, tiny_configs, write_toml
from typer.testing import CliRunner

from ferl.analysis.report import load_runs
from ferl.cli import app
from ferl.experiments import results
from ferl.experiments.config import resolve_config
from ferl.experiments.sweep import (
    finished_runs,
    run_name,
    run_sweep,
    scan_runs,
)

runner = CliRunner()


def test_bad_api_arguments(tmp_path):
    with pytest.raises(ValueError, match="backend"):
        run_sweep([], tmp_path, backend="slurm")
    with pytest.raises(ValueError, match="jobs"):
        run_sweep([], tmp_path, jobs=0)
    with pytest.raises(ValueError, match="address"):
        run_sweep([], tmp_path, address="auto")


# --- the command line -------------------------------------------------------------------------------


def test_cli_sweep(reference, tmp_path):
    ref_out, _ = reference
    out = tmp_path / "out"
    result = runner.invoke(
        app, ["sweep", str(write_toml(tmp_path)), "--out", str(out), "-j", "1", "--no-progress"]
    )
    assert result.exit_code == 0, result.output
    assert "8 runs" in result.output
    assert_same_sweep(out, ref_out)
    again = runner.invoke(app, ["sweep", str(write_toml(tmp_path)), "--out", str(out), "--no-progress"])
    assert again.exit_code == 0, again.output
    assert "8 finished already, 0 to do" in " ".join(again.output.split())


def test_cli_sweep_bad_key_exits_2(tmp_path):
    path = write_toml(tmp_path, TINY.replace("tau0 = [0.5, 1.0]", "tua0 = [0.5]"), name="oops.toml")
    result = runner.invoke(app, ["sweep", str(path), "--out", str(tmp_path / "out")])
    assert result.exit_code == 2
    assert "oops.toml: grid.tua0" in result.output
    assert "Traceback" not in result.output
    assert not (tmp_path / "out").exists()


def test_cli_sweep_failing_run_exits_1(tmp_path, monkeypatch):
    import ferl.experiments.train as train_module

    real_train = train_module.train

    def flaky(config, *args, **kwargs):
        if config.seed == 1:
            raise RuntimeError("boom")
        return real_train(config, *args, **kwargs)

    monkeypatch.setattr(train_module, "train", flaky)
    text = TINY.replace('"scaled-ferl", ', "").replace("tau0 = [0.5, 1.0]", "")
    result = runner.invoke(app, ["sweep", str(write_toml(tmp_path, text)), "--out", str(tmp_path), "-j", "1"])
    assert result.exit_code == 1
    broken = resolve_config("gridworld", "ferl", episodes=20, seed=1)
    assert f"{run_name(broken)}: RuntimeError: boom" in result.output
    assert len(finished_runs(tmp_path)) == 1


@pytest.fixture
def fake_report(monkeypatch):
    calls = []
    module = types.ModuleType("ferl.analysis.report")
    module.write_report = lambda out_dir: calls.append(out_dir) or (out_dir / "report.md")
    monkeypatch.setitem(sys.modules, "ferl.analysis.report", module)
    return calls


def test_cli_reproduce_gridworld_quick_smoke(tmp_path, fake_report):
    out = tmp_path / "repro"
    args = ["reproduce", "gridworld", "--quick", "--runs", "1", "--episodes", "20", "--methods", "ferl"]
    result = runner.invoke(app, [*args, "--out", str(out), "--jobs", "1", "--no-progress"])
    assert result.exit_code == 0, result.output
    configs = [json.loads((d / "run.json").read_text())["config"] for d in finished_runs(out)]
    assert sorted((c["method"], c["tau0"], c["tauk"], c["episodes"], c["seed"]) for c in configs) == [
        ("ferl", 0.5, 0.01, 20, 0),
        ("ferl", 1.0, 0.01, 20, 0),
    ]
    assert fake_report == [out]
    assert "report written" in result.output


def test_cli_reproduce_runs_the_part_that_only_selects(tmp_path, fake_report):
    out = tmp_path / "repro"
    args = ["reproduce", "gridworld", "--quick", "--runs", "1", "--episodes", "20", "--methods", "ferl"]
    result = runner.invoke(
        app, [*args, "--only", "tau0=1.0", "--out", str(out), "--jobs", "1", "--no-progress"]
    )
    assert result.exit_code == 0, result.output
    configs = [json.loads((d / "run.json").read_text())["config"] for d in finished_runs(out)]
    assert [(c["method"], c["tau0"], c["seed"]) for c in configs] == [("ferl", 1.0, 0)]
    assert fake_report == [out]
    bad = runner.invoke(app, [*args, "--only", "tau0=7.0", "--out", str(out), "--no-progress"])
    assert bad.exit_code == 2 and "tau0" in bad.output


def test_cli_sweep_counts_the_runs_for_yes_after_only(tmp_path, monkeypatch):
    import ferl.experiments.sweep_spec as sweep_spec

    monkeypatch.setattr(sweep_spec, "CONFIRM_ABOVE", 3)
    spec = write_toml(
        tmp_path, 'task = "gridworld"\nmethods = ["nnrl"]\nruns = 2\nepisodes = 5\n[grid]\nhidden = [3, 4]\n'
    )
    args = ["sweep", str(spec), "--out", str(tmp_path / "out"), "-j", "1", "--no-progress"]
    refused = runner.invoke(app, args)
    assert refused.exit_code == 2 and "4 runs, more than 3" in " ".join(refused.output.split())
    part = runner.invoke(app, [*args, "--only", "hidden=3"])
    assert part.exit_code == 0, part.output
    assert len(finished_runs(tmp_path / "out")) == 2


def test_cli_reproduce_bad_methods(tmp_path, fake_report):
    result = runner.invoke(app, ["reproduce", "gridworld", "--methods", "ferl,sarsa", "--out", str(tmp_path)])
    assert result.exit_code == 2
    assert "sarsa" in result.output
    assert fake_report == []


def test_cli_report(reference, tmp_path, fake_report, monkeypatch):
    out, _ = reference
    empty = runner.invoke(app, ["report", str(tmp_path)])
    assert empty.exit_code == 2
    assert "no finished runs" in empty.output
    result = runner.invoke(app, ["report", str(out)])
    assert result.exit_code == 0, result.output
    assert fake_report == [out]
    monkeypatch.setitem(sys.modules, "ferl.analysis.report", None)  # the module not installed
    missing = runner.invoke(app, ["report", str(out)])
    assert missing.exit_code == 0
    assert "report skipped" in missing.output


def test_progress_display_is_one_bar_for_the_sweep(tmp_path):
    import io

    from rich.console import Console

    buffer = io.StringIO()
    console = Console(file=buffer, width=120, force_terminal=False)
    outcome = run_sweep(tiny_configs(seeds=(0,), tau0s=(0.5,)), tmp_path, jobs=1, console=console)
    assert outcome.done == 2
    text = buffer.getvalue()
    assert "2/2" in text and "diverged 0" in text and "failed 0" in text


def test_robot_runs_keep_their_trajectories(tmp_path):
    """A robot run written by the sweep driver has the same files as one written by `ferl train`."""
    config = resolve_config("robot", "scaled-ferl", episodes=2, seed=0, env_kwargs={"n_goals": 1})
    outcome = run_sweep([config], tmp_path, jobs=1, progress=False)
    assert outcome.done == 1
    (run_dir,) = finished_runs(tmp_path)
    table = results.read_episodes(run_dir / results.TRAJECTORIES_FILE)
    assert set(table["case"]) == {"N->SW"}
    summary = results.read_run(run_dir)
    assert summary["evaluation"]["N->SW"]["steps"] == int(np.sum(table["case"] == "N->SW")) - 1


def test_one_scan_checks_each_run_directory_once(reference, tmp_path, monkeypatch):
    ref_out, _ = reference
    out = tmp_path / "copy"
    shutil.copytree(ref_out, out)
    runs_dir = out / "runs"
    broken = sorted(p for p in runs_dir.iterdir() if not p.name.startswith("."))[0]
    (broken / results.EPISODES_FILE).unlink()  # run.json left: unfinished, with its reason
    (runs_dir / "no-run-json").mkdir()  # not a run: in neither list
    checked = []
    original = results.check_finished
    monkeypatch.setattr(results, "check_finished", lambda d: checked.append(Path(d).name) or original(d))
    runs, problems = load_runs(out)
    assert sorted(checked) == sorted(p.name for p in runs_dir.iterdir() if not p.name.startswith("."))
    assert len(runs) == 7 and broken.name not in {r.name for r in runs}
    assert len(problems) == 1 and str(broken) in problems[0] and results.EPISODES_FILE in problems[0]
    finished, unfinished = scan_runs(out)
    assert [p for p, _ in finished] == finished_runs(out) == sorted(r.path for r in runs)
    assert [p for p, _ in unfinished] == [broken]
