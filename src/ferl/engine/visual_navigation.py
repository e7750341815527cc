"""The compiled learning loop for the robot visual navigation task (section 2.5).

It runs on a ``VisualNavigationEnv``'s own compiled world, pose and random generator, with the kernels the
Gymnasium interface uses (``robot_reset``, ``robot_step``, ``robot_observe``) and the learning kernels of
:mod:`ferl.agents.sarsa`, in the same order as ``SarsaLambda.learn`` on the Gymnasium env, so both give the
same episodes. The 6645-long state is mostly zeros and stays sparse from the camera to the weight update.
"""

from __future__ import annotations

import math

from ferl.agents import traces as tr_
from ferl.agents.sarsa import sarsa_step, select_action, temperature
from ferl.compiled import kernel
from ferl.envs.robot_world import robot_observe, robot_reset, robot_step, start_area_of


@kernel
def run_visual_navigation(
    m, tr,
    world, pose, goal, env_rng, max_steps,
    gamma, lam, alpha, tau0, tauk, first_episode, n_episodes, reset_first, agent_rng, work, q,
    idx_a, val_a, idx_b, val_b, out_reward, out_steps, out_tau, out_goal, out_collisions, out_start,
):  # fmt: skip
    """Run ``n_episodes`` episodes; returns how many finished (fewer when learning diverged).

    ``goal`` is an int64[1] holding the current goal corner; ``reset_first`` is False when the environment
    was just reset (pose and goal already drawn). ``idx_*``/``val_*`` are two observation buffers of
    length ``world.obs_size``.
    """
    for e in range(n_episodes):
        episode = first_episode + e
        tau = temperature(tau0, tauk, episode)  # eq. 14
        if e > 0 or reset_first:
            goal[0] = robot_reset(world, env_rng, pose)
        start = start_area_of(world, pose[0], pose[1])
        nnz = robot_observe(world, pose, goal[0], idx_a, val_a)
        action = select_action(m, tr, idx_a, val_a, nnz, tau, agent_rng, work, q)
        if action < 0:
            return e
        total = 0.0
        steps = 0
        collisions = 0
        while True:
            reward, terminated, collided = robot_step(world, pose, goal[0], action, env_rng)
            steps += 1
            total += reward
            collisions += collided
            nnnz = robot_observe(world, pose, goal[0], idx_b, val_b)  # the learner keeps its own copy of s_t
            next_action, delta = sarsa_step(
                m,
                tr,
                action,
                reward,
                terminated,
                idx_b,
                val_b,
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
            action = next_action
        tr_.fold(tr, True)
        out_reward[e] = total
        out_steps[e] = steps
        out_tau[e] = tau
        out_goal[e] = goal[0]
        out_collisions[e] = collisions
        out_start[e] = start
    return n_episodes
