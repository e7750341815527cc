"""The compiled robot loop against the Gymnasium path, and a short learning run of the robot task."""

import gymnasium as gym
import numpy as np
import pytest

import ferl  # noqa: F401  (registers the environments)
from ferl.agents import SarsaLambda
from ferl.approximators import FreeEnergyQ, NeuralNetQ
from ferl.engine import run
from ferl.evaluation.visual_navigation import failed_pairs
from ferl.experiments.config import resolve_config
from ferl.experiments.train import train


def make_agent(kind, n_goals, seed=0, traces="accumulating"):
    n_inputs = 738 * (5 + n_goals) + 3
    if kind == "nnrl":
        model = NeuralNetQ(n_inputs, 5, 20, seed=seed)
        alpha = 0.001
    else:
        model = FreeEnergyQ(n_inputs, 5, 20, scale="sqrt_inputs" if kind == "scaled" else 1.0, seed=seed)
        alpha = 0.01 * model.scale if kind == "scaled" else 0.001
    return SarsaLambda(model, alpha=alpha, gamma=0.98, lam=0.8, tau0=0.5, tauk=0.01, seed=seed, traces=traces)


@pytest.mark.parametrize(
    ("kind", "n_goals", "traces"),
    [("scaled", 1, "accumulating"), ("plain", 4, "accumulating"), ("nnrl", 2, "accumulating"),
     ("scaled", 1, "replacing")],
)  # fmt: skip
def test_engine_matches_the_gymnasium_loop(kind, n_goals, traces):
    """Same seeds: the compiled loop and SarsaLambda.learn on the Gymnasium env give the same episodes
    (replacing traces too, with the robot's real-valued proximity inputs)."""
    fast, slow = make_agent(kind, n_goals, traces=traces), make_agent(kind, n_goals, traces=traces)
    env_fast = gym.make("ferl/VisualNavigation-v0", n_goals=n_goals, max_episode_steps=300)
    env_slow = gym.make("ferl/VisualNavigation-v0", n_goals=n_goals, max_episode_steps=300)
    records = run(fast, env_fast, 4, seed=7, chunk=3)
    reference = slow.learn(env_slow, 4, seed=7)
    np.testing.assert_array_equal(records["steps"], [r["steps"] for r in reference])
    np.testing.assert_array_equal(records["reward"], [r["reward"] for r in reference])
    for name, value in fast.approximator.params.items():
        np.testing.assert_array_equal(value, slow.approximator.params[name], err_msg=name)
    np.testing.assert_array_equal(env_fast.unwrapped.pose, env_slow.unwrapped.pose)


def test_engine_records_goal_and_start_area():
    agent = make_agent("scaled", 4)
    env = gym.make("ferl/VisualNavigation-v0", n_goals=4, max_episode_steps=50)
    records = run(agent, env, 40, seed=3)
    assert set(records["goal"]) <= {0, 1, 2, 3} and len(set(records["goal"])) > 1
    assert set(records["start_area"]) <= {0, 1, 2, 3} and len(set(records["start_area"])) > 1
    assert np.all(records["steps"] <= 50)


def test_failed_pairs_reads_the_final_episodes():
    n = 200
    records = {
        "reward": np.ones(n),
        "start_area": np.zeros(n, dtype=int),  # all from S
        "goal": np.tile([0, 2], n // 2),  # SW and NE alternating
    }
    assert failed_pairs(records) == []
    records["reward"][-100:][records["goal"][-100:] == 2] = 0.0  # NE never reached at the end
    assert failed_pairs(records) == ["S->NE"]


def test_scaled_ferl_learns_one_goal():
    """Section 3.2 with one goal: after 400 episodes scaled FERL reaches the goal in >= 80% of the last 100
    episodes on each of these seeds (seen: 95% and more), and no starting area is left unsolved."""
    for seed in (0, 1):
        config = resolve_config("robot", "scaled-ferl", episodes=400, seed=seed, env_kwargs={"n_goals": 1})
        result = train(config)
        assert result.summary["final_mean_reward"] >= 0.8, (seed, result.summary["final_mean_reward"])
        assert result.summary["success"], result.summary["failed_pairs"]
