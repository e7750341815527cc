"""The robot visual navigation world of Elfwing, Uchibe & Doya (2013), section 2.5, as compiled kernels.

This module gathers the world's three parts, each a module of one job: the facts and parameters
(:mod:`ferl.envs.robot_arena`: :class:`RobotWorldConfig` and its compiled form :class:`World`, a
``NamedTuple`` of plain numpy arrays and numbers that Numba functions accept), the dynamics
(:mod:`ferl.envs.robot_motion`) and the sensors (:mod:`ferl.envs.robot_camera`), the last two as
``ferl.compiled.jit`` functions (those that take views, the camera's, as ``ferl.compiled.kernel``: without
reference counting). Import the world's names from here. The Gymnasium wrapper
(:mod:`ferl.envs.visual_navigation`) and the compiled learning engine call the same kernels, so there is
exactly one implementation of the physics. None of these modules imports Gymnasium.

Geometry: coordinates in metres centred on the arena, x east, y north; headings in radians, 0 = east,
counter-clockwise positive, kept in ``[-pi, pi)``. A pose is a ``float64[3]`` array ``(x, y, heading)``.
Corners are indexed 0=SW, 1=SE, 2=NE, 3=NW (:data:`CORNERS`). The full observation vector is the
``5 + G`` binary camera images of 18 x 41 pixels, each flattened row-major, followed by the three
proximity values; image channel 0 is the obstacles, channels 1..4 the lower landmark parts of corners
0..3, channels ``5 .. 5 + G - 1`` the upper landmark colour of goal slot ``0 .. G - 1``.

Kernels (all pure functions of their arguments; randomness only from the passed ``np.random.Generator``,
which Numba shares with the Python object, so the stream is numpy's):

- ``robot_reset(world, rng, pose) -> goal``
- ``robot_step(world, pose, goal, action, rng) -> (reward, terminated, collided)``
- ``robot_camera(world, pose, goal, labels)``
- ``robot_proximity(world, pose, out)``
- ``robot_observe(world, pose, goal, obs_idx, obs_val) -> nnz``
- ``robot_goal_reached(world, pose, goal) -> bool``, ``robot_overlaps(world, x, y) -> bool`` and
  ``start_area_of(world, x, y) -> int``
"""

from ferl.envs.robot_arena import (
    ACTIONS,
    CAMERA_COLUMNS,
    CAMERA_PIXELS,
    CAMERA_ROWS,
    COLLISION_RULES,
    CORNERS,
    DEFAULT_OBSTACLES,
    GOAL_SETS,
    MAX_OBSTACLES,
    N_FIXED_CHANNELS,
    PIXEL_DEG,
    PROXIMITY_ANGLES_DEG,
    START_AREAS,
    WHEEL_SPEEDS_CM_S,
    RobotWorldConfig,
    World,
    build_world,
)
from ferl.envs.robot_camera import robot_camera, robot_observe, robot_proximity
from ferl.envs.robot_motion import (
    robot_goal_reached,
    robot_overlaps,
    robot_reset,
    robot_step,
    start_area_of,
    wrap_angle,
)

__all__ = [
    "ACTIONS",
    "CAMERA_COLUMNS",
    "CAMERA_PIXELS",
    "CAMERA_ROWS",
    "COLLISION_RULES",
    "CORNERS",
    "DEFAULT_OBSTACLES",
    "GOAL_SETS",
    "MAX_OBSTACLES",
    "N_FIXED_CHANNELS",
    "PIXEL_DEG",
    "PROXIMITY_ANGLES_DEG",
    "START_AREAS",
    "WHEEL_SPEEDS_CM_S",
    "RobotWorldConfig",
    "World",
    "build_world",
    "robot_camera",
    "robot_goal_reached",
    "robot_observe",
    "robot_overlaps",
    "robot_proximity",
    "robot_reset",
    "robot_step",
    "start_area_of",
    "wrap_angle",
]
