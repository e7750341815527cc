"""SarsaLambda against a dense NumPy oracle of gradient-descent Sarsa(lambda) (paper eq. 1-3, 7-10, 13-15).

The oracle below is written from the paper, not from the library: dense trace arrays for every parameter,
e <- gamma*lambda*e + grad Q(s_t, a_t) at the current parameters, delta = r + gamma*Q_t(s', a') - Q_t(s, a)
with both values at the current parameters (0 bootstrap at a terminal state, bootstrap at a truncation),
traces reset at the start of each episode, and the softmax action of eq. 13 drawn with one ``rng.random()``
by inverse CDF over the actions in index order. With ``traces="replacing"`` it applies Singh & Sutton's
(1996) rule as ``ferl.agents.traces`` defines it: e <- grad for every parameter whose input node is on (the
rows of active state nodes, the taken action's row or column, the hidden biases on the bias node), decay
elsewhere. The library's compiled step keeps lazy traces
(``ferl.agents.traces``); it must reproduce the oracle's actions exactly and its parameters to 1e-10.

Also here: the softmax sampler, the temperature schedule (eq. 14), argument validation and divergence.
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import ferl  # noqa: F401  (registers ferl/DigitFloor-v0)
from ferl.agents import traces as traces_module
from ferl.agents.sarsa import DivergedError, SarsaLambda, softmax_sample, temperature
from ferl.approximators.free_energy import FreeEnergyQ
from ferl.approximators.neural_net import NeuralNetQ

N, A, K = 12, 3, 4


# ------------------------------------------------------------------------------------------ the oracle


def _sigmoid(z):
    return 1.0 / (1.0 + np.exp(-z))


class DenseSarsa:
    """Gradient-descent Sarsa(lambda) with dense traces, exactly as in section 2.1-2.3 of the paper."""

    def __init__(self, kind, params, scale, *, alpha, gamma, lam, tau0, tauk, seed, traces="accumulating"):
        assert kind in ("fe", "nn") and traces in ("accumulating", "replacing")
        self.kind, self.traces = kind, traces
        self.params = {k: np.array(v, dtype=np.float64, copy=True) for k, v in params.items()}
        self.scale = float(scale)
        self.alpha, self.gamma, self.lam, self.tau0, self.tauk = alpha, gamma, lam, tau0, tauk
        self.rng = np.random.default_rng(seed)
        self.episode = 0

    def q_all(self, s):
        p = self.params
        if self.kind == "fe":  # -F/Z, eq. 4-6 in closed form
            z = (s @ p["W"] + p["b_hidden"])[None, :] + p["U"]  # (A, K)
            neg_f = s @ p["b_state"] + p["b_action"] + np.logaddexp(0.0, z).sum(axis=1)
            return neg_f / self.scale
        return _sigmoid(s @ p["W"]) @ p["V"]  # section 3

    def grad(self, s, a):
        p = self.params
        if self.kind == "fe":  # eq. 9-10
            Z = self.scale
            h = _sigmoid(s @ p["W"] + p["U"][a] + p["b_hidden"])
            g_u = np.zeros_like(p["U"])
            g_u[a] = h
            g_ba = np.zeros_like(p["b_action"])
            g_ba[a] = 1.0
            return {
                "W": np.outer(s, h) / Z,
                "U": g_u / Z,
                "b_state": s / Z,
                "b_action": g_ba / Z,
                "b_hidden": h / Z,
            }
        d = _sigmoid(s @ p["W"])  # eq. 15
        g_v = np.zeros_like(p["V"])
        g_v[:, a] = d
        return {"W": np.outer(s, d * (1.0 - d) * p["V"][:, a]), "V": g_v}

    def input_on(self, s, a):
        """Per parameter, whether its input node is on at (s, a): where replacing traces are replaced."""
        p = self.params
        rows = np.broadcast_to((s != 0)[:, None], p["W"].shape)
        if self.kind == "fe":
            on_a = np.arange(p["U"].shape[0]) == a
            return {
                "W": rows,
                "U": np.broadcast_to(on_a[:, None], p["U"].shape),
                "b_state": s != 0,
                "b_action": on_a,
                "b_hidden": np.ones(p["b_hidden"].shape, dtype=bool),  # the always-on bias node
            }
        return {"W": rows, "V": np.broadcast_to(np.arange(p["V"].shape[1]) == a, p["V"].shape)}

    def select(self, s, tau):
        """Eq. 13 with one uniform draw: the first action whose cumulative weight exceeds u * total."""
        q = self.q_all(s)
        w = np.exp((q - q.max()) / tau)  # exp(Q/tau) up to a common factor
        cum = np.cumsum(w)
        u = self.rng.random() * cum[-1]
        above = np.flatnonzero(cum > u)
        return int(above[0]) if above.size else len(q) - 1

    def run_episode(self, env, seed=None):
        tau = self.tau0 / (1.0 + self.tauk * self.episode)  # eq. 14
        e = {k: np.zeros_like(v) for k, v in self.params.items()}  # e_0 = 0 at each episode
        obs, _ = env.reset(seed=seed)
        s = np.asarray(obs, dtype=np.float64)
        a = self.select(s, tau)
        total, steps = 0.0, 0
        while True:
            obs, r, terminated, truncated, _ = env.step(a)
            steps += 1
            total += float(r)
            s2 = np.asarray(obs, dtype=np.float64)
            q_sa = self.q_all(s)[a]
            g = self.grad(s, a)
            if terminated:
                a2, q_next = None, 0.0
            else:
                a2 = self.select(s2, tau)
                q_next = self.q_all(s2)[a2]
            delta = r + self.gamma * q_next - q_sa  # eq. 2 / 8
            on = self.input_on(s, a)
            for k in self.params:
                if self.traces == "replacing":  # Singh & Sutton (1996)
                    e[k] = np.where(on[k], g[k], self.gamma * self.lam * e[k])
                else:
                    e[k] = self.gamma * self.lam * e[k] + g[k]  # eq. 3 / 9
                self.params[k] = self.params[k] + self.alpha * delta * e[k]  # eq. 1 / 7
            if terminated or truncated:
                break
            s, a = s2, a2
        record = {"episode": self.episode, "reward": total, "steps": steps, "tau": tau}
        self.episode += 1
        return record


def make_pair(approx, *, seed=123, traces="accumulating", **hyper):
    kind = "fe" if isinstance(approx, FreeEnergyQ) else "nn"
    oracle = DenseSarsa(kind, approx.params, approx.scale, seed=seed, traces=traces, **hyper)
    agent = SarsaLambda(approx, seed=seed, traces=traces, **hyper)
    return agent, oracle


def compare_side_by_side(agent, oracle, env_a, env_o, n_episodes, env_seed, max_total_steps=None):
    """Run both learners episode by episode; returns the total number of steps."""
    total = 0
    for i in range(n_episodes):
        seed = env_seed if i == 0 else None
        rec_a = agent.run_episode(env_a, seed=seed)
        rec_o = oracle.run_episode(env_o, seed=seed)
        assert env_a.episodes[-1] == env_o.episodes[-1], f"actions differ in episode {i}"
        assert rec_a["steps"] == rec_o["steps"] == len(env_o.episodes[-1])
        assert rec_a["episode"] == rec_o["episode"] == i
        assert rec_a["reward"] == pytest.approx(rec_o["reward"], abs=1e-12)
        assert rec_a["tau"] == pytest.approx(rec_o["tau"], rel=1e-15)
        for name, value in oracle.params.items():
            got = agent.approximator.params[name]
            assert np.all(np.isfinite(value))
            assert np.allclose(got, value, rtol=1e-10, atol=1e-12), (
                f"{name} differs after episode {i}: max abs err {np.max(np.abs(got - value)):.3g}"
            )
        total += rec_a["steps"]
        if max_total_steps is not None and total >= max_total_steps:
            break
    return total


HYPER = {"gamma": 0.96, "lam": 0.8, "tau0": 1.0, "tauk": 0.01}


def toy_approx(kind, real_valued=False):
    if kind == "fe_plain":
        return FreeEnergyQ(N, A, K, scale=1.0, seed=4, bias_init_std=0.3)
    if kind == "fe_scaled":
        return FreeEnergyQ(N, A, K, scale="sqrt_inputs", seed=5, bias_init_std=0.3)
    return NeuralNetQ(N, A, K, seed=6)


@pytest.mark.parametrize("real_valued", [False, True], ids=["binary", "real"])
@pytest.mark.parametrize(("kind", "alpha"), [("fe_plain", 0.05), ("fe_scaled", 0.2), ("nn", 0.1)])
def test_oracle_toy_mdp(make_toy_env, kind, alpha, real_valued):
    approx = toy_approx(kind)
    initial = {k: v.copy() for k, v in approx.params.items()}
    agent, oracle = make_pair(approx, alpha=alpha, **HYPER)
    env_a = make_toy_env(max_steps=60, record=True, real_valued=real_valued)
    env_o = make_toy_env(max_steps=60, record=True, real_valued=real_valued)
    total = compare_side_by_side(agent, oracle, env_a, env_o, 40, env_seed=7, max_total_steps=300)
    assert total >= 100
    lengths = [len(ep) for ep in env_o.episodes]
    assert any(n < 60 for n in lengths)  # some episodes end at a terminal state (0 bootstrap) ...
    assert len(lengths) > 3
    moved = max(np.max(np.abs(agent.approximator.params[k] - initial[k])) for k in initial)
    assert moved > 1e-3


@pytest.mark.parametrize(
    ("gamma", "lam", "max_steps", "n_episodes"),
    [(0.96, 0.99, 700, 2), (1.0, 1.0, 150, 2), (0.5, 0.01, 100, 3), (0.9, 0.001, 80, 2)],
    ids=["lam0.99-long", "gamma1-lam1", "tiny-gamma-lambda", "gl-below-fold"],
)
@pytest.mark.parametrize("kind", ["fe_scaled", "nn"])
def test_oracle_many_folds(make_toy_env, kind, gamma, lam, max_steps, n_episodes):
    """Long episodes without terminal states: c = (gamma*lambda)^t crosses FOLD_BELOW many times."""
    approx = toy_approx(kind)
    agent, oracle = make_pair(approx, alpha=0.01, gamma=gamma, lam=lam, tau0=1.0, tauk=0.01)
    env_a = make_toy_env(max_steps=max_steps, record=True, terminal=(), real_valued=True)
    env_o = make_toy_env(max_steps=max_steps, record=True, terminal=(), real_valued=True)
    total = compare_side_by_side(agent, oracle, env_a, env_o, n_episodes, env_seed=3)
    assert total == n_episodes * max_steps  # every episode truncated (bootstrapped) at max_steps
    if gamma * lam < 1.0:
        folds_per_episode = max_steps * math.log(gamma * lam) / math.log(traces_module.FOLD_BELOW)
        assert folds_per_episode >= 3


@pytest.mark.parametrize(("gamma", "lam"), [(0.96, 0.0), (0.0, 0.8)], ids=["lam0", "gamma0"])
def test_oracle_zero_trace_decay(make_toy_env, gamma, lam):
    approx = toy_approx("fe_plain")
    agent, oracle = make_pair(approx, alpha=0.05, gamma=gamma, lam=lam, tau0=1.0, tauk=0.01)
    env_a = make_toy_env(max_steps=40, record=True)
    env_o = make_toy_env(max_steps=40, record=True)
    compare_side_by_side(agent, oracle, env_a, env_o, 5, env_seed=1)


DIGIT_FLOOR_CASES = {
    # Table 1, gridworld task: scaled FERL alpha = 0.01 * Z (Z = 28), FERL and NNRL alpha = 0.001
    "scaled_ferl": (lambda: FreeEnergyQ(784, 4, 20, scale="sqrt_inputs", seed=0), 0.01 * 28),
    "ferl": (lambda: FreeEnergyQ(784, 4, 20, scale=1.0, seed=1), 0.001),
    "nnrl": (lambda: NeuralNetQ(784, 4, 20, seed=2), 0.001),
}


@pytest.mark.parametrize("case", list(DIGIT_FLOOR_CASES))
def test_oracle_digit_floor(recorder, case):
    make, alpha = DIGIT_FLOOR_CASES[case]
    approx = make()
    initial = {k: v.copy() for k, v in approx.params.items()}
    agent, oracle = make_pair(approx, alpha=alpha, seed=11, **HYPER)
    env_a = recorder(gym.make("ferl/DigitFloor-v0"))
    env_o = recorder(gym.make("ferl/DigitFloor-v0"))
    total = compare_side_by_side(agent, oracle, env_a, env_o, 40, env_seed=5, max_total_steps=300)
    assert total >= 200
    changed = max(np.max(np.abs(agent.approximator.params[k] - initial[k])) for k in initial)
    assert changed > 1e-4


def test_learn_equals_run_episode_loop(make_toy_env):
    """learn(env, n, seed) is run_episode with the seed on the first reset only."""
    a1 = SarsaLambda(toy_approx("fe_scaled"), alpha=0.2, seed=9, **HYPER)
    a2 = SarsaLambda(toy_approx("fe_scaled"), alpha=0.2, seed=9, **HYPER)
    seen = []
    recs1 = a1.learn(make_toy_env(), 8, seed=2, callback=seen.append)
    env2 = make_toy_env()
    recs2 = [a2.run_episode(env2, seed=2 if i == 0 else None) for i in range(8)]
    assert recs1 == recs2 == seen
    assert [r["episode"] for r in recs1] == list(range(8))
    assert a1.episodes_done == 8
    for k in a1.approximator.params:
        np.testing.assert_array_equal(a1.approximator.params[k], a2.approximator.params[k])


def test_learn_is_deterministic_and_seed_dependent(make_toy_env):
    def go(agent_seed, env_seed):
        agent = SarsaLambda(toy_approx("nn"), alpha=0.1, seed=agent_seed, **HYPER)
        recs = agent.learn(make_toy_env(), 6, seed=env_seed)
        return recs, agent.approximator.params

    r1, p1 = go(1, 1)
    r2, p2 = go(1, 1)
    r3, p3 = go(2, 1)
    assert r1 == r2
    np.testing.assert_array_equal(p1["W"], p2["W"])
    assert r1 != r3 or not np.array_equal(p1["W"], p3["W"])


@pytest.mark.parametrize("kind", ["fe_scaled", "nn"])
def test_learner_and_approximator_share_the_input_weights(make_toy_env, kind):
    """The learner keeps W (and b_state) in its input layer; the approximator's arrays are views of it."""
    approx = toy_approx(kind)
    before = {name: arr.copy() for name, arr in approx.params.items()}
    agent = SarsaLambda(approx, alpha=0.2, seed=0, **HYPER)
    names = ["W", "b_state"] if kind == "fe_scaled" else ["W"]
    for name in names:
        assert np.shares_memory(approx.params[name], agent.traces.layer), name
        np.testing.assert_array_equal(approx.params[name], before[name])
    state = np.zeros(N)
    state[[0, 2]] = 1.0
    q_before = approx.values(state)
    agent.learn(make_toy_env(), 3, seed=0)
    for name in names:
        assert not np.array_equal(approx.params[name], before[name]), name
    assert not np.array_equal(approx.values(state), q_before)  # the approximator sees the learned weights
    width = agent.traces.width
    np.testing.assert_array_equal(agent.traces.layer[:, :K], approx.params["W"])
    np.testing.assert_array_equal(agent.traces.layer[:, width:], 0.0)  # no trace left between episodes


