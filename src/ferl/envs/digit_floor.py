"""The digit floor gridworld of Elfwing, Uchibe & Doya (2013), section 2.4 and Figure 2.

## Description
A 3x3 floor whose nine states are shown to the agent as images of handwritten digits. The digits are laid
out column by column, so that the paper's optimal path 1-2-3-6-9-8-7-4-5 takes the actions
S, S, E, E, N, N, W, S::

    1 | 4   7          (a wall stands between 1 and 4)
    2   5   8
    3   6   9

The agent starts on "1" and must reach the absorbing goal "5" by going counter-clockwise round the floor,
entering "5" from "4". For each state 20 different images are drawn from the first 1000 MNIST training
images (see ``ferl.data.mnist``), and at each reset one of the 20 is drawn per state and kept for the episode.

## Action Space
``Discrete(4)``: 0 North, 1 East, 2 South, 3 West, each moving one cell.

## Observation Space
``MultiBinary(784)``: the current state's 28x28 image, binarised (grey value >= 128 -> 1), flattened
row-major. About 104 of the 784 pixels are on.

## Rewards
+1 for entering "5" from "4"; -0.01 for entering "5" from "2", "6" or "8" (premature); 0 for every other
move, including a move into a wall, which leaves the agent where it was.

## Starting State
Always state "1", with a fresh draw of the nine episode images.

## Episode End
Terminated when the agent enters "5". Truncated after 1000 steps (``max_episode_steps=1000`` of the
registration, through Gymnasium's ``TimeLimit``).

## Arguments
- ``render_mode``: ``None``, ``"rgb_array"`` (the floor with the episode's digit images, the agent's cell
  framed in red, walls in purple) or ``"ansi"`` (a text grid).
- ``images_per_state=20``: images drawn per digit for each environment seed (paper: 20).
- ``mnist_path=None``: MNIST files to draw from (IDX pair or ``mnist.npz``); default ``$FERL_MNIST``, else
  the paper's pool, the first 1000 MNIST training images, shipped with ferl (see ``ferl.data.mnist``).
- ``goal_reward=1.0``, ``premature_reward=-0.01``: the two nonzero rewards of Figure 2.

The transition tables and the step function are compiled (Numba) and shared with ``ferl.engine``, which runs
whole learning runs on an environment's own arrays and random generator.

## Version History
- v0: first version.
"""

from __future__ import annotations

import os

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from ferl.compiled import jit
from ferl.data.mnist import binarize, load_digit_pool

