"""Gradient-descent Sarsa(lambda) with softmax action selection (paper sections 2.1-2.3).

``sarsa_step`` is the whole learning rule of one transition, compiled, in the paper's notation:

    delta_t = r_t + gamma * Q_t(s_{t+1}, a_{t+1}) - Q_t(s_t, a_t)          (eq. 2 / 8)
    e_t     = gamma * lambda * e_{t-1} + grad_theta Q_t(s_t, a_t)          (eq. 3 / 9, 10, 15)
              (replacing traces: e_t = grad_theta Q_t(s_t, a_t) where the input node is on, see traces.py)
    theta   = theta + alpha * delta_t * e_t                                 (eq. 1 / 7)

with a_{t+1} drawn from the Boltzmann distribution of eq. 13 at the temperature of eq. 14. Both Q values
use the current parameters theta_t, so Q_t(s_t, a_t) is recomputed after the previous update. The same
kernel serves :class:`SarsaLambda` (a Python loop over any Gymnasium environment) and the compiled episode
loops of ``ferl.engine``, so the two give identical episodes for the same random streams.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable
from typing import NamedTuple

import gymnasium as gym
import numpy as np

from ferl.agents import traces as tr_
from ferl.approximators import protocol
from ferl.approximators.base import ActionValueFunction, Seed, State, as_sparse
from ferl.checks import episode_count, number
from ferl.compiled import generator_from, generator_handle, kernel, machine_code
from ferl.wrappers import keeps_observations


class Schedule(NamedTuple):
    """The learning rule's settings (Table 1) as the kernels take them, float64 scalars: ``gamma`` and
    ``lam``, the discount factor and trace-decay rate of eq. 2-3 / 8-9; ``alpha``, the learning rate of
    eq. 1 / 7; ``tau0`` and ``tauk``, the temperature schedule tau(i) = tau0 / (1 + tauk * i) of eq. 14."""

    gamma: float
    lam: float
    alpha: float
    tau0: float
    tauk: float


class Scratch(NamedTuple):
    """The learner's random stream and scratch arrays, which :func:`sarsa_step` draws from and overwrites:
    ``rng``, the action-selection ``numpy.random.Generator`` (in :func:`loop_step` its
    ``ferl.compiled.generator_handle``, uint64 (5,)); ``work``, float64 (2, K) scratch for K hidden nodes;
    ``q``, float64 (N_a,) scratch for the action values."""

    rng: object
    work: np.ndarray
    q: np.ndarray


@kernel(inline="always")
def temperature(tau0, tauk, episode):
    """Hyperbolic temperature schedule tau(i) = tau0 / (1 + tauk * i) of eq. 14 (the one home of the rule:
    the compiled episode loops call it too)."""
    return tau0 / (1.0 + tauk * episode)


@kernel(inline="always")
def softmax_sample(q, tau, rng):
    """Draw an action from P(a|s) proportional to exp(Q(s, a) / tau) (eq. 13) with one uniform draw.

    Returns -1 when the values are not finite (a diverged learner).
    """
    n = q.shape[0]
    m = q[0]
    for a in range(n):
        if not math.isfinite(q[a]):
            return -1
        if q[a] > m:
            m = q[a]
    total = 0.0
    for a in range(n):
        total += math.exp((q[a] - m) / tau)
    u = rng.random() * total
    acc = 0.0
    for a in range(n - 1):
        acc += math.exp((q[a] - m) / tau)  # recomputed: cheaper than a scratch array for 4-5 actions
        if u < acc:
            return a
    return n - 1


@kernel(inline="always")
def _remember(m, tr, idx, val, nnz):
    """Make ``(idx, val)[:nnz]`` the learner's s_t (its own copy) with its pre-activations under the
    current parameters, from the row sums already in ``tr.sums``."""
    for n in range(nnz):
        tr.state_idx[n] = idx[n]
        tr.state_val[n] = val[n]
    tr.state_nnz[0] = nnz
    tr_.remember(tr)
    _cache_forward(m, tr)


@kernel(inline="always")
def _cache_forward(m, tr):
    """The pre-activations of the state whose row sums are in ``tr.sums``, under the current parameters,
    into ``tr.fwd`` (and its state-bias term), marked valid."""
    tr.fwd_info[1] = protocol.pre_activations(m, tr.sums, tr.scalars[1], tr.fwd)
    tr.fwd_info[0] = 1.0


@kernel
def q_values(m, tr, idx, val, nnz, work, q):
    """Q_t(s, a) for all actions of state ``(idx, val)[:nnz]`` under the learner's current (lazy) parameters;
    ``work`` is (2, K) float64 scratch. Makes that state the learner's s_t (see :func:`sarsa_step`)."""
    tr_.input_sums(tr, idx, val, nnz)
    _remember(m, tr, idx, val, nnz)
    protocol.action_values(m, tr.fwd, tr.fwd_info[1], work[1], q)


