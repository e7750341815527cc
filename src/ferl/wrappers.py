"""Gymnasium wrappers: which ones ferl's fast paths may look through.

**Looking through wrappers.** ``ferl.engine.run`` runs the compiled episode loop of a paper task on the
environment's own arrays, below every wrapper. It does so only when every wrapper around the task is in
:data:`NEUTRAL_WRAPPERS` (what ``gym.make`` adds: ``PassiveEnvChecker``, ``OrderEnforcing``, ``TimeLimit``),
whose effect the loop reproduces: the shortest ``TimeLimit`` is its step limit. Around any other wrapper it
runs ``SarsaLambda.learn``, which steps the environment through all of them. That loop in turn reads the robot
task's sparse observation straight from the task only when no wrapper can change observations
(:func:`keeps_observations`); otherwise it uses the wrapped observation.
"""

from __future__ import annotations

import gymnasium as gym
from gymnasium.wrappers import OrderEnforcing, PassiveEnvChecker, RecordEpisodeStatistics, TimeLimit

#: Wrappers that change nothing an episode of the compiled loop depends on, besides a step limit it applies.
NEUTRAL_WRAPPERS = (PassiveEnvChecker, OrderEnforcing, TimeLimit)
#: Wrappers with their own ``step`` or ``reset`` that pass the observation through unchanged.
OBSERVATION_KEEPING = (*NEUTRAL_WRAPPERS, RecordEpisodeStatistics)


def wrappers_of(env):
    """The wrappers around ``env.unwrapped``, outermost first."""
    chain = []
    while isinstance(env, gym.Wrapper):
        chain.append(env)
        env = env.env
    return chain


def neutral_step_limit(env):
    """``(True, limit)`` when every wrapper of ``env`` is a :data:`NEUTRAL_WRAPPERS` class (exactly, not a
    subclass), ``limit`` the shortest ``TimeLimit`` (``None``: no limit); ``(False, wrapper)`` naming the
    first other wrapper otherwise."""
    limit = None
    for wrapper in wrappers_of(env):
        if type(wrapper) not in NEUTRAL_WRAPPERS:
            return False, wrapper
        if type(wrapper) is TimeLimit:
            steps = int(wrapper._max_episode_steps)
            limit = steps if limit is None else min(limit, steps)
    return True, limit


def _keeps(wrapper):
    kind = type(wrapper)
    if kind in OBSERVATION_KEEPING:
        return True
    # A reward or action wrapper that keeps its base class's step and reset changes no observation.
    return any(
        isinstance(wrapper, base) and kind.step is base.step and kind.reset is gym.Wrapper.reset
        for base in (gym.RewardWrapper, gym.ActionWrapper)
    )


def keeps_observations(env):
    """True when no wrapper of ``env`` can change the observations of ``env.unwrapped``."""
    return all(_keeps(w) for w in wrappers_of(env))