def test_traces_are_clean_between_episodes(make_toy_env):
    agent = SarsaLambda(toy_approx("fe_scaled"), alpha=0.2, seed=0, **HYPER)
    agent.learn(make_toy_env(), 3, seed=0)
    tr = agent.traces
    for arr in (tr.layer[:, tr.width :], tr.head, tr.head_f64):  # every lazy and dense trace
        np.testing.assert_array_equal(arr, 0.0)
    np.testing.assert_array_equal(tr.scalars, [1.0, 0.0])
    assert tr.n_touched[0] == 0 and not tr.touched.any()


# ------------------------------------------------------------------------------------------ softmax


def boltzmann(q, tau):
    w = np.exp((np.asarray(q) - np.max(q)) / tau)
    return w / w.sum()


@pytest.mark.parametrize(
    ("q", "tau"),
    [
        ([0.3, -0.5, 1.2, 0.0], 0.7),
        ([0.3, -0.5, 1.2, 0.0], 5.0),
        ([1000.0, 1001.0, 999.0], 1.0),
        ([0.0, 0.0], 1.0),
    ],
)
def test_softmax_frequencies(q, tau):
    q = np.array(q)
    rng = np.random.default_rng(2024)
    n = 20000
    counts = np.bincount([softmax_sample(q, tau, rng) for _ in range(n)], minlength=len(q))
    assert counts.size == len(q)
    p = boltzmann(q, tau)
    sigma = np.sqrt(n * p * (1 - p))
    assert np.all(np.abs(counts - n * p) <= 3 * sigma + 1e-9), (counts, n * p)


