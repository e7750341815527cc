"""Every method of ferl.methods learns the same way in the compiled engine and in the Python loop, and the
expected-energy method learns the digit floor.

As tests/engine/test_engine_equivalence.py does for the paper's three methods: on the same seeds
``ferl.engine.run`` and ``SarsaLambda.learn`` must give identical episodes (rewards, steps, temperatures) and
bit-identical live arrays (parameters, and a learned Z), here for every method of the table, with the
default and with replacing traces, and for the RBM methods with a learned Z. Then one fixed-seed run of
scaled EERL must solve the digit floor.
"""

from __future__ import annotations

import numpy as np
import pytest

from ferl.engine import run
from ferl.experiments.config import resolve_config
from ferl.experiments.train import make_agent
from ferl.methods import METHODS

pytestmark = pytest.mark.usefixtures("row_traces")  # bit for bit against SarsaLambda.learn

KEYS = ("episode", "reward", "steps", "tau")
RBM_METHODS = [name for name, m in METHODS.items() if m.has_scale]


def as_arrays(records):
    return {k: np.array([r[k] for r in records]) for k in KEYS}


def assert_same_records(a, b):
    for k in KEYS:
        np.testing.assert_array_equal(np.asarray(a[k]), np.asarray(b[k]), err_msg=k)


def assert_same_live_arrays(agent_a, agent_b):
    la, lb = agent_a.approximator.live_arrays(), agent_b.approximator.live_arrays()
    assert set(la) == set(lb)
    for name in la:
        np.testing.assert_array_equal(la[name], lb[name], err_msg=name)


def engine_and_python(method, n, seed=5, **overrides):
    config = resolve_config("gridworld", method, episodes=n, seed=seed, **overrides)
    env_e, engine_agent, env_seed = make_agent(config)
    env_p, python_agent, env_seed_p = make_agent(config)
    assert env_seed == env_seed_p
    initial = {k: v.copy() for k, v in engine_agent.approximator.live_arrays().items()}
    out = run(engine_agent, env_e, n, seed=env_seed)
    ref = python_agent.learn(env_p, n, seed=env_seed)
    return out, ref, engine_agent, python_agent, initial


def test_the_table_holds_the_new_methods():
    assert set(METHODS) >= {"scaled-ferl", "ferl", "nnrl", "eerl", "scaled-eerl", "nnrl-silu", "nnrl-dsilu"}


# Each (method, trace type, dtype) compiles engine loops of its own (about 20 s each on a 2-core machine):
# replacing traces and float32 are checked for one RBM and one network method beyond the paper's three,
# whose cases tests/engine covers.
@pytest.mark.parametrize(
    ("method", "traces"),
    [(m, "accumulating") for m in METHODS] + [("eerl", "replacing"), ("nnrl-dsilu", "replacing")],
)
def test_engine_equals_learn(method, traces):
    n = 8
    out, ref, engine_agent, python_agent, initial = engine_and_python(method, n, traces=traces)
    assert len(out["reward"]) == n
    assert_same_records(out, as_arrays(ref))
    np.testing.assert_array_equal(out["episode"], np.arange(n))
    assert_same_live_arrays(engine_agent, python_agent)
    assert engine_agent.episodes_done == python_agent.episodes_done == n
    assert sum(r["steps"] for r in ref) > 50
    for name, arr in engine_agent.approximator.params.items():  # every parameter learned
        assert not np.array_equal(arr, initial[name]), name
    spec = METHODS[method]
    a = engine_agent.approximator
    assert type(a) is spec.approximator
    for key, value in spec.options.items():
        assert getattr(a, key) == value


@pytest.mark.parametrize("method", RBM_METHODS)
def test_engine_equals_learn_with_a_learned_scale(method):
    n = 8
    out, ref, engine_agent, python_agent, initial = engine_and_python(method, n, scale="learnable")
    assert_same_records(out, as_arrays(ref))
    assert_same_live_arrays(engine_agent, python_agent)
    a = engine_agent.approximator
    assert a.learns_scale and initial["scale"][0] == 28.0
    assert a.scale != 28.0 and a.scale >= 1.0


@pytest.mark.parametrize("method", ["eerl", "nnrl-silu"])
def test_engine_equals_learn_in_float32(method):
    n = 5
    out, ref, engine_agent, python_agent, _ = engine_and_python(method, n, dtype="float32")
    assert engine_agent.approximator.params["W"].dtype == np.float32
    assert_same_records(out, as_arrays(ref))
    assert_same_live_arrays(engine_agent, python_agent)


def test_methods_differ():
    """The same seeds give other learned parameters for another action value (the table does not alias
    methods). (Episodes alone may coincide: scaled FERL and scaled EERL, both divided by Z = 28, start with
    values so close that the softmax picks the same actions from the same draws.)"""
    learned = {}
    for method in METHODS:
        config = resolve_config("gridworld", method, episodes=3, seed=5)
        env, agent, env_seed = make_agent(config)
        run(agent, env, 3, seed=env_seed)
        learned[method] = agent.approximator.params["W"].copy()
    names = list(learned)
    for i, a in enumerate(names):
        for b in names[i + 1 :]:
            assert not np.allclose(learned[a], learned[b], rtol=1e-6, atol=0.0), (a, b)


def test_scaled_eerl_learns_the_digit_floor():
    """Scaled EERL (Z = 28, alpha = 0.28) on the digit floor, seed 0, 3000 episodes (under a second compiled).

    Observed when written: mean reward of the first 100 episodes 0.05 (mean 15.1 steps, mostly premature
    entries into "5"), of the last 100 exactly 1.0 (every episode reached "5" from "4") in 8.61 steps on
    average (the optimum is 8). Seeds 1-7 gave 0.99-1.0 and 8.5-8.8 steps. The thresholds leave a margin.
    """
    n = 3000
    config = resolve_config("gridworld", "scaled-eerl", episodes=n, seed=0)
    assert config.scale == 28.0 and config.alpha == pytest.approx(0.28)
    env, agent, env_seed = make_agent(config)
    out = run(agent, env, n, seed=env_seed)
    reward, steps = np.asarray(out["reward"]), np.asarray(out["steps"])
    assert reward[:100].mean() < 0.3
    assert reward[-100:].mean() >= 0.95
    assert np.mean(reward[-100:] == 1.0) >= 0.95
    assert steps[-100:].mean() < 10.0
