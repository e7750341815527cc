"""The robot visual navigation world of Elfwing, Uchibe & Doya (2013), section 2.5, as compiled kernels.

This module holds the parameters (:class:`RobotWorldConfig`), their compiled form (:class:`World`, a
``NamedTuple`` of plain numpy arrays and numbers that Numba functions accept), and the dynamics as
``ferl.compiled.jit`` functions (those that take views, the camera's, as ``ferl.compiled.kernel``: without
reference counting). The Gymnasium wrapper (:mod:`ferl.envs.visual_navigation`) and the
compiled learning engine call the same kernels, so there is exactly one implementation of the physics.
The module does not import Gymnasium.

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

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from ferl import checks
from ferl.compiled import jit, kernel

# --- Paper facts (section 2.5): fixed, not parameters -------------------------------------------------

CORNERS = ("SW", "SE", "NE", "NW")
"""Corner names by index; goal areas and landmarks are indexed the same way."""

START_AREAS = ("S", "N", "E", "W")
"""Starting areas by index, each near the middle of that wall."""

ACTIONS = ("rotate right", "curve right", "go straight", "curve left", "rotate left")
"""Action names by index."""

WHEEL_SPEEDS_CM_S = ((20.0, -20.0), (40.0, 20.0), (30.0, 30.0), (20.0, 40.0), (-20.0, 20.0))
"""(left, right) wheel velocities in cm/s of the five actions."""

GOAL_SETS = {1: (0,), 2: (0, 2), 3: (0, 2, 3), 4: (0, 2, 3, 1)}
"""Goal corners by number of goals: 1 {SW}; 2 {SW, NE}; 3 {SW, NE, NW}; 4 {SW, NE, NW, SE}.

