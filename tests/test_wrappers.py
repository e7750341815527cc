"""``ferl.wrappers``: binary codings of a user's observations, and the warning about inputs outside [0, 1]."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest

from ferl.agents import SarsaLambda
from ferl.approximators import FreeEnergyQ
from ferl.wrappers import BinnedObservation, OneHotObservation

CARTPOLE_BOUNDS = {"low": [-2.4, -3.0, -0.21, -3.5], "high": [2.4, 3.0, 0.21, 3.5]}


def agent_for(env):
    q = FreeEnergyQ(env.observation_space.shape[0], int(env.action_space.n), 4, seed=0)
    return SarsaLambda(q, alpha=0.01, gamma=0.9, lam=0.5, tau0=1.0, tauk=0.0, seed=0)


def test_one_hot_observation():
    env = OneHotObservation(gym.make("FrozenLake-v1"))
    assert env.observation_space.shape == (16,)
    obs, _ = env.reset(seed=0)
    np.testing.assert_array_equal(obs, np.eye(16)[0])
    obs, *_ = env.step(2)
    assert obs.sum() == 1.0 and obs[env.unwrapped.s] == 1.0
    with pytest.raises(ValueError, match="Discrete"):
        OneHotObservation(gym.make("CartPole-v1"))


def test_binned_observation_sets_one_bin_per_dimension():
    env = BinnedObservation(gym.make("CartPole-v1"), 4, **CARTPOLE_BOUNDS)
    assert env.observation_space.shape == (16,)
    # x = 0 is the third of four bins of [-2.4, 2.4]; 10 is past the last bin of [-3, 3]; -0.3 before the
    # first of [-0.21, 0.21]; -1.0 in the second of [-3.5, 3.5] (edges -1.75, 0).
    out = env.observation(np.array([0.0, 10.0, -0.3, -1.0]))
    np.testing.assert_array_equal(np.flatnonzero(out), [2, 4 + 3, 8 + 0, 12 + 1])
    obs, _ = env.reset(seed=0)
    np.testing.assert_array_equal(obs.reshape(4, 4).sum(axis=1), 1.0)


@pytest.mark.parametrize(
    ("kwargs", "needle"),
    [({"bins": 1}, "bins"), ({"bins": 3}, "low and high"), ({"bins": 3, "low": 1.0, "high": 0.0}, "high")],
)
def test_binned_observation_refuses_bad_arguments(kwargs, needle):
    with pytest.raises(ValueError, match=needle):
        BinnedObservation(gym.make("CartPole-v1"), **kwargs)
    with pytest.raises(ValueError, match="Box"):
        BinnedObservation(gym.make("FrozenLake-v1"), 3)


def test_learn_warns_about_inputs_outside_the_unit_interval():
    env = gym.make("CartPole-v1")
    with pytest.warns(UserWarning, match=r"outside \[0, 1\].*BinnedObservation"):
        agent_for(env).learn(env, 1, seed=0)
    binned = BinnedObservation(gym.make("CartPole-v1"), 4, **CARTPOLE_BOUNDS)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        agent_for(binned).learn(binned, 2, seed=0)


def test_a_discrete_observation_is_refused_with_the_wrapper_to_use():
    env = gym.make("FrozenLake-v1")
    q = FreeEnergyQ(16, 4, 4, seed=0)
    agent = SarsaLambda(q, alpha=0.01, gamma=0.9, lam=0.5, tau0=1.0, tauk=0.0, seed=0)
    with pytest.raises(ValueError, match="OneHotObservation"):
        agent.learn(env, 1)
