"""ferl.engine.run (the compiled digit-floor loop) against SarsaLambda.learn (the Python loop).

On the same seeds both must give identical episodes (rewards, steps, temperatures), for scaled FERL, plain
FERL and NNRL; chunking must not change anything; runs must be deterministic; divergence must raise
DivergedError carrying the records of the episodes before it. Every test runs twice: with the row traces,
whose parameters must equal the Python loop's bit for bit, and with the per-state traces of
``ferl.agents.image_traces`` (the digit floor's default), the same algorithm in another order, whose
parameters must equal them to rounding.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import ferl  # noqa: F401  (registers ferl/DigitFloor-v0)
from ferl.agents.sarsa import DivergedError, SarsaLambda
from ferl.approximators.free_energy import FreeEnergyQ
from ferl.approximators.neural_net import NeuralNetQ
from ferl.engine import load_kernels, run, runner

HYPER = {"gamma": 0.96, "lam": 0.8, "tau0": 1.0, "tauk": 0.01}
KEYS = ("episode", "reward", "steps", "tau")

CASES = {
    # Table 1, gridworld task (alpha = 0.01 * Z for scaled FERL, Z = sqrt(784) = 28)
    "scaled_ferl": (lambda: FreeEnergyQ(784, 4, 20, scale="sqrt_inputs", seed=0), 0.28),
    "ferl": (lambda: FreeEnergyQ(784, 4, 20, scale=1.0, seed=1), 0.001),
    "nnrl": (lambda: NeuralNetQ(784, 4, 20, seed=2), 0.001),
}


@pytest.fixture(params=["rows", "images"], autouse=True)
def input_layer(request, monkeypatch):
    """The form of the input layer's traces in the digit floor's compiled loop (module docstring)."""
    monkeypatch.setattr(runner, "IMAGE_TRACES", request.param == "images")
    return request.param


def make_agent(case, seed=3, **overrides):
    make, alpha = CASES[case]
    return SarsaLambda(make(), **{"alpha": alpha, "seed": seed, **HYPER, **overrides})


def as_arrays(records):
    return {k: np.array([r[k] for r in records]) for k in KEYS}


def assert_same_records(a, b):
    for k in KEYS:
        np.testing.assert_array_equal(np.asarray(a[k]), np.asarray(b[k]), err_msg=k)


def assert_same_params(agent_a, agent_b, layer="rows", rtol=1e-9):
    """Bit for bit, or to rounding (``rtol``) when one of the two ran with ``layer="images"`` and the other
    did not."""
    pa, pb = agent_a.approximator.params, agent_b.approximator.params
    assert set(pa) == set(pb)
    for name in pa:
        if layer == "rows":
            np.testing.assert_array_equal(pa[name], pb[name], err_msg=name)
        else:
            np.testing.assert_allclose(pa[name], pb[name], rtol=rtol, atol=1e-12, err_msg=name)


@pytest.mark.parametrize("case", list(CASES))
def test_engine_equals_learn(case, input_layer):
    n = 15
    engine_agent, python_agent = make_agent(case), make_agent(case)
    initial = {k: v.copy() for k, v in engine_agent.approximator.params.items()}
    out = run(engine_agent, gym.make("ferl/DigitFloor-v0"), n, seed=21)
    ref = python_agent.learn(gym.make("ferl/DigitFloor-v0"), n, seed=21)
    assert len(out["reward"]) == n
    assert_same_records(out, as_arrays(ref))
    np.testing.assert_array_equal(out["episode"], np.arange(n))
    assert_same_params(engine_agent, python_agent, input_layer)
    assert engine_agent.episodes_done == python_agent.episodes_done == n
    assert sum(r["steps"] for r in ref) > 100
    assert not np.array_equal(engine_agent.approximator.params["W"], initial["W"])  # it learned


@pytest.mark.parametrize("case", list(CASES))
def test_engine_equals_learn_with_replacing_traces(case):
    """Replacing traces (ferl.agents.traces) in both loops: identical episodes and parameters, and not
    those of accumulating traces."""
    n = 15
    engine_agent, python_agent = make_agent(case, traces="replacing"), make_agent(case, traces="replacing")
    out = run(engine_agent, gym.make("ferl/DigitFloor-v0"), n, seed=21)
    ref = python_agent.learn(gym.make("ferl/DigitFloor-v0"), n, seed=21)
    assert_same_records(out, as_arrays(ref))
    assert_same_params(engine_agent, python_agent)  # exact: the per-state traces are for accumulating ones
    accumulating = make_agent(case)
    run(accumulating, gym.make("ferl/DigitFloor-v0"), n, seed=21)
    assert not np.array_equal(accumulating.approximator.params["W"], engine_agent.approximator.params["W"])


@pytest.mark.parametrize("case", ["scaled_ferl", "nnrl"])
def test_engine_equals_learn_with_truncation(case, input_layer):
    """A short time limit: both loops must stop (and bootstrap) at the same step."""
    n = 12
    engine_agent, python_agent = make_agent(case), make_agent(case)
    out = run(engine_agent, gym.make("ferl/DigitFloor-v0", max_episode_steps=9), n, seed=4)
    ref = python_agent.learn(gym.make("ferl/DigitFloor-v0", max_episode_steps=9), n, seed=4)
    assert_same_records(out, as_arrays(ref))
    assert_same_params(engine_agent, python_agent, input_layer)
    assert np.any(out["steps"] == 9) and np.all(out["steps"] <= 9)


def test_engine_continues_like_learn(input_layer):
    """A second run without a seed continues the schedule and the environment's stream, as learn does."""
    engine_agent, python_agent = make_agent("scaled_ferl"), make_agent("scaled_ferl")
    env_e, env_p = gym.make("ferl/DigitFloor-v0"), gym.make("ferl/DigitFloor-v0")
    first = run(engine_agent, env_e, 6, seed=8)
    second = run(engine_agent, env_e, 6)
    ref1 = python_agent.learn(env_p, 6, seed=8)
    ref2 = python_agent.learn(env_p, 6)
    assert_same_records(first, as_arrays(ref1))
    assert_same_records(second, as_arrays(ref2))
    np.testing.assert_array_equal(second["episode"], np.arange(6, 12))
    np.testing.assert_allclose(second["tau"], [1.0 / (1 + 0.01 * i) for i in range(6, 12)], rtol=1e-15)
    assert_same_params(engine_agent, python_agent, input_layer)


