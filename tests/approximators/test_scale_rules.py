"""The scale Z of the RBM methods (ferl.approximators.rbm): its rules and a learned Z.

Checked here: ``resolve_scale`` for every rule and its refusals; for FreeEnergyQ and ExpectedEnergyQ with
``scale="learnable"``, ``gradient()["scale"]`` against a central finite difference of Q in Z (and, for the
free energy, against F/Z^2); the learner's Z update by hand for a one-step episode (Z' = Z + scale_alpha *
delta * dQ/dZ, the trace starting at zero), the lower bound 1, a short deterministic digit-floor run that
moves Z; ``Method.make`` starting a learned Z at the rule's value; the recorded configuration
(``resolve_config``, ``RunConfig.to_dict``).
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
from approximator_reference import states as all_states
from gymnasium import spaces

import ferl  # noqa: F401  (registers ferl/DigitFloor-v0)
from ferl.agents.sarsa import SarsaLambda
from ferl.approximators import ExpectedEnergyQ, FreeEnergyQ
from ferl.approximators.rbm import DEFAULT_SCALE_ALPHA, SCALE_FLOOR, SCALE_RULES, resolve_scale
from ferl.engine import run
from ferl.experiments.config import RunConfig, resolve_config
from ferl.experiments.sweep_spec import run_id
from ferl.experiments.train import make_agent
from ferl.methods import METHODS

N, A, K = 12, 3, 4
RBM_CLASSES = [FreeEnergyQ, ExpectedEnergyQ]


def states():
    """The binary and the real-valued test state."""
    return all_states(N)[:2]


def learnable(cls, seed=1, **kwargs):
    m = cls(N, A, K, scale="learnable", seed=seed, bias_init_std=0.5, **kwargs)
    m.params["W"] *= 30.0
    return m


# ------------------------------------------------------------------------------------------- the rules


def test_resolve_scale_rules():
    assert SCALE_RULES == ("sqrt_inputs", "hidden_aware", "learnable")
    assert resolve_scale("sqrt_inputs", 784, 20) == (28.0, False)
    assert resolve_scale("sqrt_inputs", 784, 100) == (28.0, False)  # independent of K
    assert resolve_scale("hidden_aware", 784, 20) == (28.0, False)  # = sqrt(N_s) at the paper's K = 20
    assert resolve_scale("hidden_aware", 784, 100) == (pytest.approx(140.0, rel=1e-15), False)  # 5x
    assert resolve_scale("hidden_aware", 784, 10)[0] == pytest.approx(14.0, rel=1e-15)
    assert resolve_scale("hidden_aware", 100, 40)[0] == pytest.approx(20.0, rel=1e-15)
    assert resolve_scale("learnable", 784, 20) == (28.0, True)
    assert resolve_scale("learnable", 784, 200) == (28.0, True)  # starts at sqrt(N_s) whatever K
    assert resolve_scale(2.5, 784, 20) == (2.5, False)
    assert resolve_scale(3, 784, 20) == (3.0, False)
    assert resolve_scale(np.float32(0.5), 784, 20) == (0.5, False)


@pytest.mark.parametrize("bad", [0, 0.0, -1.0, math.nan, math.inf, -math.inf, True, False, None, "", "sqrt",
                                 "Learnable", [1.0], b"learnable"])  # fmt: skip
def test_resolve_scale_refuses(bad):
    with pytest.raises(ValueError, match="scale must be"):
        resolve_scale(bad, 784, 20)


@pytest.mark.parametrize("cls", RBM_CLASSES)
def test_approximators_take_the_rules(cls):
    assert cls(784, 4, 20, scale="hidden_aware", seed=0).scale == 28.0
    assert cls(784, 4, 100, scale="hidden_aware", seed=0).scale == pytest.approx(140.0, rel=1e-15)
    fixed = cls(784, 4, 20, scale="sqrt_inputs", seed=0)
    assert not fixed.learns_scale and fixed.scale_alpha == 0.0
    assert "scale" not in fixed.gradient(np.eye(784)[3], 0)
    assert set(fixed.live_arrays()) == set(fixed.params)
    m = cls(784, 4, 20, scale="learnable", seed=0)
    assert m.learns_scale and m.scale == 28.0 and m.scale_alpha == DEFAULT_SCALE_ALPHA == 0.01
    assert m.live_arrays()["scale"] is m._scale
    for name, arr in m.params.items():  # a learned Z does not change the initialisation
        np.testing.assert_array_equal(arr, fixed.params[name])


@pytest.mark.parametrize("cls", RBM_CLASSES)
def test_learnable_argument_checks(cls):
    with pytest.raises(ValueError, match="scale_alpha"):
        cls(N, A, K, scale="learnable", scale_alpha=0.0, seed=0)
    with pytest.raises(ValueError, match="scale_alpha"):
        cls(N, A, K, scale="learnable", scale_alpha=-0.1, seed=0)
    with pytest.raises(ValueError, match="learned Z"):
        cls(N, A, K, scale=2.0, seed=0).start_scale_at(3.0)
    m = cls(N, A, K, scale="learnable", seed=0)
    with pytest.raises(ValueError, match="1"):
        m.start_scale_at(0.5)  # below the floor
    m.start_scale_at(5.0)
    assert m.scale == 5.0


@pytest.mark.parametrize("rule", ["sqrt_inputs", "hidden_aware", 6.0])
@pytest.mark.parametrize("name", ["scaled-ferl", "scaled-eerl"])
def test_method_make_starts_a_learned_scale_at_the_rule(name, rule):
    """Method.make(scale=rule, scale_alpha>0) learns Z from the rule's value (it used to ignore a string
    rule and start at sqrt(N_s): "hidden_aware" with K = 100 gave 28 instead of 140)."""
    m = METHODS[name].make(784, 4, 100, seed=0, scale=rule, weight_init_std=0.03, scale_alpha=0.02)
    assert m.learns_scale and m.scale_alpha == 0.02
    assert m.scale == pytest.approx(resolve_scale(rule, 784, 100)[0], rel=1e-15)


# --------------------------------------------------------------------------------- gradient of Q in Z


def q_at_scale(m, s, a, z):
    old = m._scale[0]
    m._scale[0] = z
    try:
        return m.values(s)[a]
    finally:
        m._scale[0] = old


@pytest.mark.parametrize("z0", [None, 3.0, 40.0])
@pytest.mark.parametrize("cls", RBM_CLASSES)
def test_scale_gradient_against_finite_differences(cls, z0):
    m = learnable(cls)
    if z0 is not None:
        m.start_scale_at(z0)
    z = m.scale
    eps = 1e-6 * z
    for s in states():
        for a in range(A):
            g = m.gradient(s, a)
            assert set(g) == {"W", "U", "b_state", "b_action", "b_hidden", "scale"}
            fd = (q_at_scale(m, s, a, z + eps) - q_at_scale(m, s, a, z - eps)) / (2 * eps)
            assert float(g["scale"]) == pytest.approx(fd, rel=1e-6, abs=1e-10)
            assert float(g["scale"]) == pytest.approx(-m.values(s)[a] / z, rel=1e-13)
            if cls is FreeEnergyQ:
                assert float(g["scale"]) == pytest.approx(m.free_energy(s, a) / z**2, rel=1e-12)
            else:
                assert float(g["scale"]) == pytest.approx(m.expected_energy(s, a) / z**2, rel=1e-12)
    assert m.scale == z  # the finite differences put Z back


@pytest.mark.parametrize("cls", RBM_CLASSES)
def test_other_gradients_with_a_learned_scale(cls):
    """The parameter gradients of a learned Z are those of the same fixed Z."""
    m = learnable(cls)
    fixed = cls(N, A, K, scale=m.scale, seed=1, bias_init_std=0.5)
    fixed.params["W"] *= 30.0
    for s in states():
        for a in range(A):
            g, gf = m.gradient(s, a), fixed.gradient(s, a)
            for name in fixed.params:
                np.testing.assert_array_equal(g[name], gf[name], err_msg=name)


# ------------------------------------------------------------------------------------- learning Z


class OneStep(gym.Env):
    """One fixed observation, and every action ends the episode with reward ``reward``."""

    def __init__(self, obs, n_actions, reward):
        self.obs = np.asarray(obs, dtype=np.float64)
        self.observation_space = spaces.Box(0.0, 1.0, self.obs.shape, dtype=np.float64)
        self.action_space = spaces.Discrete(n_actions)
        self.reward = reward
        self.actions = []

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return self.obs.copy(), {}

    def step(self, action):
        self.actions.append(int(action))
        return self.obs.copy(), self.reward, True, False, {}


@pytest.mark.parametrize("lam", [0.0, 0.8])
@pytest.mark.parametrize("reward", [5.0, -3.0])
@pytest.mark.parametrize("cls", RBM_CLASSES)
def test_one_step_update_of_z_by_hand(cls, reward, lam):
    """A terminal first step: delta = r - Q(s, a), e_Z = dQ/dZ = -Q/Z, Z' = Z + scale_alpha * delta * e_Z."""
    m = learnable(cls, scale_alpha=0.05)
    m.start_scale_at(4.0)
    s = states()[1]
    q_before = m.values(s).copy()
    z = m.scale
    env = OneStep(s, A, reward)
    agent = SarsaLambda(m, alpha=0.01, gamma=0.9, lam=lam, tau0=1.0, tauk=0.0, seed=0)
    agent.run_episode(env, seed=0)
    (a,) = env.actions
    q_sa = q_before[a]
    delta = reward - q_sa
    expected = max(z + 0.05 * delta * (-q_sa / z), SCALE_FLOOR)
    assert expected != z
    assert m.scale == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize("cls", RBM_CLASSES)
