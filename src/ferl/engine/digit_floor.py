"""The compiled learning loop for the digit floor: whole episodes of environment, policy and learning.

It reads the environment's own tables, images and random generator (``DigitFloorEnv``) and calls the
same compiled pieces that the Gymnasium interface and :class:`ferl.agents.SarsaLambda` use
(``floor_step``, ``draw_episode_images``, ``select_action``, ``sarsa_step``), in the same order, so a run
here gives exactly the episodes of ``SarsaLambda.learn`` on the same seeds, only without Python in the loop.
"""

from __future__ import annotations

import math

from ferl.agents import traces as tr_
from ferl.agents.sarsa import sarsa_step, select_action, temperature
from ferl.compiled import kernel
from ferl.envs.digit_floor import START_DIGIT, draw_episode_images, floor_step


@kernel
def run_digit_floor(
    m, tr,
    next_state, reward_table, terminal_table, active_idx, active_count, choice, env_rng, max_steps,
    gamma, lam, alpha, tau0, tauk, first_episode, n_episodes, draw_first, agent_rng, work, q, ones,
    out_reward, out_steps, out_tau,
):  # fmt: skip
    """Run ``n_episodes`` episodes; returns how many finished (fewer when learning diverged).

    ``draw_first`` is False when the environment was just reset (its episode images already drawn).
    ``m`` is the approximator's kernel model (``ferl.approximators.protocol``), ``tr`` the learner's traces.
    ``ones`` holds the pixel values of the active inputs (float64, at least 784 long).
    """
    n_images = active_idx.shape[1]
    for e in range(n_episodes):
        episode = first_episode + e
        tau = temperature(tau0, tauk, episode)  # eq. 14
        if e > 0 or draw_first:
            draw_episode_images(env_rng, n_images, choice)
        state = START_DIGIT - 1
        idx = active_idx[state, choice[state]]
        nnz = active_count[state, choice[state]]
        tr_.declare(tr, state)  # the key of the state summed next (ferl.agents.image_traces; rows: nothing)
        action = select_action(m, tr, idx, ones, nnz, tau, agent_rng, work, q)
        if action < 0:
            return e
        total = 0.0
        steps = 0
        while True:
            nstate, reward, terminated = floor_step(next_state, reward_table, terminal_table, state, action)
            steps += 1
            total += reward
            nidx = active_idx[nstate, choice[nstate]]
            nnnz = active_count[nstate, choice[nstate]]
            tr_.declare(tr, nstate)
            next_action, delta = sarsa_step(
                m,
                tr,
                action,
                reward,
                terminated,
                nidx,
                ones,
                nnnz,
                gamma,
                lam,
                alpha,
                tau,
                agent_rng,
                work,
                q,
            )
            if not math.isfinite(delta):
                tr_.fold(tr, True)
                return e
            if terminated or steps >= max_steps:
                break
            state, action = nstate, next_action
        tr_.fold(tr, True)
        out_reward[e] = total
        out_steps[e] = steps
        out_tau[e] = tau
    return n_episodes
