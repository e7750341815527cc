"""Resume inside a run: a run interrupted at any chunk and resumed from its checkpoint gives the episodes
and parameters of an uninterrupted run, bit for bit, on both tasks; a checkpoint of another run is refused."""

from __future__ import annotations

import numpy as np
import pytest

from ferl.engine.checkpoint import CheckpointMismatch, load_checkpoint
from ferl.experiments import results
from ferl.experiments.backends import execute_run
from ferl.experiments.config import resolve_config
from ferl.experiments.train import train

CASES = {
    "gridworld": dict(task="gridworld", method="scaled-ferl", episodes=900, chunk=200),
    "robot": dict(task="robot", method="ferl", episodes=60, chunk=20, env_kwargs={"n_goals": 2}),
    "nnrl-float32": dict(task="gridworld", method="nnrl", episodes=600, chunk=150, dtype="float32"),
    "ferl-replacing": dict(
        task="gridworld", method="ferl", episodes=600, chunk=150, traces="replacing", weight_init_std=0.001
    ),
}


def _config(case, seed=3):
    spec = dict(CASES[case])
    chunk = spec.pop("chunk")
    return resolve_config(spec.pop("task"), spec.pop("method"), seed=seed, **spec), chunk


def _interrupt_after(n_calls):
    calls = [0]

    def on_progress(records):
        calls[0] += 1
        if calls[0] == n_calls:
            raise KeyboardInterrupt

    return on_progress


def assert_same_run(a, b):
    assert a.records.keys() == b.records.keys()
    for key in a.records:
        np.testing.assert_array_equal(a.records[key], b.records[key], err_msg=key)
    for key in a.approximator.params:
        np.testing.assert_array_equal(a.approximator.params[key], b.approximator.params[key], err_msg=key)
    for key in ("success", "final_mean_reward", "total_steps", "episodes_done"):
        assert a.summary.get(key) == b.summary.get(key), key


@pytest.fixture(scope="module")
def uninterrupted():
    out = {}
    for case in CASES:
        config, chunk = _config(case)
        out[case] = train(config, chunk=chunk)
    return out


@pytest.mark.parametrize("case", list(CASES))
@pytest.mark.parametrize("stop_at", [1, 3])
def test_resumed_run_is_bit_identical(tmp_path, uninterrupted, case, stop_at):
    config, chunk = _config(case)
    out = tmp_path / "run"
    with pytest.raises(KeyboardInterrupt):
        train(config, out, on_progress=_interrupt_after(stop_at), chunk=chunk, checkpoint_every=0)
    assert not results.is_finished(out)
    saved = load_checkpoint(out / results.CHECKPOINT_FILE)
    assert saved.episodes_done == stop_at * chunk
    with pytest.raises(FileExistsError, match="unfinished run with a checkpoint"):
        train(config, out, chunk=chunk)  # neither resume nor overwrite: refused
    resumed = train(config, out, resume=True, chunk=chunk)
    assert resumed.summary["resumed_at_episode"] == stop_at * chunk
    for clock in ("wall_seconds", "cpu_seconds"):  # the time before the interruption is counted too
        assert resumed.summary[clock] > saved.meta[clock] > 0.0, clock
    assert_same_run(uninterrupted[case], resumed)
    assert results.is_finished(out) and not (out / results.CHECKPOINT_FILE).exists()


def test_a_checkpoint_of_another_run_is_refused(tmp_path):
    config, chunk = _config("gridworld")
    with pytest.raises(KeyboardInterrupt):
        train(config, tmp_path, on_progress=_interrupt_after(1), chunk=chunk, checkpoint_every=0)
    other, _ = _config("gridworld", seed=4)
    with pytest.raises(CheckpointMismatch, match="seed=3 there, 4 now"):
        train(other, tmp_path, resume=True, chunk=chunk)


def test_a_sweep_worker_resumes_from_its_checkpoint(tmp_path, uninterrupted):
    """The worker of a sweep (execute_run) goes on from a checkpoint of the same run, and discards one
    that belongs to another run (a stale file) instead of failing."""
    config, chunk = _config("gridworld")
    checkpoint = tmp_path / "ckpt.npz"
    with pytest.raises(KeyboardInterrupt):
        train(config, checkpoint=checkpoint, on_progress=_interrupt_after(2), chunk=chunk, checkpoint_every=0)
    payload = execute_run(config, checkpoint)
    assert payload["ok"] and payload["summary"]["resumed_at_episode"] == 2 * chunk
    np.testing.assert_array_equal(payload["records"]["reward"], uninterrupted["gridworld"].records["reward"])
    assert not checkpoint.exists()
    stale_config, _ = _config("gridworld", seed=4)
    with pytest.raises(KeyboardInterrupt):
        train(stale_config, checkpoint=checkpoint, on_progress=_interrupt_after(1), checkpoint_every=0)
    payload = execute_run(config, checkpoint)
    assert payload["ok"] and "resumed_at_episode" not in payload["summary"]
