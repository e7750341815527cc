"""Chunked driver of the compiled loops, with progress callbacks and divergence reporting."""

from __future__ import annotations

import numpy as np

from ferl.agents.sarsa import DivergedError, SarsaLambda, kernel_params
from ferl.engine.digit_floor import run_digit_floor
from ferl.envs.digit_floor import DigitFloorEnv


def _max_steps(env, default):
    spec = getattr(env, "spec", None)
    steps = getattr(spec, "max_episode_steps", None)
    return int(steps) if steps else default


def _digit_floor_chunk(agent, env, first_episode, n, draw_first, max_steps):
    base = env.unwrapped
    a = agent.approximator
    out_reward = np.zeros(n)
    out_steps = np.zeros(n, dtype=np.int64)
    out_tau = np.zeros(n)
    done = run_digit_floor(
        a.kind, *kernel_params(a), a.scale, agent.traces,
        base.next_state, base.reward_table, base.terminal_table, base.active_idx, base.active_count,
        base.choice, base.np_random, max_steps,
        agent.gamma, agent.lam, agent.alpha, agent.tau0, agent.tauk, first_episode, n, draw_first,
        agent.rng, agent._work, agent._q, out_reward, out_steps, out_tau,
    )  # fmt: skip
    return done, out_reward[:done], out_steps[:done], out_tau[:done]


def run(agent: SarsaLambda, env, n_episodes, *, seed=None, chunk=1000, on_chunk=None):
    """Learn for ``n_episodes`` episodes; returns ``{"episode", "reward", "steps", "tau"}`` arrays.

    ``seed`` seeds the environment's first reset (as ``SarsaLambda.learn`` does). ``on_chunk(records)`` is
    called after every ``chunk`` episodes with the arrays so far, for progress displays. Raises
    :class:`DivergedError` when Q becomes NaN or infinite; the episodes before it are in its ``records``.
    """
    if isinstance(n_episodes, bool) or not isinstance(n_episodes, int) or n_episodes < 0:
        raise ValueError(f"n_episodes must be an integer >= 0, got {n_episodes!r}")
    parts = {"episode": [], "reward": [], "steps": [], "tau": []}

    def records():
        return {k: np.concatenate(v) if v else np.zeros(0) for k, v in parts.items()}

    if not isinstance(env.unwrapped, DigitFloorEnv):
        out = agent.learn(env, n_episodes, seed=seed)
        return {k: np.array([r[k] for r in out]) for k in parts}

    max_steps = _max_steps(env, 1000)
    done_total = 0
    while done_total < n_episodes:
        n = min(chunk, n_episodes - done_total)
        draw_first = done_total > 0 or seed is None
        if done_total == 0:
            env.reset(seed=seed)
            draw_first = False
        first = agent.episodes_done
        done, reward, steps, tau = _digit_floor_chunk(agent, env, first, n, draw_first, max_steps)
        parts["episode"].append(np.arange(first, first + done))
        parts["reward"].append(reward)
        parts["steps"].append(steps)
        parts["tau"].append(tau)
        agent.episodes_done += done
        done_total += done
        if on_chunk is not None:
            on_chunk(records())
        if done < n:
            err = DivergedError(agent.episodes_done)
            err.records = records()
            raise err
    return records()
