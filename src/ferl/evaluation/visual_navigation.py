"""The robot task's evaluation (section 3.2): did the run learn every (starting area, goal) pair?

The task's evaluation module (``ferl.evaluation.generic`` lists its functions); the study setting is the
number of goals G.

**Learning.** The paper counts a run as failed when the robot "failed to learn to navigate to the goal
for at least one starting area and one goal area". ferl looks at the final ``window`` episodes of
learning (default: the last 10%, at least 100) and calls a (starting area, goal) pair failed when more
than half of its episodes there ran into the time limit without reaching the goal. A run has learned
when no pair failed.
"""

from __future__ import annotations

import numpy as np

from ferl.envs.robot_world import CORNERS, START_AREAS, RobotWorldConfig, start_area_of
from ferl.evaluation.policy import Evaluation, RunEvaluation, play
from ferl.evaluation.robot_paths import (
    FACING_WALL,
    policy_success,
    policy_trajectory,
    start_area_centre,
    trajectory_table,
)

#: The names of the engine's integer codes of a goal corner and a start area.
NAMES = {"goal": CORNERS, "start_area": START_AREAS}


def as_names(column, values):
    """A record column of goals or start areas as names, from names or from the engine's integer codes."""
    values = np.asarray(values)
    if values.dtype.kind in "iuf":  # integer codes (float: an empty array)
        return np.asarray(NAMES[column], dtype=object)[values.astype(np.int64)]
    return values.astype(object)


def final_window(n_episodes, fraction=0.1, minimum=100):
    """Number of final episodes the criterion looks at."""
    return int(min(n_episodes, max(minimum, round(fraction * n_episodes))))


def failed_pairs(records, *, fraction=0.1, minimum=100):
    """The (starting area, goal) pairs, as names like ``"S->NE"``, that the run failed to learn.

    ``records``: per-episode ``reward``, ``start_area`` and ``goal``, the last two as names (a run's
    ``episodes.parquet``) or as the engine's integer codes (``ferl.engine.run``, older files)."""
    n = len(records["reward"])
    if n == 0:
        return []
    last = slice(n - final_window(n, fraction, minimum), n)
    reached = np.asarray(records["reward"])[last] > 0
    start = as_names("start_area", np.asarray(records["start_area"])[last])
    goal = as_names("goal", np.asarray(records["goal"])[last])
    failed = []
    for s in START_AREAS:
        for g in CORNERS:
            mask = (start == s) & (goal == g)
            if mask.any() and reached[mask].mean() < 0.5:
                failed.append(f"{s}->{g}")
    return failed


def evaluate_learning(approximator, env, agent, records, diverged) -> Evaluation:
    """:func:`failed_pairs` of the learning episodes (``["diverged"]`` for a diverged run) and ``success``
    (none failed); then, at the end-of-learning temperature ``evaluation_tau``, the paths from the start
    areas (``evaluation``, the trajectories) and ``policy_success_fraction``
    (``ferl.evaluation.robot_paths``; 0 for a diverged run)."""
    summary = {"failed_pairs": ["diverged"] if diverged else failed_pairs(records)}
    summary["success"] = not summary["failed_pairs"]
    if diverged:
        summary["policy_success_fraction"] = 0.0
        return Evaluation(summary)
    tau = agent.temperature()  # the end-of-learning policy (see ferl.evaluation.robot_paths)
    trajectories, reached = trajectory_table(approximator, env, tau=tau)
    summary["evaluation_tau"] = tau
    summary["evaluation"] = reached
    summary["policy_success_fraction"] = policy_success(approximator, env, tau=tau)
    return Evaluation(summary, trajectories)


def _start_and_goal(env, info):
    x, y = env.unwrapped.pose[:2]
    return {"start_area": START_AREAS[start_area_of(env.unwrapped.world, x, y)], "goal": info["goal"]}


def evaluate_policy(approximator, env, task, tau, episodes, seed) -> RunEvaluation:
    """``episodes`` played from ``env`` reset with ``seed`` (starts, goals, wheel noise), and for every
    (start area, goal) pair the episode from the area's centre (:func:`pair_rows`): success is every pair
    reached from its centre."""
    env.reset(seed=seed)
    played = play(approximator, env, episodes, tau=tau, seed=seed, describe=_start_and_goal)
    for key in ("start_area", "goal"):
        played.setdefault(key, np.array([]))
    pairs = pair_rows(approximator, env, played, tau, seed)
    success = all(p["from_centre_reached"] for p in pairs)
    return RunEvaluation(task, tau, played, success, pairs=pairs)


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


def evaluation_rows(evaluation) -> list[tuple[str, str]]:
    solved = sum(p["from_centre_reached"] for p in evaluation.pairs)
    return [
        ("success (every pair reached from its area centre)", str(evaluation.success)),
        ("pairs reached from the area centres", f"{solved} of {len(evaluation.pairs)}"),
    ]


def setting(config: dict) -> tuple:
    """The number of goals, ``(n_goals,)`` (the environment's default when the run did not record it)."""
    default = RobotWorldConfig.n_goals
    return (int(config.get("env_kwargs", {}).get("n_goals", default)),)


def setting_label(value: tuple) -> str:
    return f"{value[0]} goal{'s' if value[0] != 1 else ''}"


def setting_order(value: tuple) -> tuple:
    return value
