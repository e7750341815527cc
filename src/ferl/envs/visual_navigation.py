"""Robot visual navigation with landmark-coded goals, after Elfwing, Uchibe & Doya (2013).

Description
-----------
The simulated Cyber Rodent task of section 2.5 and Figure 3 of S. Elfwing, E. Uchibe & K. Doya, "Scaled
free-energy based reinforcement learning for robust and efficient learning in high-dimensional state
spaces", Front. Neurorobot. 7:3 (2013). A two-wheeled robot in a walled 2.5 m x 2.5 m arena must drive
its head into the correct one of the quarter-circle goal areas in the corners. Four cylindrical
landmarks stand outside the corners: the lower part of each has a fixed colour that identifies its
corner (SW red, SE green, NE blue, NW black), and the upper part of all four shows one colour that
names the episode's correct goal. Purple square obstacles stand between the middle of the arena and
the corners. The robot sees with a 41 x 18 pixel colour-blob camera and three front proximity sensors.

Coordinates are metres centred on the arena, x east, y north; headings are radians, 0 = east,
counter-clockwise positive. Corners are indexed 0=SW, 1=SE, 2=NE, 3=NW. The dynamics are the compiled
kernels of :mod:`ferl.envs.robot_world`, shared with ferl's compiled engine; this file only wraps them.

Action Space
------------
``Discrete(5)``, pairs of (left, right) wheel velocities in cm/s, each with Gaussian noise of std 1% of
its speed, held for one time step of 0.1 s:

| Num | Action       | (left, right) cm/s |
|-----|--------------|--------------------|
| 0   | rotate right | (20, -20)          |
| 1   | curve right  | (40, 20)           |
| 2   | go straight  | (30, 30)           |
| 3   | curve left   | (20, 40)           |
| 4   | rotate left  | (-20, 20)          |

Observation Space
-----------------
``Box(0, 1, (738 * (5 + G) + 3,), float32)``, 6645 entries for G = 4 goals: ``5 + G`` binary images of
18 x 41 pixels, each flattened row-major (index ``c * 738 + r * 41 + j``), then three proximity values.

- channel 0: obstacles (purple), seen up to 2 m;
- channels 1-4: the lower landmark parts of corners SW, SE, NE, NW;
- channels ``5 .. 5 + G - 1``: the upper landmark colour of goal slot ``0 .. G - 1`` (slot order
  SW, NE, NW, SE; only one of these channels is lit in an episode, the goal's);
- last 3 entries: proximity at -30, 0, +30 degrees from the heading, ``1 - d / 0.3 m`` clipped to
  [0, 1] (higher is closer, 0 when nothing is within 0.3 m of the body edge).

Camera column ``j`` looks at azimuth ``+75 - 3.75 j`` degrees (column 0 is the leftmost, the image as
seen looking forward); row ``r`` at elevation ``(8.5 - r) * 3.75`` degrees (row 0 at the top). An object
lights every pixel its angular extent overlaps, so its image grows with the inverse of its distance;
per pixel the nearest object wins. :meth:`VisualNavigationEnv.sparse_observation` gives the same vector
as (indices, values) of its nonzero entries.

Rewards
-------
+1 on the step in which the robot's head (its centre plus 0.11 m along the heading) enters the correct
goal area (distance to that corner < 0.5 m); 0 on every other step.

Starting State
--------------
A starting area is drawn uniformly among four 0.5 m x 0.3 m rectangles centred 0.4 m from the middle of
the S, N, E and W walls; the position is uniform in it and the heading uniform in [-pi, pi). The goal is
drawn uniformly from the goal set. ``reset(options={"pose": (x, y, heading), "goal": "NE"})`` fixes
either or both (the goal as a corner name or index, which must be in the goal set; the pose must put
the robot disc inside the walls and clear of obstacles).

Episode End
-----------
- Termination: the head enters the correct goal area (reward +1).
- Truncation: after 2000 steps, by the ``TimeLimit`` of the registration ``ferl/VisualNavigation-v0``.
  Entering a wrong goal area ends nothing.

Arguments
---------
``gym.make("ferl/VisualNavigation-v0", render_mode=None, **kwargs)`` where ``kwargs`` are the fields of
:class:`ferl.envs.robot_world.RobotWorldConfig` (defaults; the paper's values where it gives them, the
reasons for the others in ``docs/visual_navigation.md``):

- ``n_goals=4``: number of goal corners G: 1 {SW}, 2 {SW, NE}, 3 {SW, NE, NW}, 4 all (the paper's
  three-goal list "southwest, southwest, and northeast" repeats a corner; NW completes it here);
- ``arena_size=2.5``; ``goal_radius=0.5``;
- ``landmark_radius=0.1``; ``landmark_offset=0.2`` (centre this far outside the corner along both x and
  y); ``landmark_split_height=0.3``; ``landmark_height=0.6``;
- ``obstacles=((-0.55, -0.55, 0.3), (0.55, -0.55, 0.3), (0.55, 0.55, 0.3), (-0.55, 0.55, 0.3))`` as
  (centre x, centre y, side); ``obstacle_height=0.2``; ``obstacle_view_range=2.0``;
- ``start_area_length=0.5``; ``start_area_depth=0.3``; ``start_area_wall_distance=0.4``;
- ``robot_radius=0.11`` (a disc, half the 22 cm body); ``wheel_base=0.1``; ``dt=0.1``;
  ``wheel_noise=0.01``; ``collision_rule="slide"`` (or ``"stay"``);
- ``camera_height=0.1``; ``proximity_range=0.3``;
- ``render_mode``: ``None`` or ``"rgb_array"`` (top-down arena and camera image side by side).

Bad values raise ``ValueError`` naming the parameter.

Version History
---------------
- v0: initial version.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from pathlib import Path

import gymnasium as gym
import numpy as np
from gymnasium import logger, spaces
from PIL import Image, ImageDraw

from ferl.envs.robot_world import (
    CAMERA_COLUMNS,
    CAMERA_ROWS,
    CORNERS,
    PIXEL_DEG,
    RobotWorldConfig,
    World,
    build_world,
    robot_camera,
    robot_observe,
    robot_overlaps,
    robot_reset,
    robot_step,
)

__all__ = [
    "VisualNavigationEnv",
    "render_frame",
    "save_episode_animation",
    "record_episode",
    "LOWER_COLORS",
    "UPPER_COLORS",
    "OBSTACLE_COLOR",
]

OBSTACLE_COLOR = (128, 0, 160)
"""Purple, as in the paper's Figure 3."""
LOWER_COLORS = ((220, 30, 30), (30, 160, 30), (40, 70, 230), (0, 0, 0))
"""Lower landmark colours by corner: SW red, SE green, NE blue, NW black."""
UPPER_COLORS = ((0, 200, 220), (240, 200, 0), (255, 130, 0), (255, 105, 180))
"""Upper (goal) colours by goal slot: cyan (the paper's figure), yellow, orange, pink."""
_CAMERA_BACKGROUND = (225, 225, 225)
_CAMERA_SCALE = 8
_ARENA_PIXELS = 420


