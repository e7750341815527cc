"""Tests of the robot visual navigation world (ferl.envs.robot_world) and its Gymnasium env."""

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from PIL import Image

import ferl  # noqa: F401  (registers the environments)
from ferl.envs.robot_world import (
    CAMERA_PIXELS,
    CORNERS,
    GOAL_SETS,
    WHEEL_SPEEDS_CM_S,
    RobotWorldConfig,
    build_world,
    robot_camera,
    robot_goal_reached,
    robot_observe,
    robot_proximity,
    robot_reset,
    robot_step,
)
from ferl.envs.visual_navigation import (
    VisualNavigationEnv,
    record_episode,
    save_episode_animation,
)

ENV_ID = "ferl/VisualNavigation-v0"
P = 3.75  # degrees per pixel
SW, SE, NE, NW = range(4)


def make(**kwargs) -> VisualNavigationEnv:
    return gym.make(ENV_ID, **kwargs).unwrapped


def camera(env, pose, goal):
    env.reset(seed=0, options={"pose": pose, "goal": goal})
    return env.camera_image()


def covered_columns(lo_deg, hi_deg):
    """Columns whose pixel interval [az - 1.875, az + 1.875], az = 75 - 3.75 j, overlaps (lo, hi)."""
    return [j for j in range(41) if lo_deg < 75 - P * j + P / 2 and hi_deg > 75 - P * j - P / 2]


def row_interval(r):
    return (8.5 - r) * P - P / 2, (8.5 - r) * P + P / 2


def covered_rows(lo_deg, hi_deg):
    return [r for r in range(18) if lo_deg < row_interval(r)[1] and hi_deg > row_interval(r)[0]]


def landmark_pixels(robot_xy, landmark_xy, radius=0.1, h_cam=0.1, z_split=0.3, z_top=0.6):
    """Hand geometry of a landmark straight ahead: (columns, lower rows, upper rows)."""
    dist = math.dist(robot_xy, landmark_xy)
    half = math.degrees(math.asin(radius / dist))
    d = dist - radius  # distance to the nearest point
    e_b, e_s, e_t = (math.degrees(math.atan((z - h_cam) / d)) for z in (0.0, z_split, z_top))
    lower, upper = [], []
    for r in covered_rows(e_b, e_t):
        a, b = row_interval(r)
        len_lower = min(b, e_s) - max(a, e_b)
        len_upper = min(b, e_t) - max(a, e_s)
        (lower if len_lower >= len_upper else upper).append(r)
    return covered_columns(-half, half), lower, upper


# --- camera geometry --------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "xy, cols, lower, upper",
    [
        ((0.0, 0.0), [19, 20, 21], [7, 8, 9], [5, 6]),  # 2.05 m away
        ((0.9, 0.9), [18, 19, 20, 21, 22], [5, 6, 7, 8, 9, 10, 11], [0, 1, 2, 3, 4]),  # 0.78 m
    ],
)
def test_landmark_straight_ahead_fills_hand_computed_pixels(xy, cols, lower, upper):
    env = make(n_goals=2, obstacles=())
    labels = camera(env, (*xy, math.pi / 4), "NE")
    assert landmark_pixels(xy, (1.45, 1.45)) == (cols, lower, upper)  # the hand numbers
    expected = np.full((18, 41), -1, dtype=np.int8)
    expected[np.ix_(lower, cols)] = 1 + NE  # lower colour channel of the NE corner
    expected[np.ix_(upper, cols)] = 5 + 1  # NE is goal slot 1 when n_goals = 2
    np.testing.assert_array_equal(labels, expected)


def test_upper_channel_follows_goal_slot():
    env = make(n_goals=4, obstacles=())
    for slot, corner in enumerate(GOAL_SETS[4]):
        labels = camera(env, (0.9, 0.9, math.pi / 4), corner)
        assert set(np.unique(labels)) == {-1, 1 + NE, 5 + slot}


