"""The digit floor gridworld (paper section 2.4, Figure 2) against a table written from the paper's text.

Layout (section 2.4 and the optimal path 1-2-3-6-9-8-7-4-5 by S, S, E, E, N, N, W, S): digits 1, 2, 3 down
the west column, 4, 5, 6 down the middle, 7, 8, 9 down the east column; a wall between 1 and 4. Actions
0 = N, 1 = E, 2 = S, 3 = W. A move into a wall leaves the agent in place with reward 0; entering 5 ends the
episode, with +1 from 4 and -0.01 from 2, 6 and 8. Episodes are truncated after 1000 steps.
"""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import ferl  # noqa: F401  (registers ferl/DigitFloor-v0)
from ferl.data.mnist import binarize
from ferl.envs.digit_floor import DigitFloorEnv, build_floor_tables

N, E, S, W = 0, 1, 2, 3

# (digit, action) -> (next digit, reward, terminated), for the eight non-goal digits, from the paper.
EXPECTED = {
    1: {N: (1, 0.0, False), E: (1, 0.0, False), S: (2, 0.0, False), W: (1, 0.0, False)},
    2: {N: (1, 0.0, False), E: (5, -0.01, True), S: (3, 0.0, False), W: (2, 0.0, False)},
    3: {N: (2, 0.0, False), E: (6, 0.0, False), S: (3, 0.0, False), W: (3, 0.0, False)},
    4: {N: (4, 0.0, False), E: (7, 0.0, False), S: (5, 1.0, True), W: (4, 0.0, False)},
    6: {N: (5, -0.01, True), E: (9, 0.0, False), S: (6, 0.0, False), W: (3, 0.0, False)},
    7: {N: (7, 0.0, False), E: (7, 0.0, False), S: (8, 0.0, False), W: (4, 0.0, False)},
    8: {N: (7, 0.0, False), E: (8, 0.0, False), S: (9, 0.0, False), W: (5, -0.01, True)},
    9: {N: (8, 0.0, False), E: (9, 0.0, False), S: (9, 0.0, False), W: (6, 0.0, False)},
}
OPTIMAL_PATH = [S, S, E, E, N, N, W, S]


@pytest.fixture(scope="module")
def env():
    e = gym.make("ferl/DigitFloor-v0")
    e.reset(seed=0)
    return e


def test_expected_table_is_complete():
    assert sorted(EXPECTED) == [1, 2, 3, 4, 6, 7, 8, 9]
    assert all(sorted(row) == [N, E, S, W] for row in EXPECTED.values())


@pytest.mark.parametrize("digit", sorted(EXPECTED))
@pytest.mark.parametrize("action", [N, E, S, W])
def test_step_from_every_state(env, digit, action):
    base = env.unwrapped
    base.reset(seed=3)
    base.state = digit - 1
    obs, reward, terminated, truncated, info = base.step(action)
    target, exp_reward, exp_terminal = EXPECTED[digit][action]
    assert info["digit"] == target
    assert base.state == target - 1
    assert reward == exp_reward
    assert isinstance(reward, float)
    assert terminated is exp_terminal
    assert truncated is False
    np.testing.assert_array_equal(obs, base.images[target - 1, base.choice[target - 1]])


def test_build_floor_tables_matches_paper():
    next_state, reward, terminal = build_floor_tables()
    assert next_state.shape == reward.shape == terminal.shape == (9, 4)
    for digit, row in EXPECTED.items():
        for action, (target, r, t) in row.items():
            assert next_state[digit - 1, action] == target - 1, (digit, action)
            assert reward[digit - 1, action] == r, (digit, action)
            assert bool(terminal[digit - 1, action]) is t, (digit, action)
    _, reward2, _ = build_floor_tables(goal_reward=2.0, premature_reward=-0.5)
    assert reward2[4 - 1, S] == 2.0 and reward2[2 - 1, E] == -0.5 and reward2[6 - 1, N] == -0.5


