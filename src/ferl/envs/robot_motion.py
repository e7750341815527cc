"""The robot's dynamics (section 2.5) as compiled kernels: reset, differential-drive motion, collisions.

Pure functions of their arguments (a :class:`~ferl.envs.robot_arena.World`, a pose ``float64[3]`` moved in
place); randomness only from the passed ``np.random.Generator``, which Numba shares with the Python object,
so the stream is numpy's. Gathered with the rest of the world in ``ferl.envs.robot_world``:

- ``robot_reset(world, rng, pose) -> goal``
- ``robot_step(world, pose, goal, action, rng) -> (reward, terminated, collided)``
- ``robot_goal_reached(world, pose, goal) -> bool``, ``robot_overlaps(world, x, y) -> bool`` and
  ``start_area_of(world, x, y) -> int``
"""

from __future__ import annotations

import math

import numpy as np

from ferl.compiled import jit

_SKIN = 1e-9  # after a push-out the disc is left this far outside an obstacle (floating-point margin)


@jit
def wrap_angle(a):
    """Angle to [-pi, pi)."""
    return (a + np.pi) % (2.0 * np.pi) - np.pi


@jit
def robot_overlaps(world, x, y):
    """True if the robot disc centred at (x, y) overlaps a wall or an obstacle (touching is allowed)."""
    r = world.robot_radius
    lim = world.half - r
    if x > lim or x < -lim or y > lim or y < -lim:
        return True
    obs = world.obstacles
    for k in range(obs.shape[0]):
        qx = min(max(x, obs[k, 0]), obs[k, 1])
        qy = min(max(y, obs[k, 2]), obs[k, 3])
        dx = x - qx
        dy = y - qy
        if dx * dx + dy * dy < r * r:
            return True
    return False


@jit
def _push_out(world, x, y):
    """Slide rule: push the disc out of walls and obstacles along the contact normals.

    Returns (x, y, touched). Repeats a few passes for contacts that push into each other; the caller
    reverts to the previous position if an overlap remains (a gap narrower than the robot).
    """
    r = world.robot_radius
    lim = world.half - r
    obs = world.obstacles
    touched = False
    for _ in range(4):
        moved = False
        if x > lim:
            x = lim
            moved = True
        elif x < -lim:
            x = -lim
            moved = True
        if y > lim:
            y = lim
            moved = True
        elif y < -lim:
            y = -lim
            moved = True
        for k in range(obs.shape[0]):
            x0, x1, y0, y1 = obs[k, 0], obs[k, 1], obs[k, 2], obs[k, 3]
            qx = min(max(x, x0), x1)
            qy = min(max(y, y0), y1)
            dx = x - qx
            dy = y - qy
            d2 = dx * dx + dy * dy
            if d2 < r * r:
                moved = True
                if d2 > 0.0:
                    s = (r + _SKIN) / math.sqrt(d2)
                    x = qx + dx * s
                    y = qy + dy * s
                else:  # centre inside the square: leave through the nearest face
                    left, right, down, up = x - x0, x1 - x, y - y0, y1 - y
                    m = min(min(left, right), min(down, up))
                    if m == left:
                        x = x0 - r - _SKIN
                    elif m == right:
                        x = x1 + r + _SKIN
                    elif m == down:
                        y = y0 - r - _SKIN
                    else:
                        y = y1 + r + _SKIN
        if not moved:
            break
        touched = True
    return x, y, touched


@jit
def robot_goal_reached(world, pose, goal):
    """True if the robot's head (centre + robot_radius along the heading) is inside goal's area."""
    hx = pose[0] + world.robot_radius * math.cos(pose[2])
    hy = pose[1] + world.robot_radius * math.sin(pose[2])
    dx = hx - world.corners[goal, 0]
    dy = hy - world.corners[goal, 1]
    return dx * dx + dy * dy < world.goal_radius * world.goal_radius


@jit
def robot_reset(world, rng, pose):
    """Draw a starting pose into ``pose`` and a goal; return the goal corner index.

    Draws, in this order: the starting area ``rng.integers(0, 4)``, x and y ``rng.random()`` each
    (uniform in the rectangle), the heading ``rng.random()`` (uniform in [-pi, pi)), then the goal slot
    ``rng.integers(0, n_goals)``.
    """
    k = rng.integers(0, 4)
    a = world.start_areas[k]
    pose[0] = a[0] + (a[1] - a[0]) * rng.random()
    pose[1] = a[2] + (a[3] - a[2]) * rng.random()
    pose[2] = -np.pi + 2.0 * np.pi * rng.random()
    return world.goal_set[rng.integers(0, world.n_goals)]


@jit
def start_area_of(world, x, y):
    """Index (in :data:`START_AREAS` order) of the starting area containing (x, y), or -1."""
    for k in range(world.start_areas.shape[0]):
        a = world.start_areas[k]
        if a[0] <= x <= a[1] and a[2] <= y <= a[3]:
            return k
    return -1


@jit
def robot_step(world, pose, goal, action, rng):
    """Apply ``action`` (0..4) for one time step, moving ``pose`` in place.

    Wheel speeds get Gaussian noise (two ``rng.normal()`` draws, left then right, when wheel_noise > 0;
    none otherwise); the differential-drive arc is integrated exactly, in sub-steps of at most half the
    robot radius of travel so nothing can be tunnelled through. Collisions follow ``world.slide``.
    Returns ``(reward, terminated, collided)``: reward 1.0 and terminated when the head ends the step
    inside ``goal``'s area.
    """
    vl = world.wheel_speeds[action, 0]
    vr = world.wheel_speeds[action, 1]
    if world.wheel_noise > 0.0:
        vl += world.wheel_noise * abs(vl) * rng.normal()
        vr += world.wheel_noise * abs(vr) * rng.normal()
    v = 0.5 * (vl + vr)
    w = (vr - vl) / world.wheel_base
    n_sub = int(abs(v) * world.dt / (0.5 * world.robot_radius)) + 1
    h = world.dt / n_sub
    x0, y0, th0 = pose[0], pose[1], pose[2]
    x, y, th = x0, y0, th0
    collided = False
    for _ in range(n_sub):
        th1 = th + w * h
        if abs(w) > 1e-12:
            nx = x + v / w * (math.sin(th1) - math.sin(th))
            ny = y - v / w * (math.cos(th1) - math.cos(th))
        else:
            nx = x + v * h * math.cos(th)
            ny = y + v * h * math.sin(th)
        if world.slide:
            nx, ny, touched = _push_out(world, nx, ny)
            if touched:
                collided = True
                if robot_overlaps(world, nx, ny):  # wedged in a gap: stay where the sub-step began
                    nx, ny = x, y
        elif robot_overlaps(world, nx, ny):
            collided = True  # "stay": cancel the whole translation of this step
            nx, ny = x0, y0
            x, y = nx, ny
            break
        x, y, th = nx, ny, th1
    th = th0 + w * world.dt
    pose[0] = x
    pose[1] = y
    pose[2] = wrap_angle(th)
    if robot_goal_reached(world, pose, goal):
        return 1.0, True, collided
    return 0.0, False, collided
