"""Learned robot trajectories and the hidden activations along them (paper section 3.2, Figures 8 and 9).

The paper shows, for the two-goal experiment, the path to the NE goal from the centre of the south
starting area and the path to the SW goal from the centre of the north starting area, each starting
facing the outer wall. :func:`evaluation_cases` gives those (and whichever of them the goal set allows),
:func:`policy_trajectory` drives the robot with the learned policy and records the pose, the action and
the hidden activations at every step.

The policy is the softmax of eq. 13 at the temperature the run ended with (``tau`` > 0; ``tau = 0`` is the
pure greedy policy argmax_a Q). This is how the robot behaved at the end of learning. The pure greedy
policy is a poor stand-in for it: where the learned values of two turning actions are nearly tied (they
often are, ~0.1 apart by 1e-3 far from the goal), argmax alternates rotate-left / rotate-right forever,
while the end-of-learning softmax (tau ~ 0.005-0.01) breaks the tie and drives on.
"""

from __future__ import annotations

import math

import numpy as np

from ferl import tasks
from ferl.agents.sarsa import softmax_sample
from ferl.envs.robot_world import CORNERS, START_AREAS

#: (start area, goal corner, heading facing the outer wall) of Figure 8.
FIGURE8_CASES = (("S", "NE", -math.pi / 2), ("N", "SW", math.pi / 2))
#: Heading that faces the outer wall from each starting area.
FACING_WALL = {"S": -math.pi / 2, "N": math.pi / 2, "E": 0.0, "W": -math.pi}


def step_cap(env) -> int:
    """The step cap of the task's episodes (``ferl.tasks.Task.max_steps``), whatever ``TimeLimit`` the
    evaluated ``env`` has: a path stops where a learning episode would."""
    return tasks.task_of_env(env.unwrapped).max_steps


def start_area_centre(world, area):
    """Centre (x, y) of a starting area ("S", "N", "E" or "W")."""
    x0, x1, y0, y1 = world.start_areas[START_AREAS.index(area)]
    return 0.5 * (x0 + x1), 0.5 * (y0 + y1)


def evaluation_cases(world):
    """The Figure 8 cases whose goal is in this world's goal set, as (name, pose, goal corner name)."""
    cases = []
    goals = {CORNERS[g] for g in world.goal_set}
    for area, goal, heading in FIGURE8_CASES:
        if goal in goals:
            x, y = start_area_centre(world, area)
            cases.append((f"{area}->{goal}", (x, y, heading), goal))
    return cases


def policy_trajectory(approximator, env, pose, goal, *, tau=0.0, seed=None, max_steps=None):
    """Run the learned policy (softmax at ``tau``; greedy at 0) from ``pose`` to ``goal``.

    Returns per-step arrays ``x``, ``y``, ``heading`` (the pose before each step, then the final pose as the
    last row), ``action`` (-1 on the final row), ``hidden`` (steps + 1, K), and ``reached`` (bool).
    ``seed`` seeds both the environment (wheel noise) and the action draws.
    """
    base = env.unwrapped
    max_steps = step_cap(env) if max_steps is None else max_steps
    rng = np.random.default_rng(seed)
    obs, _ = base.reset(seed=seed, options={"pose": pose, "goal": goal})
    xs, ys, hs, actions, hidden = [], [], [], [], []
    reached = False
    for _ in range(max_steps):
        q = approximator.values(obs)
        action = int(np.argmax(q)) if tau <= 0.0 else int(softmax_sample(q, tau, rng))
        xs.append(base.pose[0])
        ys.append(base.pose[1])
        hs.append(base.pose[2])
        actions.append(action)
        hidden.append(approximator.hidden(obs, action))
        obs, reward, terminated, truncated, _ = base.step(action)
        if terminated:
            reached = reward > 0
            break
    xs.append(base.pose[0])
    ys.append(base.pose[1])
    hs.append(base.pose[2])
    actions.append(-1)
    hidden.append(approximator.hidden(obs, 0))
    return {
        "x": np.array(xs),
        "y": np.array(ys),
        "heading": np.array(hs),
        "action": np.array(actions),
        "hidden": np.array(hidden),
        "reached": reached,
    }


def policy_success(approximator, env, *, tau=0.0, seed=0, max_steps=None):
    """Share of (starting area, goal) pairs the learned policy solves from the area's centre, facing the
    outer wall, within ``max_steps``: the paper counts a run as failed when the robot cannot reach the goal
    "for at least one starting area and one goal area" (section 3.2)."""
    world = env.unwrapped.world
    solved = []
    for area in START_AREAS:
        x, y = start_area_centre(world, area)
        for goal in world.goal_set:
            pose = (x, y, FACING_WALL[area])
            traj = policy_trajectory(
                approximator, env, pose, CORNERS[goal], tau=tau, seed=seed, max_steps=max_steps
            )
            solved.append(traj["reached"])
    return float(np.mean(solved))


def trajectory_table(approximator, env, *, tau=0.0, seed=0, max_steps=None):
    """All evaluation cases of :func:`evaluation_cases` as one flat table (dict of equal-length arrays)."""
    columns: dict[str, list] = {"case": [], "step": [], "x": [], "y": [], "heading": [], "action": []}
    hidden_cols: list[list] = [[] for _ in range(approximator.n_hidden)]
    reached = {}
    for name, pose, goal in evaluation_cases(env.unwrapped.world):
        traj = policy_trajectory(approximator, env, pose, goal, tau=tau, seed=seed, max_steps=max_steps)
        n = traj["x"].size
        columns["case"].extend([name] * n)
        columns["step"].extend(range(n))
        for key in ("x", "y", "heading", "action"):
            columns[key].extend(traj[key].tolist())
        for k in range(approximator.n_hidden):
            hidden_cols[k].extend(traj["hidden"][:, k].tolist())
        reached[name] = {"reached": bool(traj["reached"]), "steps": n - 1}
    table = {key: np.array(values) for key, values in columns.items()}
    for k, values in enumerate(hidden_cols):
        table[f"h{k}"] = np.array(values)
    return table, reached
