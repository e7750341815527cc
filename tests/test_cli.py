"""The command line as a user meets it: exit codes, one-line errors, the files of a run."""

import gzip
import json
import os
import signal
import time
from types import SimpleNamespace

import pytest
from typer.testing import CliRunner

from ferl.cli import app

runner = CliRunner()


def invoke(*args):
    return runner.invoke(app, list(args))


def test_train_gridworld_smoke(tmp_path):
    result = invoke(
        "train", "gridworld", "--episodes", "30", "--seed", "2", "--out", str(tmp_path), "--no-progress"
    )
    assert result.exit_code == 0, result.output
    assert "run summary" in result.output
    summary = json.loads((tmp_path / "run.json").read_text())
    assert summary["episodes_done"] == 30
    assert summary["config"]["method"] == "scaled-ferl"
    assert "evaluating the learned policy" not in result.output  # --no-progress: no progress lines


def test_train_says_when_learning_is_over_and_the_evaluation_begins(tmp_path):
    from ferl.experiments.config import resolve_config
    from ferl.experiments.train import train

    result = invoke("train", "gridworld", "--episodes", "20", "--out", str(tmp_path / "cli"))
    assert result.exit_code == 0, result.output
    assert "learning done; evaluating the learned policy" in result.output
    calls = []

    def on_progress(records):
        calls.append(("progress", len(records["reward"])))

    config = resolve_config("gridworld", "ferl", episodes=20, seed=1)
    run = train(config, on_progress=on_progress, on_evaluate=lambda: calls.append(("evaluate",)), chunk=10)
    assert calls == [("progress", 10), ("progress", 20), ("evaluate",)]  # once, after the last episode
    assert "success" in run.summary


@pytest.mark.parametrize("method", ["ferl", "nnrl"])
def test_train_other_methods_with_overrides(tmp_path, method):
    result = invoke(
        "train", "gridworld", "--method", method, "--episodes", "10", "--alpha", "0.002",
        "--gamma", "0.9", "--lam", "0.7", "--hidden", "8", "--tau0", "1", "--tauk", "0.001",
        "--out", str(tmp_path), "--no-progress",
    )  # fmt: skip
    assert result.exit_code == 0, result.output
    config = json.loads((tmp_path / "run.json").read_text())["config"]
    assert (config["alpha"], config["gamma"], config["lam"], config["hidden"]) == (0.002, 0.9, 0.7, 8)
    assert (config["tau0"], config["tauk"]) == (1.0, 0.001)


@pytest.mark.parametrize("task", ["gridworld", "robot"])
def test_train_trace_type_and_weight_init_reading(tmp_path, task):
    """--traces and --weight-init-std reach the run (recorded only when not at their defaults)."""
    args = ["train", task, "--method", "ferl", "--episodes", "3", "--no-progress"]
    if task == "robot":
        args += ["--goals", "1"]
    result = invoke(
        *args, "--traces", "replacing", "--weight-init-std", "0.001", "--out", str(tmp_path / "a")
    )
    assert result.exit_code == 0, result.output
    config = json.loads((tmp_path / "a" / "run.json").read_text())["config"]
    assert (config["traces"], config["weight_init_std"]) == ("replacing", 0.001)
    assert invoke(*args, "--out", str(tmp_path / "b")).exit_code == 0
    config = json.loads((tmp_path / "b" / "run.json").read_text())["config"]
    assert "traces" not in config and "weight_init_std" not in config


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--traces", "dutch"], "--traces"),
        (["--weight-init-std", "-1"], "weight_init_std"),
        (["--episodes", "-3"], "episodes"),
        (["--tau0", "0"], "tau0"),
        (["--tau0", "-1"], "tau0"),
        (["--scale", "abc"], "--scale"),
        (["--method", "nnrl", "--scale", "2"], "scale"),
    ],
)
def test_bad_values_give_one_line_errors(tmp_path, args, needle):
    result = invoke("train", "gridworld", *args, "--out", str(tmp_path), "--no-progress")
    assert result.exit_code == 2
    assert needle in result.output
    assert "Traceback" not in result.output
    assert not (tmp_path / "run.json").exists()


def test_unknown_method_is_rejected(tmp_path):
    result = invoke("train", "gridworld", "--method", "sarsa", "--out", str(tmp_path))
    assert result.exit_code == 2
    assert "sarsa" in result.output


def test_corrupt_mnist_file_is_named(tmp_path):
    images = tmp_path / "train-images-idx3-ubyte.gz"
    labels = tmp_path / "train-labels-idx1-ubyte.gz"
    images.write_bytes(gzip.compress(b"\x00\x00\x08\x03" + b"\x00" * 10))
    labels.write_bytes(gzip.compress(b"\x00\x00\x08\x01" + b"\x00" * 10))
    result = invoke(
        "train", "gridworld", "--mnist", str(tmp_path), "--episodes", "5", "--out", str(tmp_path / "r")
    )
    assert result.exit_code == 2
    assert "train-images-idx3-ubyte" in result.output
    assert "Traceback" not in result.output