@kernel
def select_action(m, tr, idx, val, nnz, tau, rng, work, q):
    """Softmax action for state ``(idx, val)`` (eq. 13), which becomes the learner's s_t; used at the start of
    each episode."""
    q_values(m, tr, idx, val, nnz, work, q)
    return softmax_sample(q, tau, rng)


@kernel
def sarsa_step(m, tr, action, reward, terminal, nidx, nval, nnnz, schedule, tau, scratch):
    """Learn from one transition (s_t, a_t, r_t, s_{t+1}) and return ``(a_{t+1}, delta_t)``.

    ``m`` is the action-value function's kernel model; its kernels (``ferl.approximators.protocol``) give the
    values and gradient factors, so this rule is the same for every method. s_t is the learner's own state,
    the one of the last :func:`select_action` or the s_{t+1} of the last call, so the values used here are
    always those of the state learned from, whatever the caller passes; s_{t+1} is ``(nidx, nval)[:nnnz]``.
    The input weights (and state biases) are read and written in ``tr.layer``. ``schedule`` is the
    :class:`Schedule` (gamma, lambda, alpha are read), ``tau`` the episode's temperature (eq. 14) and
    ``scratch`` the :class:`Scratch` (a_{t+1} is drawn from its ``rng``). When ``terminal`` the next state
    is not read and a_{t+1} = -1. A
    non-finite delta (or non-finite Q) returns at once with a_{t+1} = -1 and no parameter update, so the
    caller stops a diverged run at the first step whose TD error is not finite (the update before it may
    already have overflowed some parameters). The traces may already hold this step's gradient then; it leaves
    W + beta*E_hat unchanged and the caller's end-of-episode fold discards it.

    One pass over the active rows of s_{t+1} serves two steps: it gives the pre-activations under theta_t
    (for Q_t(s_{t+1}, .)) and, after the update, under theta_{t+1}, which the next call (whose s_t is this
    s_{t+1}) finds in ``tr.fwd`` instead of making a second pass. After a reset of the traces (which drops
    that cache) the pass over s_t is made again.
    """
    gamma, lam, alpha = schedule.gamma, schedule.lam, schedule.alpha
    rng, work, q = scratch.rng, scratch.work, scratch.q
    width = tr.layer.shape[1] // 2
    x = work[0]
    g = work[1]
    step = tr.step  # [shift | gradient] of one input row, for add_input_gradient
    sums = tr.sums
    idx, val, nnz = tr.state_idx, tr.state_val, tr.state_nnz[0]
    if tr.fwd_info[0] != 1.0:
        tr_.state_sums(tr)
        _cache_forward(m, tr)
    # Q_t(s_t, a_t) and the factors of its gradient (eq. 10 / 15) under the current parameters.
    q_sa = protocol.value_and_gradient(m, tr.fwd, tr.fwd_info[1], action, g, step[width:])
    if not math.isfinite(q_sa):
        return -1, math.nan
    # e_t = gamma*lambda*e_{t-1} + grad Q_t(s_t, a_t)  (eq. 3 / 9). Done before Q_t(s_{t+1}, .) is computed:
    # it changes how the lazy layer is stored, not theta_t = W + beta*E_hat, and the pass over s_{t+1}
    # below must see the new E_hat to serve theta_{t+1} too.
    if gamma * lam == 0.0:  # Sarsa(0): the old trace vanishes; fold it away instead of letting c reach 0
        tr_.fold(tr, True)
    else:
        tr_.decay(tr, gamma * lam)
    tr_.add_input_gradient(tr, idx, val, nnz)
    protocol.add_head_gradient(m, action, g, q_sa, tr_.is_replacing(tr))
    # a_{t+1} from the softmax policy, and the TD error (eq. 2 / 8).
    next_action = -1
    q_next = 0.0
    if not terminal:
        tr_.input_sums(tr, nidx, nval, nnnz)
        bias = protocol.pre_activations(m, sums, tr.scalars[1], x)
        protocol.action_values(m, x, bias, g, q)
        next_action = softmax_sample(q, tau, rng)
        if next_action < 0:
            return -1, math.nan
        q_next = q[next_action]
    delta = reward + gamma * q_next - q_sa
    if not math.isfinite(delta):
        return -1, delta
    # theta_{t+1} = theta_t + alpha * delta_t * e_t  (eq. 1 / 7).
    tr_.apply_update(tr, alpha * delta)
    protocol.apply_update(m, alpha * delta, delta)
    if terminal:
        tr.fwd_info[0] = 0.0
    else:  # s_{t+1} becomes s_t, its pre-activations under theta_{t+1}: same row sums, new beta (and biases)
        _remember(m, tr, nidx, nval, nnnz)
    if tr.scalars[0] < tr_.FOLD_BELOW:
        tr_.fold(tr, False)
    return next_action, delta