def test_z_stays_at_the_floor(cls):
    """A huge step that would take Z below 1 leaves it at exactly 1."""
    m = learnable(cls, scale_alpha=1e6)
    s = states()[0]
    q = m.values(s)
    # Z moves by scale_alpha * delta * (-Q/Z), delta = r - Q: a reward far beyond Q on Q's side pushes Z down
    reward = float(np.max(np.abs(q))) * 10.0 * (1.0 if np.all(q > 0) else -1.0)
    assert np.all(q > 0) or np.all(q < 0)
    agent = SarsaLambda(m, alpha=1e-6, gamma=0.9, lam=0.0, tau0=1.0, tauk=0.0, seed=0)
    agent.run_episode(OneStep(s, A, reward), seed=0)
    assert m.scale == SCALE_FLOOR


def digit_floor_run(method, episodes=6, seed=4, engine=True):
    config = resolve_config("gridworld", method, scale="learnable", episodes=episodes, seed=seed)
    env, agent, env_seed = make_agent(config)
    start = agent.approximator.scale
    if engine:
        out = run(agent, env, episodes, seed=env_seed)
    else:
        recs = agent.learn(env, episodes, seed=env_seed)
        out = {k: np.array([r[k] for r in recs]) for k in ("reward", "steps")}
    return start, agent, out