def test_softmax_uses_one_uniform_by_inverse_cdf():
    q = np.array([0.2, -1.0, 0.7, 0.1])
    tau = 0.5
    p = boltzmann(q, tau)
    rng = np.random.default_rng(77)
    twin = np.random.default_rng(77)
    for _ in range(3000):
        a = softmax_sample(q, tau, rng)
        u = twin.random()
        expected = int(np.flatnonzero(np.cumsum(p) > u * np.cumsum(p)[-1])[0])
        assert a == expected
    assert rng.random() == twin.random()  # the streams are still in step: one draw per call


def test_softmax_tiny_tau_is_argmax():
    rng = np.random.default_rng(0)
    for q in ([0.1, 0.5, 0.3], [2.0, -1.0, 1.999], [-5.0, -4.0, -4.5, -6.0]):
        q = np.array(q)
        assert {softmax_sample(q, 1e-9, rng) for _ in range(300)} == {int(np.argmax(q))}


@pytest.mark.parametrize("q", [[np.nan, 0.0, 0.0], [0.0, np.inf, 0.0], [np.inf, np.inf, 0.0]])
def test_softmax_non_finite_returns_minus_one(q):
    assert softmax_sample(np.array(q), 1.0, np.random.default_rng(0)) == -1


@pytest.mark.parametrize("q", [[0.0, np.nan, 0.0], [0.0, 0.0, np.nan], [1.0, np.nan, np.nan]])
def test_softmax_nan_not_first_returns_minus_one(q):
    assert softmax_sample(np.array(q), 1.0, np.random.default_rng(0)) == -1


