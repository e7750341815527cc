"""The robot visual navigation task's compiled loop (section 2.5): its compiled environment and the
operations of :mod:`ferl.engine.loop` on it.

It runs on a ``VisualNavigationEnv``'s own compiled world, pose and random generator, with the kernels the
Gymnasium interface uses (``robot_reset``, ``robot_step``, ``robot_observe``), so a run here gives the
episodes of ``SarsaLambda.learn`` on the Gymnasium env. The 6645-long state is mostly zeros and stays sparse
from the camera to the weight update.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ferl.compiled import kernel
from ferl.engine import loop
from ferl.envs.robot_world import World, robot_observe, robot_reset, robot_step, start_area_of

#: The task's own per-episode records, the rows of ``loop.Records.task`` (``ferl.tasks.Task.record_keys``):
#: the goal corner and the start area (indices into ``CORNERS`` and ``START_AREAS`` of
#: ``ferl.envs.robot_world``) and the steps that collided.
RECORD_KEYS = ("goal", "collisions", "start_area")


class RobotLoop(NamedTuple):
    """The compiled environment: a ``VisualNavigationEnv``'s world and state (shared, not copied).

    ``world``: the :class:`~ferl.envs.robot_world.World`; ``pose``: float64 (3,), x, y, heading;
    ``goal``: int64 (1,), the goal corner; ``rng``: the environment's ``numpy.random.Generator``;
    ``obs_idx``: int64 (obs_size,) and ``obs_val``: float64 (obs_size,), the observation buffers of
    ``robot_observe``; ``episode``: int64 (2,), the episode's start area and collisions so far.
    """

    world: World
    pose: np.ndarray
    goal: np.ndarray
    rng: np.random.Generator
    obs_idx: np.ndarray
    obs_val: np.ndarray
    episode: np.ndarray


def compiled_env(base) -> RobotLoop:
    """The :class:`RobotLoop` of the (reset) ``VisualNavigationEnv`` ``base``."""
    size = base.world.obs_size
    return RobotLoop(base.world, base.pose, np.array([base.goal], dtype=np.int64), base.np_random,
                     np.zeros(size, np.int64), np.zeros(size), np.zeros(2, np.int64))  # fmt: skip


@kernel(inline="always")
def reset(env, draw):
    """With ``draw``, a start pose and a goal drawn (``robot_reset``); the episode's start area noted."""
    if draw:
        env.goal[0] = robot_reset(env.world, env.rng, env.pose)
    env.episode[0] = start_area_of(env.world, env.pose[0], env.pose[1])
    env.episode[1] = 0


@kernel(inline="always")
def observe(env):
    """The camera images and proximity values, sparse (``robot_observe``); no key."""
    nnz = robot_observe(env.world, env.pose, env.goal[0], env.obs_idx, env.obs_val)
    return -1, env.obs_idx, env.obs_val, nnz


@kernel(inline="always")
def step(env, action):
    """One time step of the wheels (``robot_step``), its collision counted."""
    reward, terminated, collided = robot_step(env.world, env.pose, env.goal[0], action, env.rng)
    env.episode[1] += collided
    return reward, terminated


@kernel(inline="always")
def record(env, records, e):
    """Episode ``e``'s goal, collisions and start area (:data:`RECORD_KEYS`)."""
    records.task[0, e] = env.goal[0]
    records.task[1, e] = env.episode[1]
    records.task[2, e] = env.episode[0]


loop.register(RobotLoop, env_reset=reset, env_observe=observe, env_step=step, env_record=record)


@kernel
def run_visual_navigation(m, tr, env, schedule, scratch, chunk, records):
    """:func:`ferl.engine.loop.run_episodes` on the robot task (its own machine code)."""
    return loop.run_episodes(m, tr, env, schedule, scratch, chunk, records)


def run_chunk(agent, env, traces, first_episode, n, reset_first, max_steps):
    """``n`` episodes of ``agent`` (with ``traces``) on the reset robot task ``env`` from episode
    ``first_episode``: ``(done, records)`` (``ferl.engine.loop.drive``); the env's goal follows."""
    base = env.unwrapped
    compiled = compiled_env(base)
    chunk = loop.Chunk(first_episode, n, reset_first, max_steps)
    done, records = loop.drive(run_visual_navigation, agent, traces, compiled, chunk, RECORD_KEYS)
    base.goal = int(compiled.goal[0])
    return done, records
