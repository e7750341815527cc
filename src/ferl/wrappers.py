"""Gymnasium wrappers: which ones ferl's fast paths may look through, and two that make a user's environment's
observations binary, as the method expects.

**Looking through wrappers.** ``ferl.engine.run`` runs the compiled episode loop of a paper task on the
environment's own arrays, below every wrapper. It does so only when every wrapper around the task is in
:data:`NEUTRAL_WRAPPERS` (what ``gym.make`` adds: ``PassiveEnvChecker``, ``OrderEnforcing``, ``TimeLimit``),
whose effect the loop reproduces: the shortest ``TimeLimit`` is its step limit. Around any other wrapper it
runs ``SarsaLambda.learn``, which steps the environment through all of them. That loop in turn reads the robot
task's sparse observation straight from the task only when no wrapper can change observations
(:func:`keeps_observations`); otherwise it uses the wrapped observation.

**Binary inputs.** The free energy of eq. 4 and the net of eq. 15 are built for binary (or [0, 1]) state
vectors, like the paper's images; ``SarsaLambda.learn`` warns about an observation space outside [0, 1].
:class:`OneHotObservation` turns a ``Discrete`` observation (FrozenLake, Taxi, ...) into a one-hot vector;
:class:`BinnedObservation` turns a ``Box`` of floats (CartPole) into one one-hot block of bins per dimension.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces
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
            steps = getattr(wrapper, "_max_episode_steps", None)  # gymnasium's name for it since 0.26
            if not isinstance(steps, int):
                return False, wrapper  # a TimeLimit whose limit ferl cannot read: the Python loop obeys it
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


class OneHotObservation(gym.ObservationWrapper):
    """A ``Discrete(n)`` observation as a one-hot ``Box(0, 1, (n,), float64)`` vector."""

    def __init__(self, env):
        space = env.observation_space
        if not isinstance(space, spaces.Discrete):
            raise ValueError(f"env must have a Discrete observation space, got {space}")
        super().__init__(env)
        self._start = int(space.start)
        self._eye = np.eye(int(space.n))
        self.observation_space = spaces.Box(0.0, 1.0, (int(space.n),), dtype=np.float64)

    def observation(self, observation):
        return self._eye[int(observation) - self._start]


class BinnedObservation(gym.ObservationWrapper):
    """A ``Box`` of ``d`` floats as ``d`` one-hot blocks of ``bins`` bins, ``Box(0, 1, (d * bins,))``.

    Dimension ``j`` is cut into ``bins`` equal intervals between ``low[j]`` and ``high[j]`` (default: the
    space's bounds, which must then be finite); a value outside them counts in the first or last bin. Exactly
    one input per dimension is 1, so every state has ``d`` active inputs.
    """

    def __init__(self, env, bins, low=None, high=None):
        space = env.observation_space
        if not isinstance(space, spaces.Box) or len(space.shape) != 1:
            raise ValueError(f"env must have a flat Box observation space, got {space}")
        if isinstance(bins, bool) or not isinstance(bins, int | np.integer) or bins < 2:
            raise ValueError(f"bins must be an integer >= 2, got {bins!r}")
        low, high = (
            np.broadcast_to(np.asarray(given if given is not None else bound, dtype=np.float64), space.shape)
            for given, bound in ((low, space.low), (high, space.high))
        )
        if not (np.all(np.isfinite(low)) and np.all(np.isfinite(high))):
            raise ValueError(
                f"low and high must be finite (the space's bounds are {space.low} .. {space.high}): "
                "give them for the unbounded dimensions"
            )
        if not np.all(high > low):
            raise ValueError(f"high must be above low in every dimension, got low {low} and high {high}")
        super().__init__(env)
        self.bins = int(bins)
        self._low, self._width = low.copy(), (high - low) / self.bins
        self._offsets = np.arange(space.shape[0]) * self.bins
        self.observation_space = spaces.Box(0.0, 1.0, (space.shape[0] * self.bins,), dtype=np.float64)

    def observation(self, observation):
        which = np.floor((np.asarray(observation, dtype=np.float64) - self._low) / self._width)
        if not np.all(np.isfinite(which)):
            raise ValueError(f"observation contains NaN or infinite values: {observation}")
        out = np.zeros(self.observation_space.shape[0])
        out[self._offsets + np.clip(which, 0, self.bins - 1).astype(np.int64)] = 1.0
        return out