# ------------------------------------------------------------------------------------------ temperature


def test_temperature_schedule_eq14():
    assert temperature(1.0, 0.001, 0) == 1.0
    assert temperature(2.0, 0.0005, 1000) == pytest.approx(2.0 / 1.5)
    assert temperature(0.5, 0.01, 100) == pytest.approx(0.25)
    assert temperature(1.0, 0.0, 10**6) == 1.0
    for i in (0, 1, 7, 5000):
        assert temperature(1.3, 0.02, i) == pytest.approx(1.3 / (1 + 0.02 * i), rel=1e-15)


def test_agent_temperature_and_records(make_toy_env):
    agent = SarsaLambda(toy_approx("fe_plain"), alpha=0.05, gamma=0.96, lam=0.8, tau0=2.0, tauk=0.5, seed=0)
    assert agent.temperature() == 2.0
    assert agent.temperature(4) == pytest.approx(2.0 / 3.0)
    recs = agent.learn(make_toy_env(), 5, seed=0)
    assert [r["tau"] for r in recs] == pytest.approx([2.0 / (1 + 0.5 * i) for i in range(5)], rel=1e-15)
    assert agent.temperature() == pytest.approx(2.0 / 3.5)


def test_act_returns_valid_action_and_follows_softmax():
    approx = FreeEnergyQ(N, A, K, seed=3)
    approx.params["U"][:] = [[0.0] * K, [0.5] * K, [-0.5] * K]
    agent = SarsaLambda(approx, alpha=0.1, gamma=0.9, lam=0.5, tau0=1.0, tauk=0.0, seed=0)
    s = np.zeros(N)
    s[:3] = 1
    counts = np.bincount([agent.act(s) for _ in range(6000)], minlength=A)
    p = boltzmann(approx.values(s), 1.0)
    assert np.all(np.abs(counts - 6000 * p) <= 3 * np.sqrt(6000 * p * (1 - p)))
    assert {agent.act(s, tau=1e-9) for _ in range(50)} == {int(np.argmax(approx.values(s)))}
    with pytest.raises(ValueError, match="state"):
        agent.act(np.zeros(N + 1))


