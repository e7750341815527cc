"""The command line and the table of methods (ferl.methods): every method trains, --scale takes every rule,
--scale-alpha learns Z, the method lists of bench and reproduce come from the table."""

import json

import pytest
from typer.testing import CliRunner

from ferl.cli import app
from ferl.methods import METHODS, PAPER_METHODS
from ferl.tasks import task

runner = CliRunner()
NEW_METHODS = [m for m in METHODS if m not in PAPER_METHODS]
RUN_FILES = {"run.json", "episodes.parquet", "params.npz", "learning_curve.png"}


def invoke(*args):
    return runner.invoke(app, list(args), env={"COLUMNS": "200"})


def config_of(out):
    return json.loads((out / "run.json").read_text())


@pytest.mark.parametrize("method", NEW_METHODS)
def test_every_new_method_trains_on_the_digit_floor_and_writes_the_run_files(tmp_path, method):
    result = invoke("train", "gridworld", "--method", method, "--episodes", "6", "--out", str(tmp_path))
    assert result.exit_code == 0, result.output
    assert "run summary" in result.output
    assert RUN_FILES <= {p.name for p in tmp_path.iterdir()}
    summary = config_of(tmp_path)
    assert summary["episodes_done"] == 6 and summary["config"]["method"] == method
    assert (summary["config"]["scale"] is None) == (not METHODS[method].has_scale)


def test_a_new_method_trains_on_the_robot_task_with_its_tauk(tmp_path):
    result = invoke("train", "robot", "--method", "scaled-eerl", "--episodes", "2", "--out", str(tmp_path),
                    "--no-progress")  # fmt: skip
    assert result.exit_code == 0, result.output
    assert config_of(tmp_path)["config"]["tauk"] == task("robot").default_tauk("scaled-eerl") == 0.01


def test_learnable_scale_learns_z_and_records_its_final_value(tmp_path):
    result = invoke("train", "gridworld", "--scale", "learnable", "--episodes", "6",
                    "--out", str(tmp_path / "a"), "--no-progress")  # fmt: skip
    assert result.exit_code == 0, result.output
    summary = config_of(tmp_path / "a")
    assert (summary["config"]["scale"], summary["config"]["scale_alpha"]) == (28.0, 0.01)
    assert summary["final_scale"] >= 1.0
    assert "learned Z at the end" in result.output
    result = invoke("train", "gridworld", "--method", "eerl", "--scale", "4", "--scale-alpha", "0.05",
                    "--episodes", "3", "--out", str(tmp_path / "b"), "--no-progress")  # fmt: skip
    assert result.exit_code == 0, result.output
    config = config_of(tmp_path / "b")["config"]
    assert (config["scale"], config["scale_alpha"]) == (4.0, 0.05)


def test_hidden_aware_scale_grows_with_the_hidden_nodes(tmp_path):
    result = invoke("train", "gridworld", "--scale", "hidden_aware", "--hidden", "40", "--episodes", "2",
                    "--out", str(tmp_path), "--no-progress")  # fmt: skip
    assert result.exit_code == 0, result.output
    config = config_of(tmp_path)["config"]
    assert "scale_alpha" not in config  # a fixed Z: recorded as before
    assert config["scale"] == pytest.approx(28.0 * 40 / 20)


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--scale", "cube"], "hidden_aware"),
        (["--scale", "-3"], "--scale must be a positive number"),
        (["--scale", "nan"], "--scale must be a positive number"),
        (["--method", "nnrl-silu", "--scale", "2"], "scale applies to the RBM methods only"),
        (["--method", "nnrl-dsilu", "--scale-alpha", "0.1"], "scale_alpha applies to the RBM methods only"),
        (["--scale", "learnable", "--scale-alpha", "0"], "scale_alpha must be > 0"),
    ],
)
def test_bad_scale_settings_give_one_line_errors(tmp_path, args, needle):
    result = invoke("train", "gridworld", *args, "--episodes", "2", "--out", str(tmp_path), "--no-progress")
    assert result.exit_code == 2, result.output
    assert needle in result.output
    assert "Traceback" not in result.output


@pytest.mark.parametrize("task", ["gridworld", "robot"])
def test_train_help_lists_every_method_with_its_summary_and_defaults(task):
    result = invoke("train", task, "--help")
    assert result.exit_code == 0, result.output
    text = " ".join(result.output.replace("│", " ").split())
    for name, m in METHODS.items():
        assert f"{name}: {m.summary}" in text
    assert "hidden_aware" in text and "learnable" in text and "--scale-alpha" in text
    if task == "robot":
        assert "0.01 scaled-ferl and scaled-eerl, 0.002 the others" in text


def test_unknown_method_names_the_choices():
    result = invoke("train", "gridworld", "--method", "dqn", "--episodes", "2")
    assert result.exit_code == 2
    assert "nnrl-dsilu" in result.output


def test_bench_times_the_methods_it_is_given_and_rejects_unknown_ones():
    result = invoke("bench", "--task", "gridworld", "--episodes", "3", "--methods", "eerl,nnrl-silu")
    assert result.exit_code == 0, result.output
    rows = [line for line in result.output.splitlines() if "digit floor" in line]
    assert [r.split("│")[2].strip() for r in rows] == ["eerl", "nnrl-silu"]
    result = invoke("bench", "--task", "gridworld", "--methods", "eerl,sarsa")
    assert result.exit_code == 2 and "sarsa" in result.output


def test_reproduce_extended_runs_the_new_methods_then_the_report(tmp_path):
    out = tmp_path / "ext"
    result = invoke("reproduce", "gridworld", "--extended", "--runs", "1", "--episodes", "3",
                    "--methods", "eerl,nnrl-dsilu", "--jobs", "1",
                    "--out", str(out), "--no-progress")  # fmt: skip
    assert result.exit_code == 0, result.output
    runs = sorted(p.name for p in (out / "runs").iterdir())
    assert len(runs) == 2 * 9  # 2 methods x the paper's 9 schedules x 1 run
    assert {r.split("-")[1] for r in runs} == {"eerl", "nnrl"}
    assert (out / "report" / "report.md").is_file()


def test_reproduce_quick_and_extended_together_is_an_error(tmp_path):
    result = invoke("reproduce", "robot", "--quick", "--extended", "--out", str(tmp_path))
    assert result.exit_code == 2
    assert "not both" in result.output
