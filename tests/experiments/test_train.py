"""One learning run end to end: output files, determinism, interruption, and the learning criterion."""

import json
import os
import platform
import shlex
import sys
from datetime import UTC, datetime, timedelta

import gymnasium as gym
import numba
import numpy as np
import pytest

from ferl.approximators.base import load_approximator
from ferl.compiled import package_stamp
from ferl.experiments import results
from ferl.experiments.config import resolve_config
from ferl.experiments.provenance import cpu_name
from ferl.experiments.train import train


@pytest.fixture(scope="module")
def small_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("run")
    config = resolve_config("gridworld", "scaled-ferl", episodes=60, seed=5)
    return out, train(config, out)


def test_run_writes_every_file(small_run):
    out, result = small_run
    for name in ("episodes.parquet", "run.json", "params.npz", "learning_curve.png"):
        assert (out / name).is_file(), name
    assert not list(out.glob(".*tmp*")), "temporary files left behind"


def test_episodes_table_has_one_row_per_episode(small_run):
    out, result = small_run
    table = results.read_episodes(out / "episodes.parquet")
    assert list(table["episode"]) == list(range(60))
    assert set(table) >= {"episode", "reward", "steps", "tau"}
    np.testing.assert_allclose(table["tau"], 0.5 / (1 + 0.01 * np.arange(60)))
    assert np.all((table["steps"] >= 1) & (table["steps"] <= 1000))
    # rewards are those of the floor: +1 or -0.01 at the end, or 0 after a truncated episode
    for reward, steps in zip(table["reward"], table["steps"], strict=True):
        assert reward in (1.0, -0.01) or (reward == 0.0 and steps == 1000)


def test_run_json_records_everything(small_run):
    out, result = small_run
    summary = json.loads((out / "run.json").read_text())
    assert summary["config"]["alpha"] == pytest.approx(0.28)
    assert summary["config"]["scale"] == pytest.approx(28.0)
    assert summary["seed"] == 5
    for key in (
        "success",
        "greedy_optimal_fraction",
        "total_steps",
        "wall_seconds",
        "cpu_seconds",
        "kernel_load_seconds",
        "data_source",
        "ferl_version",
        "ferl_source_sha256",
    ):
        assert key in summary, key
    assert summary["ferl_source_sha256"] == package_stamp() and len(package_stamp()) == 64
    assert isinstance(summary["success"], bool)
    assert 0.0 <= summary["greedy_optimal_fraction"] <= 1.0
    assert summary["total_steps"] == int(result.records["steps"].sum())
    # learning is one thread: its CPU time is positive and no more than its wall time (plus clock grain)
    assert 0.0 < summary["cpu_seconds"] <= summary["wall_seconds"] + 0.02
    assert summary["data_source"] == "first 1000 MNIST training images, shipped with ferl"


def test_run_json_records_when_where_and_with_what(small_run):
    out, _ = small_run
    made = json.loads((out / "run.json").read_text())["provenance"]
    when = datetime.fromisoformat(made["utc"])
    assert when.utcoffset() == timedelta(0) and abs(datetime.now(UTC) - when) < timedelta(minutes=30)
    assert made["command"] == shlex.join(sys.argv)
    assert made["python"] == platform.python_version()
    assert (made["numpy"], made["numba"], made["gymnasium"]) == (
        np.__version__,
        numba.__version__,
        gym.__version__,
    )
    assert made["cpu"] == cpu_name() and made["cpu"] and made["cpu_count"] == os.cpu_count()


def test_saved_parameters_load_back(small_run):
    out, result = small_run
    model = load_approximator(out / "params.npz")
    state = result.env.unwrapped.images[0, 0]
    np.testing.assert_array_equal(model.values(state), result.approximator.values(state))


def test_same_seed_same_episodes(tmp_path):
    config = resolve_config("gridworld", "ferl", episodes=40, seed=11)
    train(config, tmp_path / "a")
    train(config, tmp_path / "b")
    a = results.read_episodes(tmp_path / "a" / "episodes.parquet")
    b = results.read_episodes(tmp_path / "b" / "episodes.parquet")
    for key in a:
        np.testing.assert_array_equal(a[key], b[key])
    other = train(resolve_config("gridworld", "ferl", episodes=40, seed=12))
    assert not np.array_equal(other.records["steps"], a["steps"])


def test_interrupted_run_leaves_no_completion_marker(tmp_path, monkeypatch):
    out = tmp_path / "run"
    config = resolve_config("gridworld", "nnrl", episodes=5, seed=0)
    train(config, out)
    assert (out / "run.json").exists()

    def broken(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(results, "write_episodes", broken)
    with pytest.raises(KeyboardInterrupt):
        train(config, out, overwrite=True)
    assert not (out / "run.json").exists(), "a stale run.json would make an unfinished rerun look complete"


def test_a_finished_run_is_never_replaced_by_accident(tmp_path):
    out = tmp_path / "run"
    config = resolve_config("gridworld", "nnrl", episodes=5, seed=0)
    train(config, out)
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    with pytest.raises(FileExistsError, match="finished run"):
        train(config, out)
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before


@pytest.mark.parametrize(
    "env_kwargs", [{"images_per_state": 0}, {"mnist_path": "/nonexistent"}], ids=["images", "mnist"]
)
def test_a_rejected_overwrite_leaves_the_finished_run_intact(tmp_path, env_kwargs):
    """Input that fails late (building the environment) must not touch the run already there."""
    out = tmp_path / "run"
    train(resolve_config("gridworld", "nnrl", episodes=5, seed=0), out)
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    bad = resolve_config("gridworld", "nnrl", episodes=5, seed=0, env_kwargs=env_kwargs)
    with pytest.raises((ValueError, OSError)):
        train(bad, out, overwrite=True)
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert results.is_finished(out)


def test_diverging_run_is_recorded(tmp_path):
    config = resolve_config("gridworld", "ferl", episodes=200, seed=0, alpha=1e6)
    result = train(config, tmp_path)
    summary = json.loads((tmp_path / "run.json").read_text())
    assert summary["diverged"] is True
    assert summary["success"] is False
    assert summary["diverged_episode"] == result.summary["episodes_done"]
    assert np.all(np.isfinite(result.records["reward"]))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_scaled_ferl_learns_the_floor(seed):
    """Section 3.1: scaled FERL with tau0 = 0.5, tauk = 0.01 converges after about 5250 episodes.

    With 6000 episodes every one of these seeds (and 10 of 10 tried) ends with the greedy action optimal for
    all 160 images and about 8 steps per episode (the optimum).
    """
    result = train(resolve_config("gridworld", "scaled-ferl", episodes=6000, seed=seed, tau0=0.5, tauk=0.01))
    assert result.summary["success"], result.summary["greedy_optimal_fraction"]
    assert result.summary["final_mean_reward"] == pytest.approx(1.0)
    assert result.summary["final_mean_steps"] < 9.0
