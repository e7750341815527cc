"""The robot's sensors (section 2.5) as compiled kernels: the camera's binary images and the proximity values.

Pure functions of a :class:`~ferl.envs.robot_arena.World` and a pose; the observation is written sparse,
as the learner takes it. Gathered with the rest of the world in ``ferl.envs.robot_world``:

- ``robot_camera(world, pose, goal, labels)``
- ``robot_proximity(world, pose, out)``
- ``robot_observe(world, pose, goal, obs_idx, obs_val) -> nnz``
"""

from __future__ import annotations

import math

import numpy as np

from ferl.compiled import jit, kernel
from ferl.envs.robot_arena import CAMERA_COLUMNS, CAMERA_PIXELS, CAMERA_ROWS, N_FIXED_CHANNELS, PIXEL_DEG
from ferl.envs.robot_motion import wrap_angle

_PIX = math.radians(PIXEL_DEG)
_INF = np.inf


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
        c = wrap_angle(math.atan2(dy, dx) - th)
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
                delta = wrap_angle(math.atan2(cy - y, cx - x) - cb)
                mn = min(mn, delta)
                mx = max(mx, delta)
        c = wrap_angle(cb - th)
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
