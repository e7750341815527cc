"""A learned policy played without learning: greedy, or the softmax of eq. 13 at a temperature."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from ferl.agents.sarsa import softmax_sample


class Evaluation(NamedTuple):
    """What a task's ``evaluate_learning`` adds to a finished run: its summary's entries (``run.json``)
    and, where the task has them, paths of the greedy policy (the robot's ``trajectories.parquet``)."""

    summary: dict
    trajectories: dict | None = None


@dataclass
class RunEvaluation:
    """What a task's ``evaluate_policy`` found; ``tau`` 0 means the greedy policy."""

    task: str
    tau: float
    episodes: dict  # per played episode: reward, steps, reached (and what the task adds: the robot's pairs)
    success: bool | None  # the task's criterion (None: the task has none)
    greedy_optimal_fraction: float | None = None  # digit floor
    pairs: list = field(default_factory=list)  # robot: one dict per (start area, goal) pair
    n_checked: int | None = None  # digit floor: the images whose greedy action the criterion checked

    @property
    def reached_fraction(self):
        return float(np.mean(self.episodes["reached"])) if len(self.episodes["reached"]) else float("nan")

    @property
    def mean_steps_to_goal(self):
        """Mean steps of the played episodes that reached the goal (nan if none did)."""
        steps = self.episodes["steps"][self.episodes["reached"]]
        return float(steps.mean()) if steps.size else float("nan")


def policy(approximator, tau, rng):
    """``obs -> action``: argmax_a Q(s, a) at ``tau`` 0 (ties to the lowest action), else the softmax of
    eq. 13 at ``tau`` with draws from ``rng``."""
    if tau == 0.0:
        return approximator.greedy_action
    return lambda obs: int(softmax_sample(approximator.values(obs), tau, rng))


def play(
    approximator,
    env,
    n_episodes,
    *,
    tau=0.0,
    seed=None,
    describe: Callable[[object, dict], dict] | None = None,
):
    """Play ``n_episodes`` episodes of ``env`` without learning; ``seed`` seeds the softmax draws.

    The environment is reset without a seed: its episodes go on from its own random stream (on the digit
    floor a seeded reset would draw other image sets than those of the run).

    Returns arrays ``reward``, ``steps`` and ``reached`` (the episode ended with a positive reward), and
    one more array per entry of ``describe(env, info)``, called after each reset (the robot's start area
    and goal).
    """
    act = policy(approximator, tau, np.random.default_rng(seed))
    out: dict[str, list] = {"reward": [], "steps": [], "reached": []}
    for _ in range(n_episodes):
        obs, info = env.reset()
        for key, value in (describe(env, info) if describe else {}).items():
            out.setdefault(key, []).append(value)
        total, steps, reward, terminated, truncated = 0.0, 0, 0.0, False, False
        while not (terminated or truncated):
            obs, reward, terminated, truncated, _ = env.step(act(obs))
            total += float(reward)
            steps += 1
        out["reward"].append(total)
        out["steps"].append(steps)
        out["reached"].append(bool(terminated and reward > 0))
    return {k: np.array(v, dtype=bool if k == "reached" else None) for k, v in out.items()}
