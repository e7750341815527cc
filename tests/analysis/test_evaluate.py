"""``ferl.analysis.evaluate`` and ``ferl evaluate``: a learned run's policy played without learning."""

from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from ferl.analysis.evaluate import evaluate_run
from ferl.cli import app
from ferl.experiments.config import resolve_config
from ferl.experiments.train import load_run, train

runner = CliRunner()


@pytest.fixture(scope="module")
def floor_run(tmp_path_factory):
    """A digit floor run of scaled FERL that learns the floor (3000 episodes, a few seconds)."""
    out = tmp_path_factory.mktemp("floor") / "run"
    train(resolve_config("gridworld", "scaled-ferl", episodes=3000, seed=0, tau0=0.5, tauk=0.01), out)
    return out


def test_a_learned_floor_is_played_greedily_on_the_shortest_path(floor_run):
    summary = json.loads((floor_run / "run.json").read_text())
    ev = evaluate_run(floor_run, 15, greedy=True)
    assert ev.tau == 0.0
    assert ev.success == summary["success"]
    assert ev.greedy_optimal_fraction == summary["greedy_optimal_fraction"]
    assert ev.success  # this seed learns in 3000 episodes
    np.testing.assert_array_equal(ev.episodes["steps"], 8)  # 1-2-3-6-9-8-7-4-5, the one optimal path
    assert ev.episodes["reached"].all() and ev.mean_steps_to_goal == 8.0


def test_the_default_policy_is_the_final_softmax_and_a_stored_run_is_accepted(floor_run):
    stored = load_run(floor_run)
    ev = evaluate_run(stored, 30, seed=1)
    assert ev.tau == pytest.approx(0.5 / (1 + 0.01 * 3000))
    assert len(ev.episodes["steps"]) == 30 and ev.episodes["steps"].min() >= 8
    assert ev.reached_fraction > 0.5


def test_the_robot_evaluation_has_every_pair(tiny_robot_run):
    run = tiny_robot_run / "runs" / "robot-scaled-ferl-2-0"
    summary = json.loads((run / "run.json").read_text())
    ev = evaluate_run(run, 2)
    assert [p["pair"] for p in ev.pairs] == [f"{s}->{g}" for s in "SNEW" for g in ("SW", "NE")]
    # From the area centres at the final temperature, as the run's own policy_success_fraction.
    assert np.mean([p["from_centre_reached"] for p in ev.pairs]) == summary["policy_success_fraction"]
    assert ev.success == (summary["policy_success_fraction"] == 1.0)
    assert sum(p["episodes"] for p in ev.pairs) == 2
    assert set(ev.episodes["goal"]) <= {"SW", "NE"}


def test_ferl_evaluate(floor_run, tmp_path):
    result = runner.invoke(app, ["evaluate", str(floor_run), "--episodes", "5", "--greedy"])
    assert result.exit_code == 0, result.output
    assert "greedy (argmax Q)" in result.output and "success" in result.output
    for args, needle in [
        ([str(tmp_path / "none")], "no such run directory"),
        ([str(tmp_path)], "not a finished run"),
        ([str(floor_run), "--episodes", "-1"], "episodes"),
    ]:
        result = runner.invoke(app, ["evaluate", *args])
        assert result.exit_code == 2 and needle in result.output, result.output
        assert "Traceback" not in result.output
    with pytest.raises(ValueError, match="episodes"):
        evaluate_run(floor_run, -1)