The order is the goal *slot* order, which picks the upper-colour channel (5 + slot). The sets are nested
so a goal keeps its channel as the number of goals grows. The paper's three-goal list ("southwest,
southwest, and northeast") repeats a corner; NW is our reading of the missing third corner.
"""

CAMERA_ROWS = 18
CAMERA_COLUMNS = 41
CAMERA_PIXELS = CAMERA_ROWS * CAMERA_COLUMNS  # 738
PIXEL_DEG = 3.75
"""Angular pitch of the camera pixels (horizontally and vertically), degrees."""

PROXIMITY_ANGLES_DEG = (-30.0, 0.0, 30.0)
"""Directions of the three front proximity sensors relative to the heading."""

N_FIXED_CHANNELS = 5  # obstacle + four lower landmark colours
COLLISION_RULES = ("slide", "stay")

_PIX = math.radians(PIXEL_DEG)
_SKIN = 1e-9  # after a push-out the disc is left this far outside an obstacle (floating-point margin)
_INF = np.inf

DEFAULT_OBSTACLES = (
    (-0.55, -0.55, 0.3),
    (0.55, -0.55, 0.3),
    (0.55, 0.55, 0.3),
    (-0.55, 0.55, 0.3),
)
"""Default obstacles as (centre x, centre y, side) in metres: four square blocks on the diagonals."""

MAX_OBSTACLES = 256
"""The most obstacles a world may have. The camera keeps each object's depth in the scratch tail of the
observation buffer (``robot_observe``) and paints the objects by a farthest-first search that grows with
their number squared; 256 is far above any arena here (the paper's has 4) and keeps that tail clear of the
observation."""


# --- Parameters --------------------------------------------------------------------------------------


def _rect_distance(a, b):
    """Distance between two axis-aligned rectangles given as (x0, x1, y0, y1)."""
    dx = max(a[0] - b[1], b[0] - a[1], 0.0)
    dy = max(a[2] - b[3], b[2] - a[3], 0.0)
    return math.hypot(dx, dy)


@dataclass(frozen=True)
class RobotWorldConfig:
    """All parameters of the world; lengths in metres, times in seconds, angles in radians.

    Every keyword of ``gym.make("ferl/VisualNavigation-v0", ...)`` is a field here. Values the paper does
    not give are documented, with the reason, in ``docs/visual_navigation.md``.
    """

    n_goals: int = 4
    """Number of possible goal corners G (1..4); see :data:`GOAL_SETS`."""
    arena_size: float = 2.5
    """Side of the square arena (paper: 2.5 x 2.5 m)."""
    goal_radius: float = 0.5
    """Radius of the quarter-circle goal areas centred on the corners."""
    landmark_radius: float = 0.1
    """Radius of the cylindrical landmarks (lower and upper parts alike)."""
    landmark_offset: float = 0.2
    """Landmark centre = corner + landmark_offset outward along both x and y."""
    landmark_split_height: float = 0.3
    """Height where the lower (corner colour) part ends and the upper (goal colour) part begins."""
    landmark_height: float = 0.6
    """Height of the landmark top."""
    obstacles: tuple = DEFAULT_OBSTACLES
    """Axis-aligned square obstacles as (centre x, centre y, side); may be empty."""
    obstacle_height: float = 0.2
    """Height of the obstacles (for the camera's elevation span)."""
    obstacle_view_range: float = 2.0
    """Obstacles whose nearest point is farther than this are invisible to the camera (paper: 2 m)."""
    start_area_length: float = 0.5
    """Length of each starting rectangle along its wall."""
    start_area_depth: float = 0.3
    """Depth of each starting rectangle perpendicular to its wall."""
    start_area_wall_distance: float = 0.4
    """Distance from the wall to the centre of each starting rectangle."""
    robot_radius: float = 0.11
    """The robot is a disc of this radius (half of its 22 cm length); its head is this far ahead."""
    wheel_base: float = 0.1
    """Distance between the wheels; omega = (v_right - v_left) / wheel_base."""
    dt: float = 0.1
    """Duration of one time step."""
    wheel_noise: float = 0.01
    """Std of the Gaussian wheel-speed noise as a fraction of each wheel's speed (paper: 1%)."""
    collision_rule: str = "slide"
    """"slide": push the disc back out along the contact normal (keeps the free part of the motion);
    "stay": cancel the whole translation of a step that would collide (the rotation is kept)."""
    camera_height: float = 0.1
    """Height of the camera above the floor."""
    proximity_range: float = 0.3
    """Proximity sensors read 0 beyond this distance (measured from the body edge) and 1 at contact."""

    def __post_init__(self):
        n = self.n_goals
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or not 1 <= n <= 4:
            raise ValueError(f"n_goals must be an integer in 1..4, got {n!r}")
        object.__setattr__(self, "n_goals", int(n))
        positive = (
            "arena_size",
            "goal_radius",
            "landmark_radius",
            "landmark_offset",
            "landmark_split_height",
            "landmark_height",
            "obstacle_height",
            "obstacle_view_range",
            "start_area_length",
            "start_area_depth",
            "start_area_wall_distance",
            "robot_radius",
            "wheel_base",
            "dt",
            "camera_height",
            "proximity_range",
        )
        for name in positive:
            object.__setattr__(self, name, checks.number(name, getattr(self, name), low=0, low_open=True))
        object.__setattr__(self, "wheel_noise", checks.number("wheel_noise", self.wheel_noise, low=0))
        if self.collision_rule not in COLLISION_RULES:
            raise ValueError(f"collision_rule must be one of {COLLISION_RULES}, got {self.collision_rule!r}")
        half = self.arena_size / 2
        if self.goal_radius > half:
            raise ValueError(
                f"goal_radius must be <= arena_size / 2 = {half} so goal areas do not overlap, "
                f"got {self.goal_radius}"
            )
        if self.robot_radius >= half:
            raise ValueError(f"robot_radius must be < arena_size / 2 = {half}, got {self.robot_radius}")
        if self.landmark_offset * math.sqrt(2) <= self.landmark_radius:
            raise ValueError(
                "landmark_offset must be > landmark_radius / sqrt(2) = "
                f"{self.landmark_radius / math.sqrt(2):.4g} so the landmarks stand outside the arena, "
                f"got {self.landmark_offset}"
            )
        if self.landmark_height <= self.landmark_split_height:
            raise ValueError(
                f"landmark_height must be > landmark_split_height = {self.landmark_split_height}, "
                f"got {self.landmark_height}"
            )
        # Obstacles: a sequence of (x, y, side), each inside the arena.
        try:
            obstacles = tuple(tuple(float(v) for v in ob) for ob in self.obstacles)
        except (TypeError, ValueError):
            raise ValueError(
                f"obstacles must be a sequence of (x, y, side) triples, got {self.obstacles!r}"
            ) from None
        if len(obstacles) > MAX_OBSTACLES:
            raise ValueError(f"at most {MAX_OBSTACLES} obstacles, got {len(obstacles)}")
        for ob in obstacles:
            if len(ob) != 3 or not all(math.isfinite(v) for v in ob):
                raise ValueError(f"obstacles must hold finite (x, y, side) triples, got {ob!r}")
            x, y, side = ob
            if side <= 0:
                raise ValueError(f"obstacles: side must be > 0, got {ob!r}")
            if abs(x) + side / 2 > half or abs(y) + side / 2 > half:
                raise ValueError(
                    f"obstacles: {ob!r} is not inside the arena [-{half}, {half}]^2 "
                    "(every obstacle must lie within the walls)"
                )
        object.__setattr__(self, "obstacles", obstacles)
        # Starting areas: every start position must be a valid robot position.
        if self.start_area_wall_distance - self.start_area_depth / 2 < self.robot_radius:
            raise ValueError(
                "start_area_wall_distance must be >= start_area_depth / 2 + robot_radius = "
                f"{self.start_area_depth / 2 + self.robot_radius:.4g} so the robot starts clear of "
                f"the wall, got {self.start_area_wall_distance}"
            )
        if self.start_area_wall_distance + self.start_area_depth / 2 > half:
            raise ValueError(
                "start_area_wall_distance + start_area_depth / 2 must be <= arena_size / 2 = "
                f"{half}, got {self.start_area_wall_distance + self.start_area_depth / 2:.4g}"
            )
        if self.start_area_length / 2 + self.robot_radius > half:
            raise ValueError(
                f"start_area_length must be <= arena_size - 2 * robot_radius = "
                f"{self.arena_size - 2 * self.robot_radius:.4g}, got {self.start_area_length}"
            )
        for k, area in enumerate(_start_rects(self)):
            for ob in obstacles:
                x, y, side = ob
                rect = (x - side / 2, x + side / 2, y - side / 2, y + side / 2)
                if _rect_distance(area, rect) < self.robot_radius:
                    raise ValueError(
                        f"obstacles: {ob!r} comes within robot_radius of the {START_AREAS[k]} "
                        "starting area; starting positions must be free"
                    )

    @property
    def obs_size(self) -> int:
        """Length of the full observation vector: 738 * (5 + G) + 3."""
        return CAMERA_PIXELS * (N_FIXED_CHANNELS + self.n_goals) + len(PROXIMITY_ANGLES_DEG)

    @property
    def n_channels(self) -> int:
        """Number of binary camera images, 5 + G."""
        return N_FIXED_CHANNELS + self.n_goals

    @property
    def goal_set(self) -> tuple[int, ...]:
        """Goal corner indices in slot order."""
        return GOAL_SETS[self.n_goals]


def _start_rects(config):
    """Starting rectangles (x0, x1, y0, y1) in :data:`START_AREAS` order."""
    half = config.arena_size / 2
    c = half - config.start_area_wall_distance
    a, b = config.start_area_length / 2, config.start_area_depth / 2
    return (
        (-a, a, -c - b, -c + b),  # S
        (-a, a, c - b, c + b),  # N
        (c - b, c + b, -a, a),  # E
        (-c - b, -c + b, -a, a),  # W
    )


class World(NamedTuple):
    """Compiled form of :class:`RobotWorldConfig`: plain arrays and numbers, accepted by compiled code."""

    half: float  # half the arena side
    goal_radius: float
    robot_radius: float
    wheel_base: float
    dt: float
    wheel_noise: float
    slide: bool  # collision_rule == "slide"
    wheel_speeds: np.ndarray  # float64 (5, 2), m/s
    corners: np.ndarray  # float64 (4, 2)
    n_goals: int
    goal_set: np.ndarray  # int64 (G,), corner per slot
    goal_slot: np.ndarray  # int64 (4,), slot per corner or -1
    start_areas: np.ndarray  # float64 (4, 4): x0, x1, y0, y1
    landmarks: np.ndarray  # float64 (4, 2): centres
    landmark_radius: float
    landmark_split_height: float
    landmark_height: float
    obstacles: np.ndarray  # float64 (n, 4): x0, x1, y0, y1
    obstacle_height: float
    obstacle_view_range: float
    camera_height: float
    proximity_range: float
    proximity_angles: np.ndarray  # float64 (3,), radians
    n_channels: int
    obs_size: int


def build_world(config: RobotWorldConfig) -> World:
    """Turn a validated :class:`RobotWorldConfig` into a :class:`World` for the kernels."""
    half = float(config.arena_size / 2)
    signs = np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]])
    goal_set = np.array(config.goal_set, dtype=np.int64)
    goal_slot = np.full(4, -1, dtype=np.int64)
    goal_slot[goal_set] = np.arange(len(goal_set))
    obstacles = np.array(
        [(x - s / 2, x + s / 2, y - s / 2, y + s / 2) for x, y, s in config.obstacles],
        dtype=np.float64,
    ).reshape(-1, 4)
    return World(
        half=half,
        goal_radius=float(config.goal_radius),
        robot_radius=float(config.robot_radius),
        wheel_base=float(config.wheel_base),
        dt=float(config.dt),
        wheel_noise=float(config.wheel_noise),
        slide=config.collision_rule == "slide",
        wheel_speeds=np.array(WHEEL_SPEEDS_CM_S, dtype=np.float64) / 100.0,
        corners=signs * half,
        n_goals=int(config.n_goals),
        goal_set=goal_set,
        goal_slot=goal_slot,
        start_areas=np.array(_start_rects(config), dtype=np.float64),
        landmarks=signs * (half + config.landmark_offset),
        landmark_radius=float(config.landmark_radius),
        landmark_split_height=float(config.landmark_split_height),
        landmark_height=float(config.landmark_height),
        obstacles=np.ascontiguousarray(obstacles),
        obstacle_height=float(config.obstacle_height),
        obstacle_view_range=float(config.obstacle_view_range),
        camera_height=float(config.camera_height),
        proximity_range=float(config.proximity_range),
        proximity_angles=np.radians(np.array(PROXIMITY_ANGLES_DEG, dtype=np.float64)),
        n_channels=int(config.n_channels),
        obs_size=int(config.obs_size),
    )


