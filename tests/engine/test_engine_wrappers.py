"""``ferl.engine.run`` and ``SarsaLambda.learn`` honour the wrappers around a paper task.

The compiled loop runs below the wrappers, so it may run only when all of them are neutral (what ``gym.make``
adds), with the shortest ``TimeLimit`` as its step limit; any other wrapper sends ``run`` to the Python loop,
which steps through it. The Python loop reads the robot task's sparse observation past the wrappers only when
none of them can change observations.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.wrappers import RecordEpisodeStatistics, TimeLimit, TransformObservation, TransformReward

import ferl  # noqa: F401  (registers the tasks)
from ferl.agents.sarsa import SarsaLambda
from ferl.approximators.free_energy import FreeEnergyQ
from ferl.engine import run, uses_compiled_loop
from ferl.wrappers import keeps_observations

pytestmark = pytest.mark.usefixtures("row_traces")  # bit for bit against SarsaLambda.learn

HYPER = {"gamma": 0.96, "lam": 0.8, "tau0": 1.0, "tauk": 0.01}
ROBOT_INPUTS = 738 * 6 + 3  # one goal


def make_agent(n_inputs=784, n_actions=4):
    q = FreeEnergyQ(n_inputs, n_actions, 8, scale="sqrt_inputs", seed=0)
    return SarsaLambda(q, alpha=0.01 * q.scale, seed=1, **HYPER)


def as_arrays(records):
    return {k: np.array([r[k] for r in records]) for k in ("episode", "reward", "steps", "tau")}


def assert_same(out, ref, a, b):
    """The same episodes and bit-identical parameters."""
    for key, values in ref.items():
        np.testing.assert_array_equal(out[key], values, err_msg=key)
    for name, values in b.approximator.params.items():
        np.testing.assert_array_equal(a.approximator.params[name], values, err_msg=name)


def floor(**kwargs):
    return gym.make("ferl/DigitFloor-v0", **kwargs)


def robot(max_steps=40):
    return gym.make("ferl/VisualNavigation-v0", n_goals=1, max_episode_steps=max_steps)


def robot_agent():
    return make_agent(ROBOT_INPUTS, 5)


def run_and_learn(make_env, n):
    """``run`` and ``learn`` on two copies of the same environment, same seeds; both results and agents."""
    a, b = make_agent(), make_agent()
    return run(a, make_env(), n, seed=5), as_arrays(b.learn(make_env(), n, seed=5)), a, b


def test_a_reward_wrapper_is_honoured():
    out, ref, a, b = run_and_learn(lambda: TransformReward(floor(), lambda r: 100 * r), 12)
    assert set(out["reward"]) <= {-1.0, 100.0}  # a goal entered from the wrong side, or from 4 (x 100)
    assert -1.0 in out["reward"]
    assert_same(out, ref, a, b)


def test_episode_statistics_see_every_episode():
    env = RecordEpisodeStatistics(floor())
    run(make_agent(), env, 7, seed=5)
    assert env.episode_count == 7


@pytest.mark.parametrize(
    ("make_env", "limit"),
    [
        (lambda: TimeLimit(floor(), 8), 8),
        (lambda: floor(max_episode_steps=8), 8),
        (lambda: TimeLimit(floor(max_episode_steps=8), 5000), 8),
        (lambda: TimeLimit(floor(), 5000), 1000),
    ],
    ids=["outer-limit", "gym.make-limit", "longer-outer-limit", "registered-limit"],
)
def test_the_compiled_loop_keeps_the_shortest_time_limit(make_env, limit):
    assert uses_compiled_loop(make_env())
    out, ref, a, b = run_and_learn(make_env, 12)
    assert out["steps"].max() <= limit
    if limit == 8:
        assert out["steps"].max() == 8  # exploring episodes run into it
    assert_same(out, ref, a, b)


def test_the_unwrapped_task_runs_without_a_step_limit():
    out, ref, a, b = run_and_learn(lambda: floor().unwrapped, 6)
    assert uses_compiled_loop(floor().unwrapped)
    assert_same(out, ref, a, b)


class Passing(gym.Wrapper):
    """A wrapper that changes nothing, but ferl cannot know that."""


@pytest.mark.parametrize(
    ("wrap", "compiled"),
    [
        (lambda e: e, True),
        (lambda e: TransformReward(e, lambda r: r), False),
        (RecordEpisodeStatistics, False),
        (Passing, False),
        (lambda e: type("MyLimit", (TimeLimit,), {})(e, 10), False),  # a subclass may do more
    ],
)
def test_only_neutral_wrappers_take_the_compiled_loop(wrap, compiled):
    assert uses_compiled_loop(wrap(floor())) is compiled


def test_which_wrappers_keep_observations():
    assert keeps_observations(floor())
    assert keeps_observations(RecordEpisodeStatistics(TransformReward(floor(), lambda r: 2 * r)))
    assert not keeps_observations(TransformObservation(floor(), lambda o: o, floor().observation_space))
    assert not keeps_observations(Passing(floor()))

    class Reward(gym.RewardWrapper):
        def step(self, action):
            return self.env.step(action)

    assert not keeps_observations(Reward(floor()))


def test_an_observation_wrapper_on_the_robot_task_is_what_learn_sees():
    calls = []

    def blank(obs):
        calls.append(1)
        return np.zeros_like(obs)

    env = robot()
    env = TransformObservation(env, blank, env.observation_space)
    agent = robot_agent()
    w0 = agent.approximator.params["W"].copy()
    records = agent.learn(env, 2, seed=0)
    assert len(calls) == 2 + sum(r["steps"] for r in records)
    # All-zero states: no input is ever active, so no input weight can learn.
    np.testing.assert_array_equal(agent.approximator.params["W"], w0)
    assert not np.array_equal(agent.approximator.params["U"], robot_agent().approximator.params["U"])


def test_the_robot_task_behind_statistics_learns_as_in_the_compiled_loop():
    a, b = robot_agent(), robot_agent()
    env = RecordEpisodeStatistics(robot())
    assert not uses_compiled_loop(env) and keeps_observations(env)
    out = run(a, env, 3, seed=4)
    ref = {k: v for k, v in run(b, robot(), 3, seed=4).items() if k in out}
    assert env.episode_count == 3
    assert_same(out, ref, a, b)
