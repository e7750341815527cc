"""Shared fixtures: a tiny random MDP Gymnasium environment and an action-recording wrapper.

The toy MDP has flat observations (binary, or real-valued in [0, 1]), a ``Discrete`` action space, optional
terminal states and a little stochasticity drawn from the environment's own ``np_random`` (so the
environment seed matters). It lets the learner be checked on a problem small enough for a dense oracle.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces


class ToyMDP(gym.Env):
    """A random finite MDP with fixed (``mdp_seed``) tables and an observation vector per state."""

    metadata = {"render_modes": []}

    def __init__(
        self,
        n_states=6,
        n_obs=12,
        n_actions=3,
        terminal=(5,),
        real_valued=False,
        slip=0.2,
        mdp_seed=0,
    ):
        r = np.random.default_rng(mdp_seed)
        if real_valued:
            obs = r.uniform(0.0, 1.0, (n_states, n_obs))
            obs[r.random((n_states, n_obs)) < 0.4] = 0.0  # sparse, as the learner's kernels expect
            self.observation_space = spaces.Box(0.0, 1.0, (n_obs,), dtype=np.float64)
        else:
            obs = (r.random((n_states, n_obs)) < 0.4).astype(np.int8)
            self.observation_space = spaces.MultiBinary(n_obs)
        # every state has at least one active input
        obs[:, 0] = np.maximum(obs[:, 0], 0.5) if real_valued else 1
        self.obs_table = obs
        self.next_state = r.integers(0, n_states, (n_states, n_actions))
        self.reward_table = np.round(r.normal(0.0, 1.0, (n_states, n_actions)), 3)
        self.terminal = np.zeros(n_states, dtype=bool)
        self.terminal[list(terminal)] = True
        self.slip = slip
        self.n_states = n_states
        self.action_space = spaces.Discrete(n_actions)
        self.state = 0

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        starts = np.flatnonzero(~self.terminal)
        self.state = int(starts[self.np_random.integers(0, starts.size)])
        return self.obs_table[self.state].copy(), {}

    def step(self, action):
        action = int(action)
        reward = float(self.reward_table[self.state, action])
        if self.np_random.random() < self.slip:
            self.state = int(self.np_random.integers(0, self.n_states))
        else:
            self.state = int(self.next_state[self.state, action])
        return self.obs_table[self.state].copy(), reward, bool(self.terminal[self.state]), False, {}


class ActionRecorder(gym.Wrapper):
    """Records the actions passed to ``step``, one list per episode (a new list at each reset)."""

    def __init__(self, env):
        super().__init__(env)
        self.episodes: list[list[int]] = []

    def reset(self, **kwargs):
        self.episodes.append([])
        return self.env.reset(**kwargs)

    def step(self, action):
        self.episodes[-1].append(int(action))
        return self.env.step(action)


@pytest.fixture
def make_toy_env():
    """Factory: ``make_toy_env(max_steps=60, record=False, **ToyMDP kwargs)``, wrapped in a TimeLimit."""

    def make(max_steps=60, record=False, **kwargs):
        env = gym.wrappers.TimeLimit(ToyMDP(**kwargs), max_episode_steps=max_steps)
        return ActionRecorder(env) if record else env

    return make


@pytest.fixture
def recorder():
    """The :class:`ActionRecorder` wrapper class, for wrapping any environment."""
    return ActionRecorder


@pytest.fixture
def row_traces(monkeypatch):
    """The digit floor's compiled loop with the row traces of ``ferl.agents.traces`` instead of its default
    per-state traces (``ferl.agents.image_traces``): for tests that compare it with ``SarsaLambda.learn``
    bit for bit, which holds only for the same order of additions. ``tests/agents/test_image_traces.py``
    checks the per-state traces against the row traces."""
    from ferl.engine import runner

    monkeypatch.setattr(runner, "IMAGE_TRACES", False)