# --- Kernels: motion ---------------------------------------------------------------------------------


@jit
def _wrap(a):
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
    pose[2] = _wrap(th)
    if robot_goal_reached(world, pose, goal):
        return 1.0, True, collided
    return 0.0, False, collided


# --- Kernels: sensors --------------------------------------------------------------------------------


@jit
def _ray(world, x, y, a):
    """Distance from (x, y) along direction a to the nearest wall or obstacle surface."""
    ca = math.cos(a)
    sa = math.sin(a)
    h = world.half
    t = _INF
    if ca > 1e-12:
        t = min(t, (h - x) / ca)
    elif ca < -1e-12:
        t = min(t, (-h - x) / ca)
    if sa > 1e-12:
        t = min(t, (h - y) / sa)
    elif sa < -1e-12:
        t = min(t, (-h - y) / sa)
    obs = world.obstacles
    for k in range(obs.shape[0]):
        tmin = -_INF
        tmax = _INF
        if abs(ca) > 1e-12:
            t1 = (obs[k, 0] - x) / ca
            t2 = (obs[k, 1] - x) / ca
            tmin = max(tmin, min(t1, t2))
            tmax = min(tmax, max(t1, t2))
        elif x < obs[k, 0] or x > obs[k, 1]:
            continue
        if abs(sa) > 1e-12:
            t1 = (obs[k, 2] - y) / sa
            t2 = (obs[k, 3] - y) / sa
            tmin = max(tmin, min(t1, t2))
            tmax = min(tmax, max(t1, t2))
        elif y < obs[k, 2] or y > obs[k, 3]:
            continue
        if tmax >= tmin and tmax >= 0.0:
            t = min(t, max(tmin, 0.0))
    return max(t, 0.0)


