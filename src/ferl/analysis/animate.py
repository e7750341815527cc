"""One episode of a learned run's policy as an animation (``ferl animate``).

The tasks that can be shown are those whose evaluation module (``ferl.tasks.Task.evaluation``) says how an
episode starts: ``episode_start(case, start, goal)`` (the start chosen, ``ValueError`` if it is not one),
``reset_options(env, start)`` (the options of ``env.reset`` for it) and ``describe_episode(env, start)``.
The policy is the end-of-learning softmax (eq. 13 at the last episode's temperature), as for Figure 8.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from ferl import tasks
from ferl.agents.sarsa import softmax_sample, temperature
from ferl.envs.visual_navigation import save_episode_animation
from ferl.experiments.train import load_run


def animated_tasks() -> list[str]:
    """The tasks of the table that ``ferl animate`` shows."""
    return [name for name, t in tasks.TASKS.items() if hasattr(t.evaluation_module, "episode_start")]


def episode_start(task, case=None, start=None, goal=None):
    """The start of the episode to show of ``task`` (its evaluation module's ``episode_start``)."""
    return tasks.task(task).evaluation_module.episode_start(case, start, goal)


def record_episode(env, policy, path, *, seed=None, max_steps=None, options=None) -> dict:
    """``ferl.envs.visual_navigation.record_episode`` with ``options`` of ``env.reset`` (a start pose, a
    goal), at the environment's own frame rate; ``max_steps`` None: to the end of the episode."""
    obs, _ = env.reset(seed=seed, options=options)
    frames = [env.render()]
    steps, terminated, truncated, total = 0, False, False, 0.0
    while (max_steps is None or steps < max_steps) and not (terminated or truncated):
        obs, reward, terminated, truncated, _ = env.step(policy(obs))
        total += float(reward)
        steps += 1
        frames.append(env.render())
    fps = env.metadata.get("render_fps", 10)
    return {
        "steps": steps,
        "return": total,
        "terminated": terminated,
        "truncated": truncated,
        "path": save_episode_animation(frames, path, fps),
    }


def load_for_animation(run_dir):
    """``(stored run, environment)`` of the finished run ``run_dir``: the environment with its recorded
    options, rendering frames (``render_mode="rgb_array"``)."""
    stored = load_run(run_dir)
    spec = tasks.task(stored.config.task)
    return stored, gym.make(spec.env_id, render_mode="rgb_array", **stored.config.env_kwargs)


def animate_episode(stored, env, path, start, *, seed=0, max_steps=None) -> dict:
    """Record one episode of the run ``stored`` (``load_run``) in ``env`` from ``start``
    (:func:`episode_start`) into ``path``; :func:`record_episode`'s outcome with ``"description"``, where
    it went. Closes ``env``."""
    module = tasks.task(stored.config.task).evaluation_module
    approximator = stored.approximator
    tau = temperature(stored.config.tau0, stored.config.tauk, stored.summary["episodes_done"])
    rng = np.random.default_rng(seed)

    def policy(obs):
        return int(softmax_sample(approximator.values(obs), tau, rng))

    try:
        options = module.reset_options(env, start)
        outcome = record_episode(env, policy, path, seed=seed, max_steps=max_steps, options=options)
    finally:
        env.close()
    return dict(outcome, description=module.describe_episode(env, start))