N_STATES = 9
N_ACTIONS = 4
NORTH, EAST, SOUTH, WEST = 0, 1, 2, 3
ACTION_NAMES = ("N", "E", "S", "W")
START_DIGIT = 1
GOAL_DIGIT = 5
#: (column, row) of each digit on the floor; row 0 is the north row.
DIGIT_POSITION = {d: ((d - 1) // 3, (d - 1) % 3) for d in range(1, 10)}
#: Walls inside the floor, as unordered pairs of digits.
INNER_WALLS = frozenset({frozenset({1, 4})})
#: The optimal action of each non-goal state (section 3.1, Figure 6 grouping).
OPTIMAL_ACTION = {1: SOUTH, 2: SOUTH, 3: EAST, 4: SOUTH, 6: EAST, 7: WEST, 8: NORTH, 9: NORTH}
#: Steps to the goal along the optimal path from each non-goal state.
STEPS_TO_GOAL = {1: 8, 2: 7, 3: 6, 6: 5, 9: 4, 8: 3, 7: 2, 4: 1}
_MOVES = {NORTH: (0, -1), EAST: (1, 0), SOUTH: (0, 1), WEST: (-1, 0)}
IMAGE_SIDE = 28
N_PIXELS = IMAGE_SIDE * IMAGE_SIDE


def neighbour(digit, action):
    """The digit reached by ``action`` from ``digit``, or ``digit`` itself when a wall is in the way."""
    col, row = DIGIT_POSITION[digit]
    dc, dr = _MOVES[action]
    col, row = col + dc, row + dr
    if not (0 <= col < 3 and 0 <= row < 3):
        return digit
    target = 3 * col + row + 1
    if frozenset({digit, target}) in INNER_WALLS:
        return digit
    return target


def build_floor_tables(goal_reward=1.0, premature_reward=-0.01):
    """Transition, reward and termination tables, indexed [state, action] with state = digit - 1."""
    next_state = np.zeros((N_STATES, N_ACTIONS), dtype=np.int64)
    reward = np.zeros((N_STATES, N_ACTIONS))
    terminal = np.zeros((N_STATES, N_ACTIONS), dtype=np.bool_)
    for digit in range(1, 10):
        for action in range(N_ACTIONS):
            target = neighbour(digit, action)
            next_state[digit - 1, action] = target - 1
            if target == GOAL_DIGIT and digit != GOAL_DIGIT:
                terminal[digit - 1, action] = True
                reward[digit - 1, action] = goal_reward if digit == 4 else premature_reward
    return next_state, reward, terminal


@jit
def floor_step(next_state, reward, terminal, state, action):
    """One move on the floor: ``(next state, reward, terminated)``."""
    return next_state[state, action], reward[state, action], terminal[state, action]


@jit
def draw_episode_images(rng, n_images, choice):
    """At each reset, one of the ``n_images`` images of every state, for the whole episode."""
    for s in range(choice.shape[0]):
        choice[s] = rng.integers(0, n_images)


def draw_image_sets(rng, pool, n_images):
    """``n_images`` different binarised images per digit 1..9 from the pool: (9, n_images, 784) uint8."""
    images = np.zeros((N_STATES, n_images, N_PIXELS), dtype=np.uint8)
    for digit in range(1, 10):
        candidates = pool.for_digit(digit)
        if len(candidates) < n_images:
            raise ValueError(
                f"images_per_state={n_images} but the MNIST pool has only {len(candidates)} "
                f"images of digit {digit}"
            )
        chosen = rng.choice(len(candidates), size=n_images, replace=False)
        images[digit - 1] = binarize(candidates[chosen]).reshape(n_images, N_PIXELS)
    return images


def sparse_images(images):
    """Active-pixel lists of every image: ``(indices (9, n, 784) int64, counts (9, n) int64)``."""
    n_states, n_images, n_pixels = images.shape
    active = np.zeros((n_states, n_images, n_pixels), dtype=np.int64)
    counts = np.zeros((n_states, n_images), dtype=np.int64)
    for s in range(n_states):
        for j in range(n_images):
            on = np.flatnonzero(images[s, j])
            active[s, j, : on.size] = on
            counts[s, j] = on.size
    return active, counts


class DigitFloorEnv(gym.Env):
    """The digit floor gridworld (section 2.4); see the module docstring."""

    metadata = {"render_modes": ["rgb_array", "ansi"], "render_fps": 4}

    def __init__(
        self,
        render_mode: str | None = None,
        images_per_state: int = 20,
        mnist_path: str | os.PathLike | None = None,
        goal_reward: float = 1.0,
        premature_reward: float = -0.01,
    ) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}"
            )
        if (
            isinstance(images_per_state, bool)
            or not isinstance(images_per_state, int | np.integer)
            or images_per_state < 1
        ):
            raise ValueError(f"images_per_state must be a positive integer, got {images_per_state!r}")
        for name, value in (("goal_reward", goal_reward), ("premature_reward", premature_reward)):
            if not isinstance(value, int | float) or not np.isfinite(value):
                raise ValueError(f"{name} must be a finite number, got {value!r}")
        self.render_mode = render_mode
        self.images_per_state = int(images_per_state)
        self.pool = load_digit_pool(mnist_path)
        self.next_state, self.reward_table, self.terminal_table = build_floor_tables(
            float(goal_reward), float(premature_reward)
        )
        self.observation_space = spaces.MultiBinary(N_PIXELS)
        self.action_space = spaces.Discrete(N_ACTIONS)
        self.images = None  # (9, n, 784) uint8, drawn at the first reset and at each seeded reset
        self.active_idx = None
        self.active_count = None
        self.choice = np.zeros(N_STATES, dtype=np.int64)  # this episode's image of each state
        self.state = START_DIGIT - 1

    @property
    def data_source(self) -> str:
        """Where the digit images come from (the shipped first 1000 MNIST training images, or given files)."""
        return self.pool.source

    def _obs(self):
        return self.images[self.state, self.choice[self.state]].astype(np.int8)

    def _info(self):
        return {"digit": self.state + 1, "image": int(self.choice[self.state])}

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        if seed is not None or self.images is None:
            self.images = draw_image_sets(self.np_random, self.pool, self.images_per_state)
            self.active_idx, self.active_count = sparse_images(self.images)
        draw_episode_images(self.np_random, self.images_per_state, self.choice)
        self.state = START_DIGIT - 1
        return self._obs(), self._info()

    def step(self, action: int) -> tuple[np.ndarray, float, bool, bool, dict]:
        if self.images is None:
            raise RuntimeError("call reset() before step()")
        if not self.action_space.contains(action):
            raise ValueError(f"action must be in {self.action_space} (0=N, 1=E, 2=S, 3=W), got {action!r}")
        state, reward, terminated = floor_step(
            self.next_state, self.reward_table, self.terminal_table, self.state, int(action)
        )
        self.state = int(state)
        return self._obs(), float(reward), bool(terminated), False, self._info()

    def render(self) -> np.ndarray | str | None:
        if self.render_mode == "ansi":
            return self._render_ansi()
        if self.render_mode == "rgb_array":
            return self._render_rgb()
        return None

    def _render_ansi(self):
        lines = []
        for row in range(3):
            cells = []
            for col in range(3):
                digit = 3 * col + row + 1
                cells.append(f"[{digit}]" if digit - 1 == self.state else f" {digit} ")
            lines.append(cells[0] + ("|" if row == 0 else " ") + cells[1] + " " + cells[2])
        return "\n".join(lines) + "\n"

    def _render_rgb(self, zoom=3, border=6):
        cell = IMAGE_SIDE * zoom
        size = 3 * cell + 4 * border
        frame = np.full((size, size, 3), 255, dtype=np.uint8)
        purple = np.array([128, 0, 160], dtype=np.uint8)
        frame[:border], frame[-border:], frame[:, :border], frame[:, -border:] = (purple,) * 4
        for digit in range(1, 10):
            col, row = DIGIT_POSITION[digit]
            y0, x0 = border + row * (cell + border), border + col * (cell + border)
            image = self.images[digit - 1, self.choice[digit - 1]].reshape(IMAGE_SIDE, IMAGE_SIDE)
            big = np.kron(image, np.ones((zoom, zoom), dtype=np.uint8)).astype(bool)
            block = np.full((cell, cell, 3), 235, dtype=np.uint8)
            block[big] = (0, 0, 0)
            if digit == GOAL_DIGIT:
                block[~big] = (200, 240, 200)
            frame[y0 : y0 + cell, x0 : x0 + cell] = block
            if digit - 1 == self.state:
                red = np.array([220, 30, 30], dtype=np.uint8)
                t = 2 * zoom
                frame[y0 : y0 + t, x0 : x0 + cell] = red
                frame[y0 + cell - t : y0 + cell, x0 : x0 + cell] = red
                frame[y0 : y0 + cell, x0 : x0 + t] = red
                frame[y0 : y0 + cell, x0 + cell - t : x0 + cell] = red
        # The wall between 1 (west column, top) and 4 (middle column, top).
        x_wall = border + cell
        frame[border : border + cell + border, x_wall : x_wall + border] = purple
        return frame