@kernel
def dense_to_sparse(obs, idx, val):
    """Write the nonzero entries of the float64 vector ``obs`` into ``idx`` and ``val`` (the compiled form of
    ``ferl.approximators.base.as_sparse``); returns their count, or -1 when ``obs`` holds NaN or inf."""
    n = 0
    for i in range(obs.shape[0]):
        x = obs[i]
        if not math.isfinite(x):
            return -1
        if x != 0.0:
            idx[n] = i
            val[n] = x
            n += 1
    return n


@kernel
def loop_select(m, tr, idx, val, nnz, tau, rng_handle, work, q):
    """:func:`select_action` with the random generator given by ``ferl.compiled.generator_handle``."""
    rng = generator_from(rng_handle)
    return select_action(m, tr, idx, val, nnz, tau, rng, work, q)


@kernel
def loop_step(m, tr, action, reward, terminal, obs, nidx, nval, nnnz, schedule, tau, scratch):
    """:func:`sarsa_step` for the Python loop of :class:`SarsaLambda`, the random generator of ``scratch``
    given by ``ferl.compiled.generator_handle``; returns ``(a_{t+1}, delta_t, nnz of s_{t+1})``.

    With ``nnnz < 0`` the next state is the dense float64 vector ``obs``, converted first into ``nidx`` and
    ``nval`` (:func:`dense_to_sparse`); then a non-finite ``obs`` returns ``(-1, nan, -1)`` without any
    update. Otherwise ``nidx[:nnnz]``, ``nval[:nnnz]`` hold it already and ``obs`` is not read.
    """
    if nnnz < 0:
        nnnz = dense_to_sparse(obs, nidx, nval)
        if nnnz < 0:
            return -1, math.nan, -1
    drawn = Scratch(generator_from(scratch.rng), scratch.work, scratch.q)
    next_action, delta = sarsa_step(m, tr, action, reward, terminal, nidx, nval, nnnz, schedule, tau, drawn)
    return next_action, delta, nnnz