def test_obstacle_visible_at_1_5_m_invisible_beyond_2_m():
    obstacle = ((1.05, 0.5, 0.2),)  # near face at x = 0.95
    env = make(obstacles=obstacle)
    far = camera(env, (-1.1, 0.5, 0.0), "SW")  # near face 2.05 m away
    assert not (far == 0).any()
    near = camera(env, (-0.55, 0.5, 0.0), "SW")  # 1.5 m away
    half = math.degrees(math.atan(0.1 / 1.5))  # near corners at +-0.1 m
    elev = math.degrees(math.atan(0.1 / 1.5))  # top 0.2 m, camera 0.1 m
    cols, rows = covered_columns(-half, half), covered_rows(-elev, elev)
    assert (cols, rows) == ([19, 20, 21], [7, 8, 9, 10])
    expected = np.zeros((18, 41), dtype=bool)
    expected[np.ix_(rows, cols)] = True
    np.testing.assert_array_equal(near == 0, expected)


def test_invisible_obstacle_hides_nothing():
    pose = (-1.1, -1.1, math.pi / 4)
    clear = camera(make(obstacles=()), pose, "NE")
    behind = camera(make(obstacles=((0.9, 0.9, 0.2),)), pose, "NE")  # 2.69 m, on the line of sight
    assert (clear == 1 + NE).any()
    np.testing.assert_array_equal(behind, clear)


def test_near_obstacle_hides_landmark_behind_it():
    pose = (-0.3, -0.3, math.pi / 4)  # NE obstacle (0.4..0.7)^2 at 0.99 m, NE landmark 2.38 m behind
    upper = 5 + 1  # NE is slot 1 for n_goals = 4
    clear = camera(make(obstacles=()), pose, "NE")
    assert landmark_pixels(pose[:2], (1.45, 1.45)) == ([19, 20, 21], [8, 9], [5, 6, 7])
    assert (clear[8:10, 19:22] == 1 + NE).all()
    hidden = camera(make(), pose, "NE")
    d = 0.7 * math.sqrt(2)
    rows = covered_rows(-math.degrees(math.atan(0.1 / d)), math.degrees(math.atan(0.1 / d)))
    ext = math.degrees(math.atan2(0.7, 1.0)) - 45  # corners (0.7, 0.4), (0.4, 0.7)
    cols = covered_columns(-abs(ext), abs(ext))
    assert (rows, cols) == ([7, 8, 9, 10], list(range(17, 24)))
    assert (hidden[np.ix_(rows, cols)] == 0).all()
    assert not (hidden == 1 + NE).any()  # the lower part is completely behind the obstacle
    assert (hidden[5:7, 19:22] == upper).all()  # the upper part shows above it
    assert (clear[7, 19:22] == upper).all() and (hidden[7, 19:22] == 0).all()


def test_turning_by_one_pixel_shifts_image_by_one_column():
    env = make()
    x, y, th = 0.1, -0.2, 0.7
    before = camera(env, (x, y, th), "NE")
    after = camera(env, (x, y, th + math.radians(P)), "NE")  # turn left: the scene moves right
    assert (before >= 0).sum() > 50
    np.testing.assert_array_equal(after[:, 1:], before[:, :-1])
    assert not np.array_equal(after, before)


# --- kinematics and collisions ------------------------------------------------------------------------