def test_act_at_tau_zero_is_greedy_with_ties_to_the_lowest_action():
    approx = FreeEnergyQ(N, A, K, seed=3)
    approx.params["U"][:] = [[-0.5] * K, [0.5] * K, [0.5] * K]  # actions 1 and 2 tie
    agent = SarsaLambda(approx, alpha=0.1, gamma=0.9, lam=0.5, tau0=1.0, tauk=0.0, seed=0)
    s = np.zeros(N)
    s[:3] = 1
    state = agent.rng.bit_generator.state
    assert {agent.act(s, tau=0) for _ in range(20)} == {1}
    assert agent.rng.bit_generator.state == state  # the greedy action draws nothing
    for bad in (-0.1, float("nan"), float("inf"), "0"):
        with pytest.raises(ValueError, match="tau"):
            agent.act(s, tau=bad)


# ------------------------------------------------------------------------------------------ validation


@pytest.mark.parametrize(
    ("name", "value"),
    [
        ("alpha", 0.0),
        ("alpha", -0.1),
        ("alpha", float("nan")),
        ("alpha", float("inf")),
        ("gamma", 1.01),
        ("gamma", -0.1),
        ("lam", 1.5),
        ("lam", -0.01),
        ("tau0", 0.0),
        ("tau0", -1.0),
        ("tauk", -0.001),
        ("tauk", "0.1"),
        ("gamma", True),
    ],
)
def test_sarsa_validation_names_parameter(name, value):
    kwargs = {"alpha": 0.1, "gamma": 0.9, "lam": 0.8, "tau0": 1.0, "tauk": 0.01, name: value}
    with pytest.raises(ValueError, match=name):
        SarsaLambda(FreeEnergyQ(N, A, K, seed=0), **kwargs)