def _flat(obs, n_inputs):
    """``obs`` as an array, refused unless it is a flat vector of length ``n_inputs`` (as ``as_sparse``)."""
    s = np.asarray(obs)
    if s.shape != (n_inputs,):
        raise ValueError(f"state must be a flat vector of length {n_inputs}, got shape {s.shape}")
    return s


def check_env(approximator: ActionValueFunction, env) -> None:
    """Raise ``ValueError`` unless ``env``'s flat observations and ``Discrete`` actions fit ``approximator``.

    The kernels do not check their indices (that would cost a test per array access): a learner built for
    another observation size would read and write outside its arrays instead of failing.
    """
    obs_shape = getattr(env.observation_space, "shape", None)
    n_actions = getattr(env.action_space, "n", None)
    if obs_shape is None or len(obs_shape) != 1 or n_actions is None:
        hint = ""
        if isinstance(env.observation_space, gym.spaces.Discrete):
            hint = " (ferl.wrappers.OneHotObservation makes a Discrete observation a one-hot vector)"
        raise ValueError(
            f"the environment needs a flat observation space and a Discrete action space, got "
            f"{env.observation_space} and {env.action_space}{hint}"
        )
    if obs_shape[0] != approximator.n_inputs or int(n_actions) != approximator.n_actions:
        name = getattr(getattr(env, "spec", None), "id", None) or type(env.unwrapped).__name__
        raise ValueError(
            f"the approximator has {approximator.n_inputs} inputs and {approximator.n_actions} actions, but "
            f"{name} has observations of length {obs_shape[0]} and {int(n_actions)} actions"
        )


def warn_unless_unit_inputs(env) -> bool:
    """Warn (and return True) when ``env``'s observation space is a ``Box`` reaching outside [0, 1].

    The free energy of eq. 4-6 and the net of eq. 15 are made for binary state vectors (the paper's images,
    plus proximity values in [0, 1]); raw continuous inputs such as CartPole's velocities learn badly or
    diverge. ``ferl.wrappers.BinnedObservation`` binarises them.
    """
    space = env.observation_space
    if not isinstance(space, gym.spaces.Box) or (np.all(space.low >= 0.0) and np.all(space.high <= 1.0)):
        return False
    name = getattr(getattr(env, "spec", None), "id", None) or type(env.unwrapped).__name__
    warnings.warn(
        f"{name} has observations outside [0, 1] ({space}): the learners expect binary or [0, 1] inputs; "
        "wrap the environment in ferl.wrappers.BinnedObservation (or another binary coding)",
        stacklevel=3,
    )
    return True


class DivergedError(RuntimeError):
    """The TD error or an action value became NaN or infinite."""

    def __init__(self, episode):
        super().__init__(f"learning diverged (NaN or inf in Q) in episode {episode}")
        self.episode = episode


