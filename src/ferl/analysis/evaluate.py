"""Look at a learned run: its policy played without learning, and the paper's success criterion for it.

:func:`evaluate_run` reads a run directory (``ferl.experiments.train.load_run``) and plays ``episodes``
episodes with the learned action values and no learning, either greedily (argmax_a Q(s, a), ties to the
lowest action) or with the softmax of eq. 13 at the temperature learning ended with (eq. 14 at the last
episode), the policy the run's own evaluation and Figure 8 use. Besides the played episodes it gives:

- digit floor: section 3.1's criterion, whether the greedy action is optimal for all 20 images of all 8
  non-goal states (``ferl.analysis.digit_floor.evaluate_greedy``, greedy by definition);
- robot: for every (starting area, goal) pair, the episode from the centre of the area facing the outer
  wall (``ferl.analysis.robot_trajectories``: reached, steps), and the played episodes of that pair
  (the paper's run fails when some pair is not learned, section 3.2): :func:`pair_rows`.

Which of the two a run gets is its task's (``ferl.tasks.Task.evaluate_policy``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ferl import tasks
from ferl.agents.sarsa import softmax_sample, temperature
from ferl.analysis.robot_trajectories import FACING_WALL, policy_trajectory, start_area_centre
from ferl.envs.robot_world import CORNERS, START_AREAS, start_area_of


@dataclass
class RunEvaluation:
    """What :func:`evaluate_run` found; ``tau`` 0 means the greedy policy."""

    task: str
    tau: float
    episodes: dict  # per played episode: reward, steps, reached (robot: start_area, goal, as names)
    success: bool  # digit floor: section 3.1's criterion; robot: every pair reached from its area centre
    greedy_optimal_fraction: float | None = None  # digit floor
    pairs: list = field(default_factory=list)  # robot: one dict per (start area, goal) pair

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


def play(approximator, env, n_episodes, *, tau=0.0, seed=None):
    """Play ``n_episodes`` episodes of ``env`` without learning; ``seed`` seeds the softmax draws.

    The environment is reset without a seed: its episodes go on from its own random stream (on the digit
    floor a seeded reset would draw other image sets than those of the run).

    Returns arrays ``reward``, ``steps``, ``reached`` (the episode ended with a positive reward: the goal, or
    on the digit floor the goal entered from 4), and on the robot task ``start_area`` and ``goal`` names.
    """
    act = policy(approximator, tau, np.random.default_rng(seed))
    robot = hasattr(env.unwrapped, "world")
    out = {"reward": [], "steps": [], "reached": [], "start_area": [], "goal": []}
    for _ in range(n_episodes):
        obs, info = env.reset()
        if robot:
            x, y = env.unwrapped.pose[:2]
            out["start_area"].append(START_AREAS[start_area_of(env.unwrapped.world, x, y)])
            out["goal"].append(info["goal"])
        total, steps, reward, terminated, truncated = 0.0, 0, 0.0, False, False
        while not (terminated or truncated):
            obs, reward, terminated, truncated, _ = env.step(act(obs))
            total += float(reward)
            steps += 1
        out["reward"].append(total)
        out["steps"].append(steps)
        out["reached"].append(bool(terminated and reward > 0))
    keys = ("reward", "steps", "reached", "start_area", "goal") if robot else ("reward", "steps", "reached")
    return {k: np.array(out[k], dtype=bool if k == "reached" else None) for k in keys}


def pair_rows(approximator, env, played, tau, seed):
    """Per (start area, goal) pair of a robot ``env``: whether the episode from the area's centre facing its
    outer wall reaches the goal and in how many steps, and how the ``played`` episodes of that pair did."""
    world = env.unwrapped.world
    rows = []
    for area in START_AREAS:
        x, y = start_area_centre(world, area)
        for g in world.goal_set:
            goal = CORNERS[g]
            path = policy_trajectory(approximator, env, (x, y, FACING_WALL[area]), goal, tau=tau, seed=seed)
            mask = (played["start_area"] == area) & (played["goal"] == goal)
            reached = played["reached"][mask]
            steps = played["steps"][mask][reached]
            rows.append(
                {
                    "pair": f"{area}->{goal}",
                    "from_centre_reached": bool(path["reached"]),
                    "from_centre_steps": int(path["x"].size - 1),
                    "episodes": int(mask.sum()),
                    "reached": int(reached.sum()),
                    "mean_steps_reached": float(steps.mean()) if steps.size else None,
                }
            )
    return rows


def evaluate_run(run, episodes=100, *, greedy=False, seed=0):
    """Evaluate a finished run: ``run`` is a run directory or what ``load_run`` returned.

    ``greedy`` plays argmax_a Q(s, a); otherwise the softmax at the run's final temperature.
    """
    from ferl.experiments.train import load_run

    if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 0:
        raise ValueError(f"episodes must be an integer >= 0, got {episodes!r}")
    stored = load_run(run) if not hasattr(run, "approximator") else run
    config, approximator, env = stored.config, stored.approximator, stored.env
    tau = 0.0 if greedy else temperature(config.tau0, config.tauk, stored.summary["episodes_done"])
    return tasks.task(config.task).evaluate_policy(approximator, env, tau, episodes, seed)