@pytest.mark.parametrize("action", range(5))
def test_kinematics_without_noise(action):
    env = make(wheel_noise=0.0)
    x0, y0, th0 = 0.05, -0.1, 0.3
    env.reset(seed=0, options={"pose": (x0, y0, th0)})
    _, _, _, _, info = env.step(action)
    vl, vr = (s / 100 for s in WHEEL_SPEEDS_CM_S[action])
    v, w, dt = (vl + vr) / 2, (vr - vl) / 0.1, 0.1
    if w == 0:
        x, y = x0 + v * dt * math.cos(th0), y0 + v * dt * math.sin(th0)
    else:
        x = x0 + v / w * (math.sin(th0 + w * dt) - math.sin(th0))
        y = y0 - v / w * (math.cos(th0 + w * dt) - math.cos(th0))
    th = (th0 + w * dt + math.pi) % (2 * math.pi) - math.pi
    assert info["x"] == pytest.approx(x, abs=1e-12)
    assert info["y"] == pytest.approx(y, abs=1e-12)
    assert info["heading"] == pytest.approx(th, abs=1e-12)
    assert not info["collided"]


def test_wheel_noise_has_one_percent_std():
    world = build_world(RobotWorldConfig())
    rng = np.random.default_rng(3)
    turns = []
    for _ in range(3000):
        pose = np.array([0.0, 0.0, 0.0])
        robot_step(world, pose, 0, 2, rng)  # go straight, 30 cm/s per wheel
        turns.append(pose[2])
    expected = math.sqrt(2) * 0.01 * 0.3 / 0.1 * 0.1  # std of (vr - vl) / b * dt
    assert np.std(turns) == pytest.approx(expected, rel=0.1)
    assert abs(np.mean(turns)) < 3 * expected / math.sqrt(3000)


def overlap_violations(world, poses):
    """Amount by which the robot disc at each pose overlaps a wall or an obstacle (0 if none)."""
    r = world.robot_radius
    x, y = poses[:, 0], poses[:, 1]
    worst = np.maximum(np.abs(x), np.abs(y)) + r - world.half
    for x0, x1, y0, y1 in world.obstacles:
        dist = np.hypot(x - np.clip(x, x0, x1), y - np.clip(y, y0, y1))
        worst = np.maximum(worst, r - dist)
    return np.maximum(worst, 0.0)


@pytest.mark.parametrize("rule, n_steps", [("slide", 20000), ("stay", 8000)])
def test_long_random_walk_never_enters_walls_or_obstacles(rule, n_steps):
    world = build_world(RobotWorldConfig(collision_rule=rule))
    rng = np.random.default_rng(7)
    actions = rng.choice(5, size=n_steps, p=[0.1, 0.1, 0.6, 0.1, 0.1])
    pose = np.zeros(3)
    goal = robot_reset(world, rng, pose)
    poses = np.empty((n_steps, 3))
    collisions = 0
    for t, a in enumerate(actions):
        _, _, collided = robot_step(world, pose, goal, a, rng)
        collisions += collided
        poses[t] = pose
    assert overlap_violations(world, poses).max() <= 1e-12
    assert collisions > 100  # the walk really pressed against walls and obstacles
    assert np.abs(poses[:, :2]).max() > 1.0  # and really travelled
    assert np.abs(poses[:, 2]).max() <= math.pi


def test_slide_keeps_free_motion_and_stay_cancels_it():
    lim = 1.25 - 0.11
    for rule in ("slide", "stay"):
        env = make(collision_rule=rule, wheel_noise=0.0)
        env.reset(seed=0, options={"pose": (lim, 0.0, math.pi / 4)})  # against the east wall
        _, _, _, _, info = env.step(2)
        assert info["collided"]
        assert info["x"] == pytest.approx(lim, abs=1e-12)
        if rule == "slide":
            assert info["y"] == pytest.approx(0.03 * math.sin(math.pi / 4), abs=1e-12)
        else:
            assert info["y"] == 0.0
        # against the west face (x = 0.4) of the NE obstacle
        x0 = 0.4 - 0.11 - 1e-9
        env.reset(seed=0, options={"pose": (x0, 0.55, math.pi / 4)})
        _, _, _, _, info = env.step(2)
        assert info["collided"]
        assert info["x"] == pytest.approx(x0, abs=1e-8)
        assert info["y"] == pytest.approx(0.55 + (0.03 * math.sin(math.pi / 4) if rule == "slide" else 0.0))


