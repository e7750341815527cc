"""``SarsaLambda.learn`` on a user's environment gives, bit for bit, the episodes it gave before its Python
loop was made faster (commit ce8a312): FrozenLake with one-hot observations, both approximators.

The numbers below were printed by the loop of ce8a312 (as_sparse and a dispatched ``sarsa_step`` per step).
300 episodes of softmax exploration diverge at the first differing draw or rounding, so the step counts
alone would catch almost any change; the parameter sums catch the rest.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.wrappers import TransformObservation

from ferl.agents import SarsaLambda
from ferl.approximators import FreeEnergyQ, NeuralNetQ

OLD = {
    "scaled-ferl": {
        "steps_sum": 2373,
        "reward_sum": 1.0,
        "steps_head": "8 2 2 5 4 5 12 6 2 6 9 5 5 6 6 11 7 22 5 25 2 4 9 3 6 12 13 4 7 14",
        "sums": {
            "U": -17.19299994186632,
            "W": -8.756208333452822,
            "b_action": -3.8245707117127967,
            "b_hidden": -8.529586779494135,
            "b_state": -3.8245707117127883,
        },
    },
    "nnrl": {
        "steps_sum": 2200,
        "reward_sum": 4.0,
        "steps_head": "8 4 19 21 4 12 2 3 14 2 7 2 7 13 4 4 5 12 2 5 5 8 2 6 14 8 10 12 6 6",
        "sums": {"V": -3.7156936887533027, "W": -0.733951386812336},
    },
}


def one_hot_frozen_lake():
    env = gym.make("FrozenLake-v1")
    eye = np.eye(16)
    return TransformObservation(env, lambda s: eye[s], gym.spaces.Box(0.0, 1.0, (16,)))


@pytest.mark.parametrize("method", sorted(OLD))
def test_learn_gives_the_episodes_of_the_old_loop(method):
    if method == "nnrl":
        q, alpha = NeuralNetQ(16, 4, n_hidden=8, seed=1), 0.05
    else:
        q = FreeEnergyQ(16, 4, n_hidden=8, scale="sqrt_inputs", seed=1)
        alpha = 0.05 * q.scale
    agent = SarsaLambda(q, alpha=alpha, gamma=0.96, lam=0.8, tau0=0.5, tauk=0.01, seed=2)
    records = agent.learn(one_hot_frozen_lake(), 300, seed=3)
    old = OLD[method]
    steps = [r["steps"] for r in records]
    assert steps[:30] == [int(n) for n in old["steps_head"].split()]
    assert sum(steps) == old["steps_sum"]
    assert sum(r["reward"] for r in records) == old["reward_sum"]
    assert {k: float(np.sum(v)) for k, v in q.params.items()} == pytest.approx(old["sums"], rel=1e-13, abs=0)