@jit
def _proximity_value(world, pose, k):
    d = _ray(world, pose[0], pose[1], pose[2] + world.proximity_angles[k]) - world.robot_radius
    if d >= world.proximity_range:
        return 0.0
    return 1.0 - max(d, 0.0) / world.proximity_range


@jit
def robot_proximity(world, pose, out):
    """Write the three proximity values (-30, 0, +30 deg) into ``out`` (float64[3]).

    Each sensor sits on the body edge and looks radially outward: the ray starts at the robot centre and
    the distance d is measured from the body edge (ray length - robot_radius). Value 1 - d / range,
    clipped to [0, 1]; 0 when nothing is within range. Walls and all obstacles are seen.
    """
    for k in range(3):
        out[k] = _proximity_value(world, pose, k)


@kernel(inline="always")
def _n_objects(world):
    """How many objects the camera sees: 4 landmarks, then the obstacles (as ``_object_depth`` counts)."""
    return 4 + world.obstacles.shape[0]


@kernel
def _object_depth(world, x, y, i):
    """Distance from (x, y) to the nearest point of object i (0..3 landmarks, then obstacles)."""
    if i < 4:
        dx = world.landmarks[i, 0] - x
        dy = world.landmarks[i, 1] - y
        return max(math.sqrt(dx * dx + dy * dy) - world.landmark_radius, 0.0)
    o = world.obstacles[i - 4]
    dx = x - min(max(x, o[0]), o[1])
    dy = y - min(max(y, o[2]), o[3])
    return math.sqrt(dx * dx + dy * dy)