# --- proximity, goal, observation ----------------------------------------------------------------------


def proximity(env, pose):
    env.reset(seed=0, options={"pose": pose})
    out = np.zeros(3)
    robot_proximity(env.world, env.pose, out)
    return out


def test_proximity_against_hand_computed_distances():
    env = make()
    r, rng = 0.11, 0.3
    # facing the east wall from 0.25 m (centre): rays at -30, 0, +30 deg
    centre = 0.25
    expected = [1 - (centre / math.cos(math.radians(30)) - r) / rng, 1 - (centre - r) / rng]
    np.testing.assert_allclose(
        proximity(env, (1.0, 0.0, 0.0)), [expected[0], expected[1], expected[0]], atol=1e-12
    )
    # facing the west face of the NE obstacle (x = 0.4) from 0.2 m
    side = 1 - (0.2 / math.cos(math.radians(30)) - r) / rng
    np.testing.assert_allclose(
        proximity(env, (0.2, 0.55, 0.0)), [side, 1 - (0.2 - r) / rng, side], atol=1e-12
    )
    np.testing.assert_array_equal(proximity(env, (0.0, 0.0, 0.0)), [0.0, 0.0, 0.0])  # all > 0.3 m
    assert proximity(env, (1.25 - r, 0.0, 0.0))[1] == pytest.approx(1.0)  # touching the wall


@pytest.mark.parametrize("head_distance, inside", [(0.499, True), (0.501, False)])
def test_goal_reached_by_head_position(head_distance, inside):
    world = build_world(RobotWorldConfig())
    s = head_distance + 0.11  # centre distance from the SW corner along the diagonal
    pose = np.array([-1.25 + s / math.sqrt(2), -1.25 + s / math.sqrt(2), -3 * math.pi / 4])
    assert robot_goal_reached(world, pose, SW) == inside
    pose[2] += math.pi  # turned away: the head is now farther than the centre
    assert not robot_goal_reached(world, pose, SW)


@pytest.mark.parametrize("head_before, reward", [(0.52, 1.0), (0.54, 0.0)])
def test_step_rewards_entering_the_correct_goal(head_before, reward):
    env = make(wheel_noise=0.0)
    s = head_before + 0.11
    pose = (-1.25 + s / math.sqrt(2), -1.25 + s / math.sqrt(2), -3 * math.pi / 4)
    env.reset(seed=0, options={"pose": pose, "goal": "SW"})
    _, r, terminated, truncated, info = env.step(2)  # 3 cm straight at the corner
    assert (r, terminated, truncated) == (reward, reward == 1.0, False)
    assert info["goal"] == "SW"
    # the same move into a corner that is not the goal gives nothing
    env.reset(seed=0, options={"pose": pose, "goal": "NE"})
    assert env.step(2)[1:3] == (0.0, False)


@pytest.mark.parametrize("n_goals", [1, 2, 3, 4])
def test_observation_layout(n_goals):
    env = make(n_goals=n_goals)
    size = 738 * (5 + n_goals) + 3
    assert env.observation_space.shape == (size,) and env.config.obs_size == size
    goal = GOAL_SETS[n_goals][-1]  # the last goal slot
    obs, info = env.reset(seed=1, options={"pose": (0.2, 0.55, 0.3), "goal": goal})
    assert obs.shape == (size,) and obs.dtype == np.float32 and env.observation_space.contains(obs)
    assert info["goal"] == CORNERS[goal]
    labels = env.camera_image()
    images = obs[:-3].reshape(5 + n_goals, 18, 41)
    for c in range(5 + n_goals):
        np.testing.assert_array_equal(images[c], (labels == c).astype(np.float32))
    assert images[0].any() and images[1:5].any() and images[4 + n_goals].any()
    assert not images[5 : 4 + n_goals].any()  # only the goal's upper channel is lit
    prox = np.zeros(3)
    robot_proximity(env.world, env.pose, prox)
    np.testing.assert_allclose(obs[-3:], prox, rtol=1e-6)
    assert prox[1] > 0
    idx, val = env.sparse_observation()
    assert np.all(np.diff(idx) > 0)
    dense = np.zeros(size)
    dense[idx] = val
    np.testing.assert_allclose(dense, obs, rtol=1e-6)
    assert np.all(val != 0)
    # sparse == dense along a trajectory too
    rng = np.random.default_rng(0)
    for _ in range(30):
        obs = env.step(int(rng.integers(5)))[0]
        idx, val = env.sparse_observation()
        dense = np.zeros(size, dtype=np.float32)
        dense[idx] = val
        np.testing.assert_array_equal(dense, obs)


