"""The digit floor's compiled loop (section 2.4): its compiled environment and the operations of
:mod:`ferl.engine.loop` on it.

It reads the environment's own tables, images and random generator (``DigitFloorEnv``) and calls the same
compiled pieces that its Gymnasium interface uses (``floor_step``, ``draw_episode_images``), so a run here
gives exactly the episodes of ``SarsaLambda.learn`` on the same seeds, only without Python in the loop. The
states are binary images, and each reports its floor cell as its key, so the learner may keep the input
layer's traces per state (``ferl.agents.image_traces``, chosen by ``ferl.engine.runner``).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ferl.compiled import kernel
from ferl.engine import loop
from ferl.envs.digit_floor import START_DIGIT, draw_episode_images, floor_step

#: The task's own per-episode records (rows of ``loop.Records.task``): none.
RECORD_KEYS: tuple[str, ...] = ()


class DigitFloorLoop(NamedTuple):
    """The compiled environment: the arrays of a reset ``DigitFloorEnv`` (shared, not copied) and its cell.

    ``next_state``: int64 (9, 4), ``reward_table``: float64 (9, 4), ``terminal_table``: bool (9, 4), the
    floor's tables by [cell, action] (cell = digit - 1); ``active_idx``: int64 (9, n, 784) and
    ``active_count``: int64 (9, n), the active pixels of each of the n images of every cell; ``choice``:
    int64 (9,), the episode's image of each cell; ``rng``: the environment's ``numpy.random.Generator``;
    ``ones``: float64 (784,), the value of every active pixel; ``cell``: int64 (1,), the current cell.
    """

    next_state: np.ndarray
    reward_table: np.ndarray
    terminal_table: np.ndarray
    active_idx: np.ndarray
    active_count: np.ndarray
    choice: np.ndarray
    rng: np.random.Generator
    ones: np.ndarray
    cell: np.ndarray


def compiled_env(base) -> DigitFloorLoop:
    """The :class:`DigitFloorLoop` of the (reset) ``DigitFloorEnv`` ``base``, over its own arrays."""
    n_pixels = base.active_idx.shape[2]
    return DigitFloorLoop(base.next_state, base.reward_table, base.terminal_table, base.active_idx,
                          base.active_count, base.choice, base.np_random, np.ones(n_pixels),
                          np.array([base.state], dtype=np.int64))  # fmt: skip


def state_keys(base) -> int:
    """How many keys :func:`observe` gives: one per floor cell (for ``ferl.agents.image_traces``)."""
    return base.active_idx.shape[0]


@kernel(inline="always")
def reset(env, draw):
    """Back to "1"; with ``draw``, one of the images of every cell drawn for the episode (as ``reset``)."""
    if draw:
        draw_episode_images(env.rng, env.active_idx.shape[1], env.choice)
    env.cell[0] = START_DIGIT - 1


@kernel(inline="always")
def observe(env):
    """The current cell's image: its active pixels (a view of ``active_idx``), all of value 1."""
    cell = env.cell[0]
    image = env.choice[cell]
    return cell, env.active_idx[cell, image], env.ones, env.active_count[cell, image]


@kernel(inline="always")
def step(env, action):
    """One move on the floor (``floor_step``)."""
    cell, reward, terminated = floor_step(env.next_state, env.reward_table, env.terminal_table, env.cell[0],
                                          action)  # fmt: skip
    env.cell[0] = cell
    return reward, terminated


@kernel(inline="always")
def record(env, records, e):
    """Nothing: the floor has no records of its own."""


loop.register(DigitFloorLoop, env_reset=reset, env_observe=observe, env_step=step, env_record=record)


@kernel
def run_digit_floor(m, tr, env, schedule, scratch, chunk, records):
    """:func:`ferl.engine.loop.run_episodes` on the digit floor (its own machine code)."""
    return loop.run_episodes(m, tr, env, schedule, scratch, chunk, records)


def run_chunk(agent, env, traces, first_episode, n, reset_first, max_steps):
    """``n`` episodes of ``agent`` (with ``traces``) on the reset digit floor ``env`` from episode
    ``first_episode``: ``(done, records)`` (``ferl.engine.loop.drive``)."""
    chunk = loop.Chunk(first_episode, n, reset_first, max_steps)
    return loop.drive(run_digit_floor, agent, traces, compiled_env(env.unwrapped), chunk, RECORD_KEYS)
