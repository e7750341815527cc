"""The one compiled episode loop of every task, and the four operations through which it runs a task.

:func:`run_episodes` is the skeleton of section 2 for any task: per episode the temperature of eq. 14, a
reset, the first softmax action (eq. 13), then ``sarsa_step`` (eq. 1-3 / 7-10) after every environment step
until the episode terminates or reaches the step limit, and the episode's records. It knows no task. Each
task's compiled-loop module (``ferl.engine.loops.*``, named by ``ferl.tasks.Task.loop``) defines its
*compiled environment*, a ``NamedTuple`` of the environment's arrays, random generator and state (each
class its own Numba type), and registers four kernels for it with :func:`register`:

``env_reset(env, draw)``
    Start an episode: with ``draw`` False the environment was just reset in Python (its state is drawn),
    otherwise draw it anew from the environment's own random stream, as its ``reset`` would.
``env_observe(env) -> (key, idx, val, nnz)``
    The current state, sparse: ``idx[:nnz]`` (int64) and ``val[:nnz]`` (float64) are its nonzero inputs.
    ``key`` (int) names the state for the per-state traces of ``ferl.agents.image_traces`` (the digit
    floor's cell), or is -1 where the task has none (the row traces ignore it).
``env_step(env, action) -> (reward, terminated)``
    One step of the environment's dynamics, in place.
``env_record(env, records, e)``
    Write the task's own records of episode ``e`` into the rows of ``records.task`` (the module's
    ``RECORD_KEYS``, ``ferl.tasks.Task.record_keys``).

The loop calls the generic functions below; Numba resolves them at compile time from the type of ``env``,
as ``ferl.approximators.protocol`` resolves a method's kernels from its kernel model, so every task gets its
own machine code and no run-time switch. Without the JIT (``NUMBA_DISABLE_JIT=1``) they dispatch on
``type(env)`` in Python. The arguments are bundled in NamedTuples (the learner's ``Schedule`` and
``Scratch`` of ``ferl.agents.sarsa``, :class:`Chunk` and :class:`Records` here), which Numba passes as
plain structs at no cost.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import NamedTuple

import numpy as np
from numba.extending import overload

from ferl.agents import traces as tr_
from ferl.agents.sarsa import sarsa_step, select_action, temperature
from ferl.compiled import kernel

OPERATIONS = ("env_reset", "env_observe", "env_step", "env_record")

_KERNELS: dict[type, dict[str, Callable]] = {}


class Chunk(NamedTuple):
    """Which episodes a call of the loop runs: ``first_episode`` (int, the index i of eq. 14 of the first),
    ``n_episodes`` (int), ``reset_first`` (bool: False when the environment was just reset, its first
    episode's state already drawn) and ``max_steps`` (int, the step limit of an episode)."""

    first_episode: int
    n_episodes: int
    reset_first: bool
    max_steps: int


class Records(NamedTuple):
    """The per-episode records the loop writes, one entry per episode of the chunk (n episodes).

    ``reward``: float64 (n,), the sum of the episode's rewards; ``steps``: int64 (n,), its steps; ``tau``:
    float64 (n,), its temperature (eq. 14); ``task``: int64 (len(RECORD_KEYS), n), the task's own records
    (codes and counts, written by ``env_record``; no rows for a task without any).
    """

    reward: np.ndarray
    steps: np.ndarray
    tau: np.ndarray
    task: np.ndarray


def empty_records(n: int, n_task_keys: int) -> Records:
    """:class:`Records` of zeros for ``n`` episodes and ``n_task_keys`` task records."""
    task = np.zeros((n_task_keys, n), dtype=np.int64)
    return Records(np.zeros(n), np.zeros(n, dtype=np.int64), np.zeros(n), task)


def register(env_class: type, **kernels: Callable) -> None:
    """Make ``kernels`` (one per name of :data:`OPERATIONS`) the operations of the compiled environment
    class ``env_class``."""
    missing = sorted(set(OPERATIONS) - set(kernels))
    extra = sorted(set(kernels) - set(OPERATIONS))
    if missing or extra:
        raise TypeError(f"register({env_class.__name__}): missing {missing}, unknown {extra}")
    _KERNELS[env_class] = dict(kernels)


def registered(env_class: type) -> bool:
    return env_class in _KERNELS


def _kernel_of(env_type, name):
    """The kernel ``name`` registered for the Numba type ``env_type``, or None (not a compiled env)."""
    ops = _KERNELS.get(getattr(env_type, "instance_class", None))
    return None if ops is None else ops[name]


def env_reset(env, draw):
    return _KERNELS[type(env)]["env_reset"](env, draw)


def env_observe(env):
    return _KERNELS[type(env)]["env_observe"](env)


def env_step(env, action):
    return _KERNELS[type(env)]["env_step"](env, action)


def env_record(env, records, e):
    return _KERNELS[type(env)]["env_record"](env, records, e)


@overload(env_reset, inline="always")
def _env_reset(env, draw):
    f = _kernel_of(env, "env_reset")
    return None if f is None else (lambda env, draw: f(env, draw))


@overload(env_observe, inline="always")
def _env_observe(env):
    f = _kernel_of(env, "env_observe")
    return None if f is None else (lambda env: f(env))


@overload(env_step, inline="always")
def _env_step(env, action):
    f = _kernel_of(env, "env_step")
    return None if f is None else (lambda env, action: f(env, action))


@overload(env_record, inline="always")
def _env_record(env, records, e):
    f = _kernel_of(env, "env_record")
    return None if f is None else (lambda env, records, e: f(env, records, e))


@kernel(inline="always")
def run_episodes(m, tr, env, schedule, scratch, chunk, records):
    """Run ``chunk.n_episodes`` learning episodes on the compiled environment ``env``; returns how many
    finished (fewer when learning diverged: a non-finite Q or TD error stops the loop in that episode).

    ``m`` is the approximator's kernel model (``ferl.approximators.protocol``), ``tr`` the learner's traces
    (``ferl.agents.traces``), ``schedule`` and ``scratch`` the learner's ``Schedule`` and ``Scratch``
    (``ferl.agents.sarsa``), ``chunk`` a :class:`Chunk` and ``records`` the :class:`Records` written.
    The order of the calls is that of ``SarsaLambda.run_episode`` on the Gymnasium environment, so both
    draw the same random numbers and give the same episodes. Inlined into each task's compiled entry (its
    own machine code, named after the task, e.g. ``run_digit_floor``).
    """
    for e in range(chunk.n_episodes):
        tau = temperature(schedule.tau0, schedule.tauk, chunk.first_episode + e)  # eq. 14
        env_reset(env, e > 0 or chunk.reset_first)
        key, idx, val, nnz = env_observe(env)
        tr_.declare(tr, key)  # the key of the state summed next (ferl.agents.image_traces; rows: nothing)
        action = select_action(m, tr, idx, val, nnz, tau, scratch.rng, scratch.work, scratch.q)
        if action < 0:
            return e
        total = 0.0
        steps = 0
        while True:
            reward, terminated = env_step(env, action)
            steps += 1
            total += reward
            key, nidx, nval, nnnz = env_observe(env)  # the learner keeps its own copy of s_t
            tr_.declare(tr, key)
            next_action, delta = sarsa_step(
                m, tr, action, reward, terminated, nidx, nval, nnnz, schedule, tau, scratch
            )
            if not math.isfinite(delta):
                tr_.fold(tr, True)
                return e
            if terminated or steps >= chunk.max_steps:
                break
            action = next_action
        tr_.fold(tr, True)
        records.reward[e] = total
        records.steps[e] = steps
        records.tau[e] = tau
        env_record(env, records, e)
    return chunk.n_episodes


def drive(entry, agent, traces, env, chunk: Chunk, record_keys: tuple[str, ...]):
    """Run ``chunk`` through the task's compiled ``entry`` (a kernel that calls :func:`run_episodes`) on the
    compiled environment ``env`` with ``agent``'s learner and ``traces``; returns ``(done, records)``,
    ``records`` a dict of the arrays of :class:`Records` by name (the task's own by ``record_keys``), each
    as long as the chunk (only the first ``done`` entries written)."""
    out = empty_records(chunk.n_episodes, len(record_keys))
    model = agent.approximator.kernel_model()
    done = entry(model, traces, env, agent.schedule(), agent.scratch(), chunk, out)
    records = {"reward": out.reward, "steps": out.steps, "tau": out.tau}
    records.update(zip(record_keys, out.task, strict=True))
    return int(done), records