@jit
def _column_range(lo, hi):
    """Columns j whose interval [(19.5 - j) p, (20.5 - j) p] overlaps (lo, hi); column 0 is at +75 deg."""
    a = min(max(19.5 - hi / _PIX, -2.0), 50.0)
    b = min(max(20.5 - lo / _PIX, -2.0), 50.0)
    j0 = max(int(math.floor(a)) + 1, 0)
    j1 = min(int(math.ceil(b)) - 1, CAMERA_COLUMNS - 1)
    return j0, j1


@jit
def _row_range(lo, hi):
    """Rows r whose interval [(8 - r) p, (9 - r) p] overlaps (lo, hi); row 0 at the top."""
    a = min(max(8.0 - hi / _PIX, -2.0), 30.0)
    b = min(max(9.0 - lo / _PIX, -2.0), 30.0)
    r0 = max(int(math.floor(a)) + 1, 0)
    r1 = min(int(math.ceil(b)) - 1, CAMERA_ROWS - 1)
    return r0, r1


@kernel
def _paint_rows(img, lo, hi, row, label):
    """Paint one row over the azimuth interval (lo, hi), also its copies shifted by 2 pi."""
    line = img[row * CAMERA_COLUMNS : (row + 1) * CAMERA_COLUMNS]
    j0, j1 = _column_range(lo, hi)
    for j in range(j0, j1 + 1):
        line[j] = label
    if hi > np.pi:
        j0, j1 = _column_range(lo - 2.0 * np.pi, hi - 2.0 * np.pi)
        for j in range(j0, j1 + 1):
            line[j] = label
    if lo < -np.pi:
        j0, j1 = _column_range(lo + 2.0 * np.pi, hi + 2.0 * np.pi)
        for j in range(j0, j1 + 1):
            line[j] = label


@kernel
def _paint_object(world, x, y, th, goal, i, d, img):
    hc = world.camera_height
    dd = max(d, 1e-9)
    if i < 4:  # landmark: circle, two stacked parts
        dx = world.landmarks[i, 0] - x
        dy = world.landmarks[i, 1] - y
        c = _wrap(math.atan2(dy, dx) - th)
        half = math.asin(min(world.landmark_radius / math.sqrt(dx * dx + dy * dy), 1.0))
        lo, hi = c - half, c + half
        e_b = math.atan(-hc / dd)
        e_s = math.atan((world.landmark_split_height - hc) / dd)
        e_t = math.atan((world.landmark_height - hc) / dd)
        lower = 1 + i
        upper = N_FIXED_CHANNELS + world.goal_slot[goal]
        r0, r1 = _row_range(e_b, e_t)
        for r in range(r0, r1 + 1):
            ra = (8 - r) * _PIX
            rb = (9 - r) * _PIX
            len_lower = min(rb, e_s) - max(ra, e_b)
            len_upper = min(rb, e_t) - max(ra, e_s)
            _paint_rows(img, lo, hi, r, lower if len_lower >= len_upper else upper)
    else:  # obstacle: axis-aligned square prism
        o = world.obstacles[i - 4]
        cb = math.atan2(0.5 * (o[2] + o[3]) - y, 0.5 * (o[0] + o[1]) - x)
        mn = _INF
        mx = -_INF
        for cx in (o[0], o[1]):
            for cy in (o[2], o[3]):
                delta = _wrap(math.atan2(cy - y, cx - x) - cb)
                mn = min(mn, delta)
                mx = max(mx, delta)
        c = _wrap(cb - th)
        e_b = math.atan(-hc / dd)
        e_t = math.atan((world.obstacle_height - hc) / dd)
        r0, r1 = _row_range(e_b, e_t)
        for r in range(r0, r1 + 1):
            _paint_rows(img, c + mn, c + mx, r, 0)