def test_reset_draws_start_areas_headings_and_goals():
    world = build_world(RobotWorldConfig(n_goals=3))
    rng = np.random.default_rng(0)
    pose = np.zeros(3)
    goals, areas = set(), set()
    for _ in range(400):
        goals.add(int(robot_reset(world, rng, pose)))
        x, y = pose[0], pose[1]
        inside = [a[0] <= x <= a[1] and a[2] <= y <= a[3] for a in world.start_areas]
        assert sum(inside) == 1
        areas.add(inside.index(True))
        assert -math.pi <= pose[2] < math.pi
    assert goals == {SW, NE, NW} and areas == {0, 1, 2, 3}


def test_same_seed_same_observations():
    actions = np.random.default_rng(5).integers(5, size=60)

    def run(seed):
        env = make()
        out = [env.reset(seed=seed)[0]]
        out += [env.step(int(a))[0] for a in actions]
        return np.array(out)

    np.testing.assert_array_equal(run(11), run(11))
    assert not np.array_equal(run(11), run(12))


def test_kernel_stream_is_numpys():
    world = build_world(RobotWorldConfig())
    rng_a, rng_b = np.random.default_rng(9), np.random.default_rng(9)
    robot_reset(world, rng_a, np.zeros(3))
    rng_b.integers(0, 4), rng_b.random(), rng_b.random(), rng_b.random(), rng_b.integers(0, 4)
    assert rng_a.random() == rng_b.random()


# --- validation ------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "kwargs, name",
    [
        ({"n_goals": 0}, "n_goals"),
        ({"n_goals": 5}, "n_goals"),
        ({"n_goals": 2.0}, "n_goals"),
        ({"goal_radius": -0.5}, "goal_radius"),
        ({"landmark_radius": -0.1}, "landmark_radius"),
        ({"arena_size": 0}, "arena_size"),
        ({"dt": 0.0}, "dt"),
        ({"wheel_noise": -0.01}, "wheel_noise"),
        ({"collision_rule": "bounce"}, "collision_rule"),
        ({"obstacles": ((1.2, 0.0, 0.3),)}, "obstacles"),
        ({"obstacles": ((0.0, 0.0, -0.3),)}, "obstacles"),
        ({"obstacles": ((0.0, -0.85, 0.1),)}, "obstacles"),  # on the S starting area
        ({"obstacles": ((0.0, 0.0, 0.01),) * 257}, "obstacles"),  # more than MAX_OBSTACLES
        ({"proximity_range": float("nan")}, "proximity_range"),
        ({"landmark_height": 0.2}, "landmark_height"),
    ],
)
def test_bad_kwargs_raise_value_error_naming_the_parameter(kwargs, name):
    with pytest.raises(ValueError, match=name):
        gym.make(ENV_ID, **kwargs)


def test_unknown_kwarg_and_bad_render_mode():
    with pytest.raises(TypeError, match="n_goal"):
        gym.make(ENV_ID, n_goal=2)
    with pytest.raises(ValueError, match="render_mode"):
        VisualNavigationEnv(render_mode="human")