class SarsaLambda:
    """Gradient-descent Sarsa(lambda) with eligibility traces and softmax exploration (eq. 1-3, 7-14).

    Parameters
    ----------
    approximator : FreeEnergyQ or NeuralNetQ
        The action-value function; its ``params`` are updated in place. Its ``W`` (and ``b_state``) are
        replaced by views of the learner's input layer (``ferl.agents.traces``): take them from ``params``
        after building the learner.
    alpha, gamma, lam : float
        Learning rate, discount factor, trace-decay rate (Table 1: e.g. 0.01*Z or 0.001, 0.96, 0.8).
    tau0, tauk : float
        Initial temperature and discount rate of the schedule tau(i) = tau0 / (1 + tauk*i) (eq. 14), i the
        episode index.
    seed : int or numpy Generator, optional
        Seed of the action-selection random stream.
    traces : "accumulating" or "replacing", default "accumulating"
        The trace type: the paper's accumulating traces (eq. 3/9), or replacing traces (Singh & Sutton
        1996), whose definition for this learner is in :mod:`ferl.agents.traces`.

    Traces are reset at the start of every episode. :meth:`learn` runs on any Gymnasium environment with a
    flat observation vector and a ``Discrete`` action space.
    """

    def __init__(
        self,
        approximator: ActionValueFunction,
        *,
        alpha: float,
        gamma: float,
        lam: float,
        tau0: float,
        tauk: float,
        seed: Seed = None,
        traces: str = "accumulating",
    ) -> None:
        if not isinstance(approximator, ActionValueFunction):
            raise ValueError(f"approximator must be a FreeEnergyQ or NeuralNetQ, got {approximator!r}")
        self.approximator = approximator
        self.alpha = number("alpha", alpha, low=0.0, low_open=True)
        self.gamma = number("gamma", gamma, low=0.0, high=1.0)
        self.lam = number("lam", lam, low=0.0, high=1.0)
        self.tau0 = number("tau0", tau0, low=0.0, low_open=True)
        self.tauk = number("tauk", tauk, low=0.0)
        self.rng = np.random.default_rng(seed)
        self.episodes_done = 0
        # W and b_state become views of traces.layer; a bad trace type is refused before that
        self.traces = tr_.make_traces(approximator, traces)
        self.trace_type = traces
        # float64 scratch even for float32 parameters: the exponentials and the TD error are float64
        self._work = np.zeros((2, approximator.n_hidden))
        self._q = np.zeros(approximator.n_actions)
        self._calls = None  # see _compiled_calls

    def temperature(self, episode: int | None = None) -> float:
        """tau(i) of eq. 14 for episode ``i`` (default: the next episode to run)."""
        return temperature(self.tau0, self.tauk, self.episodes_done if episode is None else episode)

    def schedule(self) -> Schedule:
        """The learning settings as the kernels take them (:class:`Schedule`)."""
        return Schedule(self.gamma, self.lam, self.alpha, self.tau0, self.tauk)

    def scratch(self) -> Scratch:
        """The random stream and scratch arrays of the compiled kernels (:class:`Scratch`)."""
        return Scratch(self.rng, self._work, self._q)

    def _args(self):
        """The kernels' first two arguments: the approximator's kernel model and the traces."""
        return self.approximator.kernel_model(), self.traces

    def _compiled_calls(self):
        """The machine code of the kernels of :meth:`run_episode` for this learner's arrays and random
        generator (``ferl.compiled.machine_code``), with their buffers; built again only when an array or the
        generator was replaced."""
        args = self._args()
        owned = (*args[0], args[1], self.rng, self._work, self._q)  # model arrays, traces, generator, scratch
        if self._calls is not None and all(a is b for a, b in zip(self._calls[0], owned, strict=True)):
            return self._calls[1]
        n = self.approximator.n_inputs
        buffers = (np.zeros(n, np.int64), np.zeros(n))  # the state just observed
        idx, val = buffers
        dense = np.zeros(n)
        rng = generator_handle(self.rng)
        scratch = Scratch(rng, self._work, self._q)
        calls = (
            machine_code(loop_select, (*args, idx, val, 0, 1.0, rng, self._work, self._q)),
            machine_code(
                loop_step, (*args, 0, 0.0, False, dense, idx, val, 0, self.schedule(), 1.0, scratch)
            ),  # fmt: skip
            machine_code(dense_to_sparse, (dense, idx, val)),
            machine_code(tr_.fold, (args[1], True)),
            rng,
            scratch,
            buffers,
            dense,
        )
        self._calls = (owned, calls)
        return calls

    def act(self, state: State, tau: float | None = None) -> int:
        """An action for ``state``: softmax (eq. 13) at temperature ``tau`` (default: the current schedule
        value), or with ``tau=0`` the greedy action argmax_a Q(s, a), ties to the lowest action index (no draw
        from the learner's random stream)."""
        tau = self.temperature() if tau is None else number("tau", tau, low=0.0)
        if tau == 0.0:
            return self.approximator.greedy_action(state)
        idx, val = as_sparse(state, self.approximator.n_inputs)
        return int(select_action(*self._args(), idx, val, idx.size, tau, self.rng, self._work, self._q))

    def run_episode(self, env: gym.Env, seed: int | None = None) -> dict[str, int | float]:
        """Run and learn from one episode; returns ``{"episode", "reward", "steps", "tau"}``.

        The observations are those of ``env``, wrappers included. Only when no wrapper can change them
        (``ferl.wrappers.keeps_observations``) and the task offers ``sparse_observation()`` (the robot
        task) is the state read from the task through it: that is cheaper, and keeps the float64 proximity
        values that the float32 ``Box`` observation rounds, so this loop and the compiled engine see the
        same numbers. Each step is one call of compiled code (:func:`loop_step`, without Numba's dispatch:
        ``ferl.compiled.machine_code``), so that a user's environment, not ferl, limits the speed.

        Raises :class:`DivergedError` at the first step whose TD error or action values are NaN/inf, and
        ``ValueError`` for an observation that is not a finite vector of the approximator's length.
        """
        check_env(self.approximator, env)
        episode = self.episodes_done
        tau = self.temperature(episode)
        n_inputs, n_actions = self.approximator.n_inputs, self.approximator.n_actions
        select, step, to_sparse, fold, rng, scratch, buffers, dense = self._compiled_calls()
        sparse = getattr(env.unwrapped, "sparse_observation", None) if keeps_observations(env) else None
        idx, val = buffers
        schedule, work, q = self.schedule(), self._work, self._q
        args = self._args()

        def read(obs, into_idx, into_val):
            """The state after a reset or step into the buffers; its nonzero count, or -1 for a dense
            observation copied into ``dense`` for ``step`` to convert."""
            if sparse is not None:
                i, v = sparse()
                into_idx[: i.size] = i
                into_val[: i.size] = v
                return i.size
            dense[:] = _flat(obs, n_inputs)
            return -1

        obs, _ = env.reset(seed=seed)
        nnz = read(obs, idx, val)
        if nnz < 0:
            nnz = to_sparse(dense, idx, val)
        if nnz < 0:
            raise ValueError("state contains NaN or infinite values")
        action = int(select(*args, idx, val, nnz, tau, rng, work, q))
        if action < 0:
            raise DivergedError(episode)
        total, steps = 0.0, 0
        try:
            while True:
                obs, reward, terminated, truncated, _ = env.step(action)
                steps += 1
                reward, terminated = float(reward), bool(terminated)
                total += reward
                nnnz = read(obs, idx, val)  # s_{t+1}; the learner keeps its own copy of s_t
                next_action, delta, nnnz = step(
                    *args, action, reward, terminated, dense, idx, val, nnnz, schedule, tau, scratch
                )
                if nnnz < 0:
                    raise ValueError("state contains NaN or infinite values")
                if not math.isfinite(delta):
                    raise DivergedError(episode)
                if terminated or truncated:
                    break
                if not 0 <= next_action < n_actions:
                    raise DivergedError(episode)
                action = next_action
        finally:
            fold(self.traces, True)
        self.episodes_done += 1
        return {"episode": episode, "reward": total, "steps": steps, "tau": tau}

    def learn(
        self,
        env: gym.Env,
        n_episodes: int,
        *,
        seed: int | None = None,
        callback: Callable[[dict[str, int | float]], None] | None = None,
    ) -> list[dict[str, int | float]]:
        """Run ``n_episodes`` learning episodes; ``seed`` seeds the environment's first reset.

        ``callback(record)`` is called after each episode. Returns the list of per-episode records. Warns
        when the observation space reaches outside [0, 1] (:func:`warn_unless_unit_inputs`).
        """
        n_episodes = episode_count(n_episodes)
        warn_unless_unit_inputs(env)
        records = []
        for i in range(n_episodes):
            record = self.run_episode(env, seed=seed if i == 0 else None)
            records.append(record)
            if callback is not None:
                callback(record)
        return records
