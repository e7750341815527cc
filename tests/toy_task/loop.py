"""The chain's compiled loop (the recipe of ARCHITECTURE.md): its compiled environment and the four
operations of ``ferl.engine.loop`` on it, over the dynamics of ``chain.py`` (``chain_step``)."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ferl.compiled import kernel
from ferl.engine import loop
from toy_task.chain import chain_step

#: The task's own per-episode records (rows of ``loop.Records.task``): none.
RECORD_KEYS: tuple[str, ...] = ()


class ChainLoop(NamedTuple):
    """``length``: int64 (1,); ``state``: int64 (1,), the current state; ``idx``: int64 (1,), the one
    active input; ``ones``: float64 (1,), its value."""

    length: np.ndarray
    state: np.ndarray
    idx: np.ndarray
    ones: np.ndarray


def compiled_env(base) -> ChainLoop:
    return ChainLoop(np.array([base.length]), np.array([base.state]), np.zeros(1, np.int64), np.ones(1))


@kernel(inline="always")
def reset(env, draw):
    env.state[0] = 0


@kernel(inline="always")
def observe(env):
    env.idx[0] = env.state[0]
    return -1, env.idx, env.ones, 1


@kernel(inline="always")
def step(env, action):
    env.state[0], reward, terminated = chain_step(env.length[0], env.state[0], action)
    return reward, terminated


@kernel(inline="always")
def record(env, records, e):
    """Nothing: the chain has no records of its own."""


loop.register(ChainLoop, env_reset=reset, env_observe=observe, env_step=step, env_record=record)


@kernel
def run_chain(m, tr, env, schedule, scratch, chunk, records):
    return loop.run_episodes(m, tr, env, schedule, scratch, chunk, records)


def run_chunk(agent, env, traces, first_episode, n, reset_first, max_steps):
    chunk = loop.Chunk(first_episode, n, reset_first, max_steps)
    return loop.drive(run_chain, agent, traces, compiled_env(env.unwrapped), chunk, RECORD_KEYS)
