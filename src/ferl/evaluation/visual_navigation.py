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


def summary_rows(summary: dict) -> list[tuple[str, str]]:
    """Section 3.2's criterion of a finished run (:func:`evaluate_learning`), for ``ferl train``'s table."""
    return [
        ("success (every start area and goal learned)", str(summary["success"])),
        ("unlearned start->goal pairs", ", ".join(summary["failed_pairs"]) or "none"),
        ("final policy solves, from area centres", f"{summary['policy_success_fraction']:.2f}"),
    ]


def episode_start(case=None, start=None, goal=None):
    """``(start area or None, goal corner or None)`` of one episode to show (``ferl animate``), from a
    ``case`` such as ``"S->NE"`` or from a ``start`` area and a ``goal`` corner (any case of letters);
    ``ValueError`` naming what is wrong."""
    if case is not None and (start is not None or goal is not None):
        raise ValueError("give either --case or --start/--goal, not both")
    if case is not None:
        parts = case.split("->")
        if len(parts) != 2:
            raise ValueError(f"--case must look like S->NE (start area->goal corner), got {case!r}")
        start, goal = (p.strip() for p in parts)
    if start is not None and start.upper() not in START_AREAS:
        raise ValueError(f"unknown start area {start!r} (choose from {', '.join(START_AREAS)})")
    if goal is not None and goal.upper() not in CORNERS:
        raise ValueError(f"unknown goal corner {goal!r} (choose from {', '.join(CORNERS)})")
    return (start.upper() if start else None), (goal.upper() if goal else None)


def reset_options(env, start) -> dict:
    """The options of ``env.reset`` for the episode ``start`` (:func:`episode_start`): the pose at the
    centre of the start area facing its outer wall, and the goal corner; ``{}``: random, as in learning."""
    area, corner = start
    options = {}
    if area is not None:
        x, y = start_area_centre(env.unwrapped.world, area)
        options["pose"] = (x, y, FACING_WALL[area])
    if corner is not None:
        options["goal"] = corner
    return options


def describe_episode(env, start) -> str:
    """Where the episode ``start`` (:func:`episode_start`) of ``env``, played, began and went."""
    area = start[0]
    where = f"the centre of start area {area}, facing the wall" if area else "a random start"
    return f"from {where} to goal {CORNERS[int(env.unwrapped.goal)]}"


def benchmark_cases(task, values) -> list[tuple[str, int, dict]]:
    """``ferl bench``: 20 episodes with each number of goals of ``values["goals"]`` (default: the fewest and
    the most, 1 and 4); the whole step is timed: camera, proximity sensors, kinematics and learning."""
    goals = values.get("goals") or (min(_GOAL_COUNTS), max(_GOAL_COUNTS))
    return [(f"robot, {g} goal{'s' * (g > 1)}", 20, {"n_goals": g}) for g in goals]


#: The numbers of goals G that the environment takes (1 to the number of corners).
_GOAL_COUNTS = tuple(range(1, len(CORNERS) + 1))


def setting(config: dict) -> tuple:
    """The number of goals, ``(n_goals,)`` (the environment's default when the run did not record it)."""
    default = RobotWorldConfig.n_goals
    return (int(config.get("env_kwargs", {}).get("n_goals", default)),)


def setting_label(value: tuple) -> str:
    return f"{value[0]} goal{'s' if value[0] != 1 else ''}"


def setting_order(value: tuple) -> tuple:
    return value