@pytest.mark.parametrize("case", ["scaled_ferl", "ferl", "nnrl"])
def test_chunked_equals_single_chunk(case):
    n = 20
    a, b = make_agent(case), make_agent(case)
    calls = []
    out_chunked = run(a, gym.make("ferl/DigitFloor-v0"), n, seed=2, chunk=7, on_chunk=calls.append)
    out_single = run(b, gym.make("ferl/DigitFloor-v0"), n, seed=2)
    assert_same_records(out_chunked, out_single)
    assert_same_params(a, b)
    assert [len(c["reward"]) for c in calls] == [7, 14, 20]
    assert_same_records(calls[-1], out_single)


@pytest.mark.parametrize("env_id", ["ferl/DigitFloor-v0", "ferl/VisualNavigation-v0"])
def test_loading_the_kernels_first_changes_nothing(env_id):
    """``load_kernels`` (what ``train`` calls before timing) runs no episode: the run after it is the same."""
    if env_id.startswith("ferl/Visual"):
        model = lambda: NeuralNetQ(738 * 9 + 3, 5, 20, seed=0)  # noqa: E731  (4 goals)
        make = lambda: SarsaLambda(model(), alpha=0.001, seed=3, **HYPER)  # noqa: E731
        kwargs = {"max_episode_steps": 50}
    else:
        make, kwargs = (lambda: make_agent("nnrl")), {}
    a, b = make(), make()
    env_a, env_b = gym.make(env_id, **kwargs), gym.make(env_id, **kwargs)
    assert load_kernels(a, env_a, seed=4) >= 0.0
    assert a.episodes_done == 0
    assert_same_records(run(a, env_a, 4, seed=4), run(b, env_b, 4, seed=4))
    assert_same_params(a, b)


def test_determinism_and_seed_dependence():
    def go(env_seed, agent_seed):
        agent = make_agent("scaled_ferl", seed=agent_seed)
        out = run(agent, gym.make("ferl/DigitFloor-v0"), 10, seed=env_seed)
        return out, agent

    out1, a1 = go(1, 1)
    out2, a2 = go(1, 1)
    assert_same_records(out1, out2)
    assert_same_params(a1, a2)
    for other_env, other_agent in ((2, 1), (1, 2)):
        out3, a3 = go(other_env, other_agent)
        assert not np.array_equal(out1["steps"], out3["steps"]) or not np.array_equal(
            a1.approximator.params["W"], a3.approximator.params["W"]
        )
        assert not np.array_equal(a1.approximator.params["U"], a3.approximator.params["U"])