@kernel
def _render(world, pose, goal, img, depth):
    """Write the 738 channel labels (-1 = nothing) into ``img`` (738 long), row-major; ``depth`` is scratch
    of at least ``_n_objects(world)`` float64.

    Painter's algorithm: objects are painted from the farthest to the nearest (depth = distance to the
    object's nearest point, ties broken by index), so per pixel the nearest object wins. Obstacles beyond
    ``obstacle_view_range`` are not drawn.
    """
    for p in range(CAMERA_PIXELS):
        img[p] = -1
    x, y, th = pose[0], pose[1], pose[2]
    n = _n_objects(world)
    # Each object's depth, once (not once per painting round); -1: not drawn.
    for i in range(n):
        d = _object_depth(world, x, y, i)
        depth[i] = -1.0 if i >= 4 and d > world.obstacle_view_range else d
    prev_d = _INF
    prev_i = n
    for _ in range(n):
        best_i = -1
        best_d = -1.0
        for i in range(n):
            d = depth[i]
            if d < 0.0:
                continue
            if d < prev_d or (d == prev_d and i < prev_i):  # not painted yet
                if best_i < 0 or d > best_d or (d == best_d and i > best_i):
                    best_i = i
                    best_d = d
        if best_i < 0:
            break
        _paint_object(world, x, y, th, goal, best_i, best_d, img)
        prev_d = best_d
        prev_i = best_i


@jit
def robot_camera(world, pose, goal, labels):
    """Write the camera image into ``labels`` (int8, shape (18, 41), C-contiguous).

    Each pixel holds the channel index of the visible object (0 obstacle, 1 + corner lower part,
    5 + goal slot upper part) or -1. Column j looks at azimuth +75 - 3.75 j degrees from the heading
    (column 0 = leftmost, as seen looking forward); row r at elevation (8.5 - r) * 3.75 degrees.
    """
    _render(world, pose, goal, labels.reshape(CAMERA_PIXELS), np.empty(_n_objects(world)))


@kernel
def robot_observe(world, pose, goal, obs_idx, obs_val):
    """Write the sparse observation: indices (int64) and values (float64) of the nonzero entries of the
    full observation vector, in increasing index order; return their number ``nnz``.

    ``obs_idx`` and ``obs_val`` must have length ``world.obs_size``; entries past ``nnz`` are scratch
    (overwritten, meaningless). Image pixel (r, j) of channel c is index c * 738 + r * 41 + j; the
    proximity value k (0..2) is index (5 + G) * 738 + k.
    """
    n_ch = world.n_channels
    lab = world.obs_size - CAMERA_PIXELS  # labels scratch at the tail of obs_idx
    cnt = lab - n_ch  # per-channel counters just before it
    # Views, so that their indices are provably >= 0: an index into obs_idx itself (and a base offset)
    # would get Numba's negative-index wrap-around at every access, a third of the counting sort's time.
    labels = obs_idx[lab:]
    # The objects' depths go to the tail of obs_val, which the rest of this function does not reach (the
    # observation has at most 741 entries): a kernel without Numba's reference counting cannot allocate.
    _render(world, pose, goal, labels, obs_val[obs_val.shape[0] - _n_objects(world) :])
    # A counting sort by channel.
    counts = obs_idx[cnt:lab]
    for c in range(n_ch):
        counts[c] = 0
    for p in range(CAMERA_PIXELS):
        c = labels[p]
        if c >= 0:
            counts[c] += 1
    total = 0
    for c in range(n_ch):  # counts -> start positions
        k = counts[c]
        counts[c] = total
        total += k
    for p in range(CAMERA_PIXELS):
        c = labels[p]
        if c >= 0:
            pos = counts[c]
            counts[c] = pos + 1
            obs_idx[pos] = c * CAMERA_PIXELS + p
            obs_val[pos] = 1.0
    for k in range(3):
        v = _proximity_value(world, pose, k)
        if v > 0.0:
            obs_idx[total] = n_ch * CAMERA_PIXELS + k
            obs_val[total] = v
            total += 1
    return total