def _channel_colors(n_goals: int) -> np.ndarray:
    """RGB per label (-1 first, then channels 0 .. 4 + G) for the camera picture."""
    colors = [_CAMERA_BACKGROUND, OBSTACLE_COLOR, *LOWER_COLORS, *UPPER_COLORS[:n_goals]]
    return np.array(colors, dtype=np.uint8)


class VisualNavigationEnv(gym.Env):
    """The robot visual navigation task; see the module docstring.

    Attributes the compiled engine may read to continue from the env's state: ``world`` (the
    :class:`~ferl.envs.robot_world.World`), ``config``, ``pose`` (float64[3], x, y, heading) and ``goal``
    (corner index).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(self, render_mode: str | None = None, **kwargs: object) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode must be None or one of {self.metadata['render_modes']}, got {render_mode!r}"
            )
        allowed = {f.name for f in dataclasses.fields(RobotWorldConfig)}
        unknown = sorted(set(kwargs) - allowed)
        if unknown:
            raise TypeError(
                f"unknown keyword(s) {unknown} for ferl/VisualNavigation-v0; allowed: "
                f"render_mode, {', '.join(sorted(allowed))}"
            )
        self.render_mode = render_mode
        self.config = RobotWorldConfig(**kwargs)
        self.world: World = build_world(self.config)
        self.action_space = spaces.Discrete(5)
        self.observation_space = spaces.Box(
            low=0.0, high=1.0, shape=(self.config.obs_size,), dtype=np.float32
        )
        self.pose = np.zeros(3, dtype=np.float64)
        self.goal = int(self.config.goal_set[0])
        self._idx = np.zeros(self.config.obs_size, dtype=np.int64)
        self._val = np.zeros(self.config.obs_size, dtype=np.float64)
        self._labels = np.full((CAMERA_ROWS, CAMERA_COLUMNS), -1, dtype=np.int8)
        self._path: list[tuple[float, float]] = []
        self._collided = False

    # --- Gymnasium API -------------------------------------------------------------------------------

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        goal = int(robot_reset(self.world, self.np_random, self.pose))
        options = {} if options is None else options
        unknown = sorted(set(options) - {"pose", "goal"})
        if unknown:
            raise ValueError(f"reset options may hold 'pose' and 'goal', got unknown {unknown}")
        if options.get("goal") is not None:
            goal = self._parse_goal(options["goal"])
        if options.get("pose") is not None:
            self.pose[:] = self._parse_pose(options["pose"])
        self.goal = goal
        self._collided = False
        self._path = [(float(self.pose[0]), float(self.pose[1]))]
        return self._observation(), self._info()

    def step(self, action: int) -> tuple[np.ndarray, float, bool, bool, dict]:
        a = self._check_action(action)
        reward, terminated, collided = robot_step(self.world, self.pose, self.goal, a, self.np_random)
        self._collided = bool(collided)
        self._path.append((float(self.pose[0]), float(self.pose[1])))
        return self._observation(), float(reward), bool(terminated), False, self._info()

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            logger.warn(
                "You are calling render method without specifying any render mode. "
                'Pass render_mode="rgb_array" to gym.make("ferl/VisualNavigation-v0", ...).'
            )
            return None
        return render_frame(self.world, self.pose, self.goal, self._path, self.camera_image())

    # --- Extra access ---------------------------------------------------------------------------------

    def sparse_observation(self) -> tuple[np.ndarray, np.ndarray]:
        """(indices int64, values float64) of the nonzero entries of the current observation."""
        n = robot_observe(self.world, self.pose, self.goal, self._idx, self._val)
        return self._idx[:n].copy(), self._val[:n].copy()

    def camera_image(self) -> np.ndarray:
        """The current camera labels, int8 (18, 41): channel index per pixel, -1 for nothing."""
        robot_camera(self.world, self.pose, self.goal, self._labels)
        return self._labels.copy()

    # --- Helpers --------------------------------------------------------------------------------------

    def _observation(self) -> np.ndarray:
        n = robot_observe(self.world, self.pose, self.goal, self._idx, self._val)
        obs = np.zeros(self.config.obs_size, dtype=np.float32)
        obs[self._idx[:n]] = self._val[:n]
        return obs

    def _info(self) -> dict:
        return {
            "x": float(self.pose[0]),
            "y": float(self.pose[1]),
            "heading": float(self.pose[2]),
            "goal": CORNERS[self.goal],
            "collided": self._collided,
        }

    def _check_action(self, action) -> int:
        a = action
        if isinstance(a, np.ndarray) and a.shape == ():
            a = a.item()
        if isinstance(a, (bool, np.bool_)) or not isinstance(a, (int, np.integer)) or not 0 <= a < 5:
            raise ValueError(
                f"action must be an integer in the action space Discrete(5) "
                f"(0 rotate right, 1 curve right, 2 go straight, 3 curve left, 4 rotate left), "
                f"got {action!r}"
            )
        return int(a)

    def _parse_goal(self, goal) -> int:
        goal_set = self.config.goal_set
        names = [CORNERS[c] for c in goal_set]
        if isinstance(goal, str) and goal.upper() in CORNERS:
            corner = CORNERS.index(goal.upper())
        elif isinstance(goal, (int, np.integer)) and not isinstance(goal, bool) and 0 <= goal < 4:
            corner = int(goal)
        else:
            raise ValueError(f"options['goal'] must be a corner name {CORNERS} or index 0..3, got {goal!r}")
        if corner not in goal_set:
            raise ValueError(
                f"options['goal'] = {goal!r} is not in the goal set of n_goals={self.config.n_goals}: {names}"
            )
        return corner

    def _parse_pose(self, pose) -> tuple[float, float, float]:
        try:
            x, y, heading = (float(v) for v in pose)
        except (TypeError, ValueError):
            raise ValueError(
                f"options['pose'] must be (x, y, heading) in metres and radians, got {pose!r}"
            ) from None
        if not all(math.isfinite(v) for v in (x, y, heading)):
            raise ValueError(f"options['pose'] must be finite, got {pose!r}")
        if robot_overlaps(self.world, x, y):
            half = self.world.half
            raise ValueError(
                f"options['pose'] = {pose!r} puts the robot disc (radius {self.world.robot_radius} m) "
                f"outside the arena [-{half}, {half}]^2 or into an obstacle"
            )
        heading = (heading + math.pi) % (2 * math.pi) - math.pi
        return x, y, heading


# --- Rendering ------------------------------------------------------------------------------------------


def render_frame(
    world: World,
    pose: np.ndarray,
    goal: int,
    path: Sequence[tuple[float, float]],
    labels: np.ndarray,
) -> np.ndarray:
    """One uint8 RGB picture: the top-down arena on the left, the camera image (x8) on the right.

    The arena shows the walls, the start areas (grey outlines), the goal quarter circles (the correct one
    filled in its goal colour), the obstacles (purple), the landmarks (lower colour as the outer ring,
    upper goal colour inside; in the world both parts have the same radius), the path so far, and the
    robot disc with a line to its head and faint lines at the camera's +-75 degree field of view.
    """
    half = world.half
    extent = float(np.max(np.abs(world.landmarks))) + world.landmark_radius + 0.08
    size = _ARENA_PIXELS
    scale = size / (2 * extent)

    def px(x, y):
        return ((x + extent) * scale, (extent - y) * scale)

    cam_w = CAMERA_COLUMNS * _CAMERA_SCALE
    cam_h = CAMERA_ROWS * _CAMERA_SCALE
    width = size + 20 + cam_w + 20
    img = Image.new("RGB", (width, size), (205, 205, 205))
    draw = ImageDraw.Draw(img)
    draw.rectangle([px(-half, half), px(half, -half)], fill=(248, 248, 242))
    slot = int(world.goal_slot[goal])
    goal_color = UPPER_COLORS[slot]
    pale = tuple(int(255 - 0.45 * (255 - c)) for c in goal_color)
    r_goal = world.goal_radius * scale
    inside = ((270, 360), (180, 270), (90, 180), (0, 90))  # PIL angles (clockwise from east) per corner
    for k in range(4):
        cx, cy = px(world.corners[k, 0], world.corners[k, 1])
        box = [cx - r_goal, cy - r_goal, cx + r_goal, cy + r_goal]
        if k == goal:
            draw.pieslice(box, *inside[k], fill=pale, outline=(60, 60, 60), width=2)
        else:
            draw.arc(box, *inside[k], fill=(120, 120, 120), width=1)
    a, b = px(-half, half), px(half, -half)
    for x0, x1, y0, y1 in world.start_areas:
        draw.rectangle([px(x0, y1), px(x1, y0)], outline=(150, 150, 150), width=1)
    for x0, x1, y0, y1 in world.obstacles:
        draw.rectangle([px(x0, y1), px(x1, y0)], fill=OBSTACLE_COLOR)
    draw.rectangle([a, b], outline=(0, 0, 0), width=3)
    r_lm = world.landmark_radius * scale
    for k in range(4):
        cx, cy = px(world.landmarks[k, 0], world.landmarks[k, 1])
        draw.ellipse([cx - r_lm, cy - r_lm, cx + r_lm, cy + r_lm], fill=LOWER_COLORS[k])
        ri = 0.55 * r_lm
        draw.ellipse([cx - ri, cy - ri, cx + ri, cy + ri], fill=goal_color)
    if len(path) > 1:
        draw.line([px(x, y) for x, y in path], fill=(70, 110, 200), width=2)
    x, y, th = float(pose[0]), float(pose[1]), float(pose[2])
    rr = world.robot_radius
    fov = math.radians(75 + PIXEL_DEG / 2)
    for s in (-1, 1):
        end = px(x + 0.6 * math.cos(th + s * fov), y + 0.6 * math.sin(th + s * fov))
        draw.line([px(x, y), end], fill=(170, 170, 170), width=1)
    cx, cy = px(x, y)
    rp = rr * scale
    draw.ellipse([cx - rp, cy - rp, cx + rp, cy + rp], fill=(255, 200, 120), outline=(0, 0, 0))
    draw.line([px(x, y), px(x + rr * math.cos(th), y + rr * math.sin(th))], fill=(0, 0, 0), width=2)
    # camera panel
    colors = _channel_colors(world.n_goals)
    cam = colors[labels.astype(np.int64) + 1]
    cam = np.repeat(np.repeat(cam, _CAMERA_SCALE, axis=0), _CAMERA_SCALE, axis=1)
    left = size + 20
    top = (size - cam_h) // 2
    draw.rectangle([left - 2, top - 2, left + cam_w + 1, top + cam_h + 1], outline=(0, 0, 0))
    draw.text((left, top - 16), "camera (+75 deg ... -75 deg)", fill=(0, 0, 0))
    draw.text((left, top + cam_h + 6), f"goal: {CORNERS[goal]}", fill=(0, 0, 0))
    out = np.asarray(img).copy()
    out[top : top + cam_h, left : left + cam_w] = cam
    return out


def save_episode_animation(frames: Sequence[np.ndarray], path, fps: float = 10) -> Path:
    """Write ``frames`` (uint8 RGB arrays of one shape) as an animation and return the path.

    ``.gif`` is written with Pillow (looping; Pillow merges consecutive identical frames into one
    longer frame). ``.mp4`` needs the optional ``imageio`` package (with its ffmpeg plugin); without it
    an ``ImportError`` says so.
    """
    path = Path(path)
    frames = list(frames)
    if not frames:
        raise ValueError("frames must hold at least one picture, got none")
    if not (isinstance(fps, (int, float)) and fps > 0):
        raise ValueError(f"fps must be > 0, got {fps!r}")
    suffix = path.suffix.lower()
    if suffix == ".gif":
        images = [Image.fromarray(np.asarray(f, dtype=np.uint8)) for f in frames]
        images[0].save(
            path,
            save_all=True,
            append_images=images[1:],
            duration=max(int(round(1000 / fps)), 10),
            loop=0,
        )
    elif suffix == ".mp4":
        try:
            import imageio.v2 as imageio
        except ImportError:
            raise ImportError(
                "writing MP4 needs imageio (pip install imageio imageio-ffmpeg); "
                "save as .gif instead, which only needs Pillow"
            ) from None
        imageio.mimsave(path, [np.asarray(f, dtype=np.uint8) for f in frames], fps=fps)
    else:
        raise ValueError(f"path must end in .gif or .mp4, got {str(path)!r}")
    return path


def record_episode(
    env: gym.Env,
    policy: Callable[[np.ndarray], int],
    path,
    seed: int | None = None,
    max_steps: int = 2000,
    fps: float = 10,
) -> dict:
    """Run one episode of ``env`` (made with ``render_mode="rgb_array"``) under ``policy(obs) -> action``
    and save its animation to ``path`` (see :func:`save_episode_animation`).

    Stops at termination, truncation or ``max_steps``. Returns ``{"steps", "return", "terminated",
    "truncated", "path"}``.
    """
    if env.render_mode != "rgb_array":
        raise ValueError(
            f'record_episode needs an env made with render_mode="rgb_array", got {env.render_mode!r}'
        )
    if isinstance(max_steps, bool) or not isinstance(max_steps, int) or max_steps < 0:
        raise ValueError(f"max_steps must be an integer >= 0, got {max_steps!r}")
    obs, _ = env.reset(seed=seed)
    frames = [env.render()]
    total, steps, terminated, truncated = 0.0, 0, False, False
    while steps < max_steps and not (terminated or truncated):
        obs, reward, terminated, truncated, _ = env.step(policy(obs))
        total += float(reward)
        steps += 1
        frames.append(env.render())
    saved = save_episode_animation(frames, path, fps=fps)
    return {
        "steps": steps,
        "return": total,
        "terminated": terminated,
        "truncated": truncated,
        "path": saved,
    }


def observation_size(n_goals: int = RobotWorldConfig.n_goals, **options) -> int:
    """N_s of ``gym.make("ferl/VisualNavigation-v0", n_goals=G, ...)``: 738 * (5 + G) + 3; the other options
    (and those of ``gym.make`` itself, such as ``max_episode_steps``) do not change it."""
    return int(RobotWorldConfig(n_goals=n_goals).obs_size)