def test_non_digit_floor_env_falls_back_to_learn(make_toy_env):
    a = SarsaLambda(FreeEnergyQ(12, 3, 4, seed=0), alpha=0.1, seed=0, **HYPER)
    b = SarsaLambda(FreeEnergyQ(12, 3, 4, seed=0), alpha=0.1, seed=0, **HYPER)
    out = run(a, make_toy_env(), 5, seed=3)
    ref = b.learn(make_toy_env(), 5, seed=3)
    assert_same_records(out, as_arrays(ref))
    assert_same_params(a, b)


@pytest.mark.parametrize(
    ("env_id", "n_inputs", "n_actions"),
    [
        ("ferl/DigitFloor-v0", 783, 4),
        ("ferl/DigitFloor-v0", 784, 5),
        ("ferl/VisualNavigation-v0", 738 * 6 + 3, 5),
    ],
)
def test_a_learner_that_does_not_fit_the_environment_is_refused(env_id, n_inputs, n_actions):
    """The kernels do not check indices, so a wrong size must be caught before they run, on every path."""
    agent = SarsaLambda(NeuralNetQ(n_inputs, n_actions, 5, seed=0), alpha=0.001, seed=0, **HYPER)
    env = gym.make(env_id)  # the robot task's default is 4 goals: 738 * 9 + 3 inputs
    for call in (lambda: run(agent, env, 1, seed=0), lambda: load_kernels(agent, env, seed=0),
                 lambda: agent.learn(env, 1, seed=0)):  # fmt: skip
        with pytest.raises(ValueError, match=f"approximator has {n_inputs} inputs and {n_actions} actions"):
            call()
    assert agent.episodes_done == 0


@pytest.mark.parametrize("n", [-1, 2.0, True])
def test_bad_episode_count(n):
    with pytest.raises(ValueError, match="n_episodes"):
        run(make_agent("ferl"), gym.make("ferl/DigitFloor-v0"), n)


def test_zero_episodes():
    agent = make_agent("ferl")
    out = run(agent, gym.make("ferl/DigitFloor-v0"), 0, seed=0)
    assert all(len(out[k]) == 0 for k in KEYS)
    assert agent.episodes_done == 0


# ------------------------------------------------------------------------------------------ divergence


def test_engine_divergence_from_nan_parameter():
    agent = make_agent("scaled_ferl")
    env = gym.make("ferl/DigitFloor-v0")
    run(agent, env, 3, seed=0)
    agent.approximator.params["W"][:] = np.nan
    with pytest.raises(DivergedError) as info:
        run(agent, env, 5)
    assert info.value.episode == 3
    assert all(len(info.value.records[k]) == 0 for k in KEYS)
    assert agent.episodes_done == 3


@pytest.mark.parametrize(("case", "alpha"), [("scaled_ferl", 200.0), ("ferl", 1.0), ("nnrl", 0.2)])
def test_engine_divergence_matches_learn(case, alpha, input_layer):
    """Huge alpha: both loops diverge in the same episode; the engine's error carries the records before."""
    n = 300
    engine_agent = make_agent(case, alpha=alpha)
    python_agent = make_agent(case, alpha=alpha)
    calls = []
    with pytest.raises(DivergedError) as info:
        run(engine_agent, gym.make("ferl/DigitFloor-v0"), n, seed=1, chunk=4, on_chunk=calls.append)
    seen = []
    with pytest.raises(DivergedError) as ref_info:
        python_agent.learn(gym.make("ferl/DigitFloor-v0"), n, seed=1, callback=seen.append)
    episode = info.value.episode
    assert episode == ref_info.value.episode > 0
    assert f"episode {episode}" in str(info.value)
    records = info.value.records
    assert len(records["reward"]) == episode == len(seen)
    np.testing.assert_array_equal(records["episode"], np.arange(episode))
    assert_same_records(records, as_arrays(seen))
    assert_same_records(calls[-1], records)
    assert engine_agent.episodes_done == python_agent.episodes_done == episode
    # diverging weights (~1e49 here) magnify the rounding differences of the per-state traces
    assert_same_params(engine_agent, python_agent, input_layer, rtol=1e-3)