@pytest.mark.parametrize("action", [5, -1, 2.0, "left", None, True])
def test_bad_action_raises(action):
    env = make()
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"action.*Discrete\(5\)"):
        env.step(action)


def test_numpy_integer_actions_are_accepted():
    env = make()
    env.reset(seed=0)
    env.step(np.int64(2))
    env.step(np.array(3))


@pytest.mark.parametrize(
    "options, match",
    [
        ({"goal": "NE"}, "goal set"),  # n_goals = 1 has only SW
        ({"goal": 7}, "corner"),
        ({"pose": (1.2, 0.0, 0.0)}, "arena"),
        ({"pose": (0.55, 0.55, 0.0)}, "obstacle"),
        ({"pose": (0.0, 0.0)}, "pose"),
        ({"start": 1}, "unknown"),
    ],
)
def test_bad_reset_options(options, match):
    env = make(n_goals=1)
    with pytest.raises(ValueError, match=match):
        env.reset(seed=0, options=options)


@pytest.mark.parametrize("n_goals", [1, 4])
@pytest.mark.parametrize("render_mode", [None, "rgb_array"])
def test_check_env_passes_without_warnings(n_goals, render_mode):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(gym.make(ENV_ID, n_goals=n_goals, render_mode=render_mode).unwrapped)


# --- rendering -----------------------------------------------------------------------------------------


def test_rgb_array_render():
    env = make(render_mode="rgb_array")
    env.reset(seed=0, options={"pose": (-0.3, -0.3, math.pi / 4), "goal": "NE"})
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    assert frame.shape[1] > frame.shape[0]  # arena on the left, camera on the right
    purple = np.all(frame == (128, 0, 160), axis=2)
    right = purple[:, frame.shape[0] :]
    assert purple[:, : frame.shape[0]].sum() > 1000  # obstacles in the arena
    labels = env.camera_image()
    assert right.sum() == (labels == 0).sum() * 64  # camera pixels x 8 x 8
    with pytest.warns(UserWarning, match="render_mode"):
        assert make().render() is None


def test_gif_helpers(tmp_path):
    env = gym.make(ENV_ID, render_mode="rgb_array")
    result = record_episode(env, lambda obs: 4, tmp_path / "ep.gif", seed=3, max_steps=6)
    assert result["steps"] == 6 and not result["terminated"]
    with Image.open(tmp_path / "ep.gif") as gif:
        assert gif.n_frames == 7  # the reset frame and one per step
        assert gif.size == env.render().shape[1::-1]
    frames = [np.full((10, 12, 3), k * 40, dtype=np.uint8) for k in range(4)]
    save_episode_animation(frames, tmp_path / "grey.gif", fps=5)
    with Image.open(tmp_path / "grey.gif") as gif:
        assert gif.n_frames == 4 and gif.info["duration"] == 200
    with pytest.raises(ValueError, match="gif"):
        save_episode_animation(frames, tmp_path / "x.avi")
    with pytest.raises(ValueError, match="rgb_array"):
        record_episode(gym.make(ENV_ID), lambda obs: 0, tmp_path / "no.gif")
    try:
        import imageio  # noqa: F401
    except ImportError:
        with pytest.raises(ImportError, match="imageio"):
            save_episode_animation(frames, tmp_path / "x.mp4")


def test_kernels_agree_with_env_state():
    env = make()
    env.reset(seed=4)
    idx = np.zeros(env.world.obs_size, dtype=np.int64)
    val = np.zeros(env.world.obs_size)
    n = robot_observe(env.world, env.pose.copy(), env.goal, idx, val)
    labels = np.zeros((18, 41), dtype=np.int8)
    robot_camera(env.world, env.pose, env.goal, labels)
    assert n == (labels >= 0).sum() + (idx[:n] >= 9 * CAMERA_PIXELS).sum()
    np.testing.assert_array_equal(env.sparse_observation()[0], idx[:n])