def test_custom_rewards_in_env():
    e = DigitFloorEnv(goal_reward=3.0, premature_reward=-1.0)
    e.reset(seed=0)
    e.state = 4 - 1
    assert e.step(S)[1] == 3.0
    e.reset()
    e.state = 8 - 1
    assert e.step(W)[1] == -1.0


def test_optimal_path():
    e = gym.make("ferl/DigitFloor-v0")
    obs, info = e.reset(seed=1)
    assert info["digit"] == 1
    digits, rewards, terms = [], [], []
    for action in OPTIMAL_PATH:
        obs, r, terminated, truncated, info = e.step(action)
        digits.append(info["digit"])
        rewards.append(r)
        terms.append(terminated)
        assert not truncated
    assert digits == [2, 3, 6, 9, 8, 7, 4, 5]
    assert rewards == [0.0] * 7 + [1.0]
    assert terms == [False] * 7 + [True]


def test_truncation_at_exactly_1000_steps():
    e = gym.make("ferl/DigitFloor-v0")
    e.reset(seed=0)
    for t in range(1, 1001):
        _, r, terminated, truncated, info = e.step(N)  # into the outer wall: stays on 1
        assert info["digit"] == 1 and r == 0.0 and not terminated
        assert truncated is (t == 1000), t


def test_observation_is_the_binarised_pool_image(env):
    obs, info = env.reset(seed=5)
    base = env.unwrapped
    assert obs.dtype == np.int8 and obs.shape == (784,)
    assert env.observation_space.contains(obs)
    assert set(np.unique(obs)) <= {0, 1}
    np.testing.assert_array_equal(obs, base.images[0, base.choice[0]])
    assert info["digit"] == 1 and info["image"] == base.choice[0]
    # every image has "about 104" pixels on
    counts = base.images.reshape(-1, 784).sum(axis=1)
    assert 80 <= counts.mean() <= 130
    assert counts.min() >= 20 and counts.max() <= 300


@pytest.mark.parametrize("seed", [0, 7])
def test_images_come_from_the_pool_for_their_digit(seed):
    e = DigitFloorEnv()
    e.reset(seed=seed)
    assert e.images.shape == (9, 20, 784)
    assert e.images.dtype == np.uint8
    assert len(e.pool.images) == 1000
    for digit in range(1, 10):
        pool = binarize(e.pool.for_digit(digit)).reshape(-1, 784)
        imgs = e.images[digit - 1]
        assert len(np.unique(imgs, axis=0)) == 20  # 20 different images per digit
        for img in imgs:
            assert np.any(np.all(pool == img, axis=1)), f"an image of digit {digit} is not in its pool"
        # and not the pool image of any other digit
        others = binarize(e.pool.images[e.pool.labels != digit]).reshape(-1, 784)
        for img in imgs[:5]:
            assert not np.any(np.all(others == img, axis=1))


def test_images_redrawn_only_on_seeded_reset():
    e = DigitFloorEnv()
    e.reset(seed=0)
    first = e.images.copy()
    for _ in range(3):
        e.reset()
        np.testing.assert_array_equal(e.images, first)
    e.reset(seed=1)
    assert not np.array_equal(e.images, first)
    e.reset(seed=0)
    np.testing.assert_array_equal(e.images, first)


def test_episode_images_fixed_within_an_episode_and_change_across_resets():
    e = DigitFloorEnv()
    rng = np.random.default_rng(0)
    choices = []
    for episode in range(8):
        obs, info = e.reset(seed=0 if episode == 0 else None)
        choice = e.choice.copy()
        choices.append(choice)
        seen = {1: obs.copy()}
        for _ in range(60):
            obs, _, terminated, _, info = e.step(int(rng.integers(0, 4)))
            d = info["digit"]
            assert info["image"] == choice[d - 1]
            if d in seen:
                np.testing.assert_array_equal(obs, seen[d])
            seen[d] = obs.copy()
            if terminated:
                break
        np.testing.assert_array_equal(e.choice, choice)
    assert len({tuple(c) for c in choices}) > 1
    assert all(np.all((c >= 0) & (c < 20)) for c in choices)