def test_sarsa_rejects_non_approximator():
    with pytest.raises(ValueError, match="approximator"):
        SarsaLambda(object(), alpha=0.1, gamma=0.9, lam=0.8, tau0=1.0, tauk=0.01)


@pytest.mark.parametrize("n", [-1, 1.5, True, "3"])
def test_learn_rejects_bad_episode_count(make_toy_env, n):
    agent = SarsaLambda(FreeEnergyQ(N, A, K, seed=0), alpha=0.1, **HYPER)
    with pytest.raises(ValueError, match="n_episodes"):
        agent.learn(make_toy_env(), n)


def test_boundary_values_accepted(make_toy_env):
    agent = SarsaLambda(FreeEnergyQ(N, A, K, seed=0), alpha=1e-9, gamma=1.0, lam=1.0, tau0=1e-6, tauk=0.0)
    assert agent.learn(make_toy_env(), 0) == []


# ------------------------------------------------------------------------------------------ divergence


def test_nan_parameter_raises_diverged_with_episode_index(make_toy_env):
    agent = SarsaLambda(toy_approx("fe_scaled"), alpha=0.2, seed=0, **HYPER)
    env = make_toy_env()
    agent.learn(env, 3, seed=0)
    agent.approximator.params["U"][:] = np.nan
    seen = []
    with pytest.raises(DivergedError, match="episode 3") as info:
        agent.learn(env, 5, callback=seen.append)
    assert info.value.episode == 3
    assert seen == []
    assert agent.episodes_done == 3


def test_nan_input_weight_raises_diverged(make_toy_env):
    agent = SarsaLambda(toy_approx("nn"), alpha=0.1, seed=0, **HYPER)
    agent.approximator.params["W"][0, 0] = np.nan  # input 0 is on in every toy state
    with pytest.raises(DivergedError) as info:
        agent.learn(make_toy_env(), 2, seed=0)
    assert info.value.episode == 0


@pytest.mark.parametrize("kind", ["fe_plain", "nn"])
def test_huge_alpha_diverges_in_a_later_episode(make_toy_env, kind):
    agent = SarsaLambda(toy_approx(kind), alpha=1000.0, seed=0, **HYPER)
    seen = []
    with pytest.raises(DivergedError) as info:
        agent.learn(make_toy_env(), 200, seed=0, callback=seen.append)
    assert info.value.episode == len(seen) == agent.episodes_done
    assert info.value.episode > 0
    assert f"episode {info.value.episode}" in str(info.value)
    assert [r["episode"] for r in seen] == list(range(len(seen)))


def test_nan_in_one_action_row_raises_diverged():
    env = gym.make("ferl/DigitFloor-v0", max_episode_steps=50)
    approx = FreeEnergyQ(784, 4, 20, scale="sqrt_inputs", seed=0)
    approx.params["U"][1] = np.nan  # Q(s, East) is NaN in every state
    agent = SarsaLambda(approx, alpha=0.28, seed=0, **HYPER)
    with pytest.raises(DivergedError):
        agent.learn(env, 3, seed=0)


