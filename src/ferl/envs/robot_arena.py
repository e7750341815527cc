"""The robot visual navigation world of Elfwing, Uchibe & Doya (2013), section 2.5: its facts and parameters.

The paper's fixed facts (corners, start areas, actions, wheel speeds, goal sets, the camera's size), the
parameters (:class:`RobotWorldConfig`, every keyword of ``gym.make("ferl/VisualNavigation-v0", ...)``) and
their compiled form (:class:`World`, a ``NamedTuple`` of plain numpy arrays and numbers that the kernels of
``ferl.envs.robot_motion`` and ``ferl.envs.robot_camera`` accept). ``ferl.envs.robot_world`` gathers all
three. Geometry: see ``ferl.envs.robot_world``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from ferl import checks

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