@pytest.mark.usefixtures("row_traces")  # compared with the Python loop bit for bit
@pytest.mark.parametrize("method", ["scaled-ferl", "scaled-eerl"])
def test_learned_z_on_the_digit_floor(method):
    start, agent, out = digit_floor_run(method)
    m = agent.approximator
    assert start == 28.0 and m.learns_scale
    assert m.scale != start and m.scale >= SCALE_FLOOR and math.isfinite(m.scale)
    start2, agent2, out2 = digit_floor_run(method)
    assert agent2.approximator.scale == m.scale
    np.testing.assert_array_equal(out["steps"], out2["steps"])
    np.testing.assert_array_equal(out["reward"], out2["reward"])
    for name, arr in m.live_arrays().items():
        np.testing.assert_array_equal(arr, agent2.approximator.live_arrays()[name], err_msg=name)
    # the Python loop learns Z exactly as the compiled engine does
    _, agent3, out3 = digit_floor_run(method, engine=False)
    np.testing.assert_array_equal(out["steps"], out3["steps"])
    for name, arr in m.live_arrays().items():
        np.testing.assert_array_equal(arr, agent3.approximator.live_arrays()[name], err_msg=name)


# ------------------------------------------------------------------------------------------ the config


def test_config_records_a_learned_scale():
    config = resolve_config("gridworld", "scaled-ferl", scale="learnable", episodes=10)
    assert config.scale == 28.0 and config.scale_alpha == 0.01
    assert config.alpha == pytest.approx(0.28)  # 0.01 * Z, Z's starting value
    d = config.to_dict()
    assert d["scale"] == 28.0 and d["scale_alpha"] == 0.01
    assert RunConfig(**d) == config
    eerl = resolve_config("gridworld", "eerl", scale="learnable", scale_alpha=0.003, episodes=10)
    assert eerl.scale == 28.0 and eerl.scale_alpha == 0.003
    # a number with scale_alpha > 0 learns Z from there
    from_five = resolve_config("gridworld", "ferl", scale=5.0, scale_alpha=0.02, episodes=10)
    assert from_five.scale == 5.0 and from_five.scale_alpha == 0.02
    _, agent, _ = make_agent(from_five)
    assert agent.approximator.learns_scale and agent.approximator.scale == 5.0
    assert agent.approximator.scale_alpha == 0.02


@pytest.mark.parametrize("method", ["nnrl", "nnrl-silu", "nnrl-dsilu"])
def test_config_refuses_scale_alpha_for_networks(method):
    with pytest.raises(ValueError, match="scale_alpha"):
        resolve_config("gridworld", method, scale_alpha=0.01)
    with pytest.raises(ValueError, match="scale"):
        resolve_config("gridworld", method, scale="learnable")


def test_config_refuses_bad_learned_scales():
    with pytest.raises(ValueError, match="scale_alpha"):
        resolve_config("gridworld", "scaled-ferl", scale="learnable", scale_alpha=0.0)
    with pytest.raises(ValueError, match="scale_alpha"):
        resolve_config("gridworld", "scaled-ferl", scale_alpha=-0.01)
    with pytest.raises(ValueError, match="1"):
        resolve_config("gridworld", "scaled-ferl", scale=0.5, scale_alpha=0.01)


def test_to_dict_leaves_scale_alpha_out_at_zero():
    """Runs recorded before Z could be learned keep their ids: no scale_alpha key at its default 0."""
    config = resolve_config("gridworld", "scaled-ferl", episodes=10)
    assert config.scale_alpha == 0.0
    d = config.to_dict()
    assert "scale_alpha" not in d
    learned = resolve_config("gridworld", "scaled-ferl", scale=28.0, scale_alpha=0.01, episodes=10)
    assert learned.to_dict() == {**d, "scale_alpha": 0.01}
    assert run_id(learned) != run_id(config)
    # the id of the fixed-Z run is the hash of the dict without the key, as before the field existed
    import dataclasses
    import hashlib
    import json

    old = dataclasses.asdict(config)
    for name in ("scale_alpha", "traces", "weight_init_std"):
        old.pop(name)
    blob = json.dumps(old, sort_keys=True, separators=(",", ":"))
    assert run_id(config) == hashlib.sha256(blob.encode()).hexdigest()[: len(run_id(config))]
