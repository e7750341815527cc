"""A chain of ``length`` states; the agent starts at the left end and is rewarded at the right end.

Description
    A toy task for ferl's tests: the shortest task that needs learning (a random walk reaches the goal in
    about ``length**2`` steps, the learned policy in ``length - 1``).
Action Space
    ``Discrete(2)``: 0 moves left (or stays at the left end), 1 moves right.
Observation Space
    ``MultiBinary(length)``: the one-hot code of the current state.
Rewards
    1 on entering the right end, 0 otherwise.
Starting State
    The left end, state 0.
Episode End
    Termination on reaching the right end; truncation by the ``TimeLimit`` of the task's step cap.
Arguments
    ``length`` (default 6): the number of states.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from ferl.compiled import kernel


def observation_size(length: int = 6) -> int:
    """N_s: one binary input per state."""
    return int(length)


@kernel
def chain_step(length, state, action):
    """``(next state, reward, terminated)``: the dynamics, of ``ChainEnv.step`` and of the compiled loop."""
    state = max(0, state - 1) if action == 0 else state + 1
    terminated = state == length - 1
    return state, 1.0 if terminated else 0.0, terminated


class ChainEnv(gym.Env):
    metadata = {"render_modes": []}

    def __init__(self, render_mode: str | None = None, length: int = 6) -> None:
        if isinstance(length, bool) or not isinstance(length, int) or length < 2:
            raise ValueError(f"length must be an integer >= 2, got {length!r}")
        self.length = length
        self.observation_space = spaces.MultiBinary(length)
        self.action_space = spaces.Discrete(2)
        self.state = 0

    def _obs(self):
        obs = np.zeros(self.length, dtype=np.int8)
        obs[self.state] = 1
        return obs

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.state = 0
        return self._obs(), {}

    def step(self, action):
        if not self.action_space.contains(action):
            raise ValueError(f"action must be in {self.action_space}, got {action!r}")
        self.state, reward, terminated = chain_step(self.length, self.state, int(action))
        return self._obs(), float(reward), bool(terminated), False, {}