def test_bench_robot_and_bad_goals():
    result = invoke("bench", "--task", "robot", "--goals", "1", "--episodes", "2")
    assert result.exit_code == 0, result.output
    assert "robot, 1 goal" in result.output
    result = invoke("bench", "--task", "robot", "--goals", "7")
    assert result.exit_code == 2
    assert "--goals" in result.output


def test_bench_prints_steps_per_second():
    result = invoke("bench", "--task", "gridworld", "--episodes", "20")
    assert result.exit_code == 0, result.output
    for method in ("scaled-ferl", "ferl", "nnrl"):
        assert method in result.output
    assert "steps/s" in result.output


@pytest.mark.parametrize("study", ["gridworld", "robot"])
def test_reproduce_help_gives_the_presets_episode_counts(study):
    from ferl.experiments.sweep_spec import preset_path, read_sweep_spec  # noqa: PLC0415

    full, quick = (read_sweep_spec(preset_path(name)).episodes for name in (study, f"{study}-quick"))
    assert full > quick > 0
    result = runner.invoke(app, ["reproduce", study, "--help"], env={"COLUMNS": "200"})
    assert result.exit_code == 0, result.output
    assert f"[default: ({full}; quick: {quick})]" in result.output


def test_library_warnings_are_one_line(tmp_path):
    broken = tmp_path / "runs" / "gridworld-ferl-0123456789ab"
    broken.mkdir(parents=True)
    (broken / "run.json").write_text("{not json")
    result = invoke("report", str(tmp_path))
    assert result.exit_code == 2
    assert f"warning: left out of the report: {broken}/run.json: not valid JSON" in " ".join(
        result.output.split()
    )
    assert "UserWarning" not in result.output and "sweep.py" not in result.output


@pytest.mark.parametrize(
    ("sig", "word", "code"), [(signal.SIGINT, "interrupted", 130), (signal.SIGTERM, "terminated", 143)]
)
def test_train_stopped_by_ctrl_c_or_sigterm_says_so_in_one_line(tmp_path, monkeypatch, sig, word, code):
    import ferl.experiments.train as train_module  # noqa: PLC0415

    def stopped(*args, **kwargs):
        os.kill(os.getpid(), sig)  # as if from the terminal or a batch scheduler, while learning
        for _ in range(100):  # Python raises the KeyboardInterrupt between two of these sleeps
            time.sleep(0.05)
        raise AssertionError("the signal did not stop the run")

    def unhandled(signum, frame):  # instead of SIGTERM's default, which would end the whole test session
        pytest.fail("the CLI left SIGTERM unhandled")

    monkeypatch.setattr(train_module, "train", stopped)
    signal.signal(signal.SIGTERM, unhandled)
    # Python's own Ctrl-C handler, as in a `ferl` started from a terminal. A test run started in the
    # background by a shell without job control (`cmd &` in a script) inherits SIGINT ignored, and Python
    # then keeps it ignored: the SIGINT never became a KeyboardInterrupt and this test failed.
    previous_sigint = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        result = invoke("train", "gridworld", "--out", str(tmp_path / "run"), "--no-progress")
        assert signal.getsignal(signal.SIGTERM) is unhandled  # put back after the run
    finally:
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
        signal.signal(signal.SIGINT, previous_sigint)
    assert result.exit_code == code, result.output
    assert f"{word}: the run into {tmp_path / 'run'} did not finish" in " ".join(result.output.split())
    assert "Traceback" not in result.output


def test_version_names_the_source_hash_that_runs_record():
    from ferl import __version__  # noqa: PLC0415
    from ferl.compiled import package_stamp  # noqa: PLC0415

    result = invoke("--version")
    assert result.exit_code == 0, result.output
    assert result.output.strip() == f"ferl {__version__} (source sha256 {package_stamp()[:12]})"


def test_train_says_when_it_compiles_the_loop_and_only_then(tmp_path, monkeypatch):
    """The message comes when Numba compiles while the learning loop is loaded (a compile forced here by a
    function new to Numba), and not when the loop is loaded already."""
    from numba import njit  # noqa: PLC0415

    from ferl.cli import COMPILING  # noqa: PLC0415
    from ferl.engine import runner  # noqa: PLC0415

    args = ["train", "gridworld", "--episodes", "5", "--no-progress", "--out"]
    assert invoke(*args, str(tmp_path / "a")).exit_code == 0
    warm = invoke(*args, str(tmp_path / "b"))
    assert warm.exit_code == 0 and COMPILING not in warm.output
    real = runner._compiled_loop

    def loop_with_a_fresh_compile(env):
        module, steps = real(env)  # the task's compiled-loop module

        def compiling_chunk(*chunk_args):
            njit(lambda x: x + 1)(1)  # a new function: Numba compiles it
            return module.run_chunk(*chunk_args)

        return SimpleNamespace(**{**vars(module), "run_chunk": compiling_chunk}), steps

    monkeypatch.setattr(runner, "_compiled_loop", loop_with_a_fresh_compile)
    cold = invoke(*args, str(tmp_path / "c"))
    assert cold.exit_code == 0, cold.output
    assert cold.output.count(COMPILING) == 1 and cold.output.index(COMPILING) < cold.output.index(
        "run summary"
    )