def test_same_seed_same_observations():
    def trajectory(seed):
        e = gym.make("ferl/DigitFloor-v0")
        rng = np.random.default_rng(99)
        out = [e.reset(seed=seed)[0]]
        for _ in range(3):
            for _ in range(30):
                obs, _, terminated, _, _ = e.step(int(rng.integers(0, 4)))
                out.append(obs)
                if terminated:
                    break
            out.append(e.reset()[0])
        return np.array(out)

    a, b, c = trajectory(4), trajectory(4), trajectory(5)
    np.testing.assert_array_equal(a, b)
    assert a.shape != c.shape or not np.array_equal(a, c)


@pytest.mark.parametrize("render_mode", [None, "ansi", "rgb_array"])
def test_check_env_without_warnings(render_mode):
    e = gym.make("ferl/DigitFloor-v0", render_mode=render_mode).unwrapped
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(e)


def test_spaces_and_registration():
    e = gym.make("ferl/DigitFloor-v0")
    assert e.spec.max_episode_steps == 1000
    assert isinstance(e.action_space, gym.spaces.Discrete) and e.action_space.n == 4
    assert isinstance(e.observation_space, gym.spaces.MultiBinary) and e.observation_space.n == 784


def test_render_ansi():
    e = DigitFloorEnv(render_mode="ansi")
    e.reset(seed=0)
    text = e.render()
    assert isinstance(text, str)
    lines = text.strip("\n").split("\n")
    assert len(lines) == 3
    for row, digits in enumerate(("147", "258", "369")):
        found = [ch for ch in lines[row] if ch.isdigit()]
        assert "".join(found) == digits
    assert "[1]" in text and "|" in lines[0]  # the agent on 1; the wall between 1 and 4
    e.step(S)
    assert "[2]" in e.render() and "[1]" not in e.render()


def test_render_rgb_array():
    e = DigitFloorEnv(render_mode="rgb_array")
    e.reset(seed=0)
    frame = e.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    assert frame.shape[0] >= 84 and frame.shape[1] >= 84
    e.step(S)
    assert not np.array_equal(frame, e.render())  # the agent's frame moved


def test_render_none():
    e = DigitFloorEnv()
    e.reset(seed=0)
    assert e.render() is None


@pytest.mark.parametrize("action", [4, -1, "x", 1.5, None])
def test_bad_action(action):
    e = DigitFloorEnv()
    e.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        e.step(action)


def test_numpy_action_accepted():
    e = DigitFloorEnv()
    e.reset(seed=0)
    assert e.step(np.int64(S))[4]["digit"] == 2


def test_step_before_reset():
    with pytest.raises(RuntimeError, match="reset"):
        DigitFloorEnv().step(0)


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"images_per_state": 0}, "images_per_state"),
        ({"images_per_state": -2}, "images_per_state"),
        ({"images_per_state": 2.0}, "images_per_state"),
        ({"images_per_state": True}, "images_per_state"),
        ({"render_mode": "human"}, "render_mode"),
        ({"goal_reward": float("nan")}, "goal_reward"),
        ({"premature_reward": "x"}, "premature_reward"),
    ],
)
def test_bad_kwargs(kwargs, name):
    with pytest.raises(ValueError, match=name):
        DigitFloorEnv(**kwargs)


def test_too_many_images_per_state():
    e = DigitFloorEnv(images_per_state=5000)
    with pytest.raises(ValueError, match="images_per_state"):
        e.reset(seed=0)


def test_fewer_images_per_state():
    e = DigitFloorEnv(images_per_state=3)
    e.reset(seed=0)
    assert e.images.shape == (9, 3, 784)
    for _ in range(10):
        e.reset()
        assert np.all(e.choice < 3)