def test_a_replaced_random_generator_is_the_one_learn_draws_from(make_toy_env):
    hyper = {"alpha": 0.1, "gamma": 0.9, "lam": 0.8, "tau0": 1.0, "tauk": 0.0}
    agent = SarsaLambda(FreeEnergyQ(N, A, K, seed=0), seed=1, **hyper)
    env = make_toy_env()
    agent.learn(env, 2, seed=0)
    old, agent.rng = agent.rng, np.random.default_rng(2)
    old_state, new_state = old.bit_generator.state, agent.rng.bit_generator.state
    agent.learn(env, 2)
    assert old.bit_generator.state == old_state
    assert agent.rng.bit_generator.state != new_state


# ------------------------------------------------------------------------------------------ replacing traces


@pytest.mark.parametrize("real_valued", [False, True], ids=["binary", "real"])
@pytest.mark.parametrize(("kind", "alpha"), [("fe_plain", 0.05), ("fe_scaled", 0.2), ("nn", 0.1)])
def test_replacing_traces_oracle_toy_mdp(make_toy_env, kind, alpha, real_valued):
    agent, oracle = make_pair(toy_approx(kind), alpha=alpha, traces="replacing", **HYPER)
    assert isinstance(agent.traces, traces_module.ReplacingTraces) and agent.trace_type == "replacing"
    env_a = make_toy_env(max_steps=60, record=True, real_valued=real_valued)
    env_o = make_toy_env(max_steps=60, record=True, real_valued=real_valued)
    assert compare_side_by_side(agent, oracle, env_a, env_o, 40, env_seed=7, max_total_steps=300) >= 100


@pytest.mark.parametrize(("gamma", "lam", "max_steps"), [(0.96, 0.99, 700), (0.9, 0.001, 80)])
@pytest.mark.parametrize("kind", ["fe_scaled", "nn"])
def test_replacing_traces_oracle_many_folds(make_toy_env, kind, gamma, lam, max_steps):
    """Replaced rows between folds of the lazy layer (c crosses FOLD_BELOW many times per episode)."""
    hyper = {"gamma": gamma, "lam": lam, "tau0": 1.0, "tauk": 0.01}
    agent, oracle = make_pair(toy_approx(kind), alpha=0.01, traces="replacing", **hyper)
    env_a = make_toy_env(max_steps=max_steps, record=True, terminal=(), real_valued=True)
    env_o = make_toy_env(max_steps=max_steps, record=True, terminal=(), real_valued=True)
    assert compare_side_by_side(agent, oracle, env_a, env_o, 2, env_seed=3) == 2 * max_steps


@pytest.mark.parametrize("case", list(DIGIT_FLOOR_CASES))
def test_replacing_traces_oracle_digit_floor(recorder, case):
    make, alpha = DIGIT_FLOOR_CASES[case]
    agent, oracle = make_pair(make(), alpha=alpha, seed=11, traces="replacing", **HYPER)
    env_a = recorder(gym.make("ferl/DigitFloor-v0"))
    env_o = recorder(gym.make("ferl/DigitFloor-v0"))
    assert compare_side_by_side(agent, oracle, env_a, env_o, 40, env_seed=5, max_total_steps=300) >= 200


def test_replacing_and_accumulating_traces_learn_differently(make_toy_env):
    """The trace type reaches the kernel: the same seeds give other parameters (and the oracle of the other
    type disagrees with each)."""
    learned = {}
    for traces in traces_module.TRACE_TYPES:
        agent = SarsaLambda(toy_approx("fe_plain"), alpha=0.05, seed=1, traces=traces, **HYPER)
        agent.learn(make_toy_env(), 5, seed=2)
        learned[traces] = agent.approximator.params
    for name, value in learned["accumulating"].items():
        assert not np.allclose(value, learned["replacing"][name], rtol=1e-6, atol=1e-9), name
    agent, _ = make_pair(toy_approx("fe_plain"), alpha=0.05, traces="replacing", **HYPER)
    _, other = make_pair(toy_approx("fe_plain"), alpha=0.05, traces="accumulating", **HYPER)
    with pytest.raises(AssertionError):
        compare_side_by_side(
            agent, other, make_toy_env(record=True), make_toy_env(record=True), 5, env_seed=7
        )


@pytest.mark.parametrize("traces", ["replace", "", None, "Accumulating"])
def test_bad_trace_type_is_refused_before_the_weights_move(traces):
    approx = FreeEnergyQ(N, A, K, seed=0)
    W = approx.params["W"]
    with pytest.raises(ValueError, match="traces must be one of accumulating, replacing"):
        SarsaLambda(approx, alpha=0.1, traces=traces, **HYPER)
    assert approx.params["W"] is W
