"""The float32 mode: the kernels run on float32 weights, and it learns the digit floor as float64 does.

``resolve_config(..., dtype="float32")`` casts the approximator's parameters, and the traces follow them, so
Numba compiles float32 versions of the kernels: every parameter and trace array is read and written as
float32, and the row arithmetic of the input layer (the sums over the active inputs, the row updates) runs
in float32, and so does the fold of beta * E_hat into the stored weights. The exponentials and the TD error
are float64 (the learner's scratch, the trace scalars c and beta, the cached pre-activations) and rounded
when stored.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from numba import types

import ferl  # noqa: F401  (registers the environments)
from ferl.agents import traces as traces_module
from ferl.agents.sarsa import SarsaLambda, loop_step
from ferl.approximators.free_energy import FreeEnergyQ
from ferl.approximators.neural_net import NeuralNetQ
from ferl.compiled import in_dtype_of, jit
from ferl.engine import run
from ferl.engine.loops.digit_floor import run_digit_floor
from ferl.evaluation.digit_floor import evaluate_greedy
from ferl.experiments.config import resolve_config
from ferl.experiments.train import make_agent, train

pytestmark = pytest.mark.usefixtures("row_traces")  # bit for bit against SarsaLambda.learn

FLOAT32_2D = types.Array(types.float32, 2, "C")


@pytest.mark.parametrize("method", ["scaled-ferl", "ferl", "nnrl"])
def test_float32_arrays_and_specialised_kernels(method):
    env, agent, env_seed = make_agent(resolve_config("gridworld", method, episodes=3, dtype="float32"))
    run(agent, env, 3, seed=env_seed)  # the compiled engine ...
    agent.learn(env, 1)  # ... and the Python loop, whose step (loop_step) calls sarsa_step
    for name, value in agent.approximator.params.items():
        assert value.dtype == np.float32, name
    for name in ("layer", "E_w", "head", "sums", "step"):
        assert getattr(agent.traces, name).dtype == np.float32, name
    for name, trace in agent.approximator.live_head_traces().views.items():  # views of traces.head
        assert trace.dtype == (np.float64 if name == "scale" else np.float32), name
    for scratch in (agent._work, agent._q, agent.traces.fwd, agent.traces.scalars):
        assert scratch.dtype == np.float64  # the exponentials and the TD error
    # loop_step, not sarsa_step: a loop_step loaded from Numba's cache never compiles sarsa_step on its own
    for kernel in (run_digit_floor, loop_step):
        compiled_for = [sig[0][0] for sig in kernel.signatures]  # U or V, the kernel model's first field
        assert FLOAT32_2D in compiled_for, kernel


@jit
def _compiled_in_dtype_of(array, x):
    return in_dtype_of(array, x)


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_in_dtype_of_rounds_to_the_arrays_dtype_compiled_and_in_python(dtype):
    third = 1.0 / 3.0
    array = np.zeros(2, dtype=dtype)
    assert in_dtype_of(array, third).dtype == dtype
    # Numba returns a Python float either way; a float32 one has lost the digits past float32's precision
    assert _compiled_in_dtype_of(array, third) == float(dtype(third))
    assert (_compiled_in_dtype_of(array, third) == third) == (dtype is np.float64)


@pytest.mark.parametrize("reset", [False, True])
def test_float32_fold_runs_in_float32_arithmetic(reset):
    """W += beta * E_hat and E_hat *= c with beta and c rounded to float32 first: the same numbers as numpy's
    float32 arithmetic, not float64 products rounded afterwards (which differ in some of these elements)."""
    rng = np.random.default_rng(0)
    tr = traces_module.make_traces(FreeEnergyQ(300, 4, 20, seed=0).astype(np.float32))
    M = tr.width
    tr.layer[:, M:] = rng.normal(size=(300, M)).astype(np.float32) * 37.0
    rows = np.arange(0, 300, 2)
    tr.touched[rows] = True
    tr.touched_rows[: len(rows)] = rows
    tr.n_touched[0] = len(rows)
    tr.scalars[:] = [7.3e-4, 0.123456789]
    before = tr.layer.copy()
    c32, beta32 = np.float32(tr.scalars[0]), np.float32(tr.scalars[1])
    expected = before.copy()
    expected[rows, :M] = before[rows, :M] + beta32 * before[rows, M:]
    expected[rows, M:] = 0.0 if reset else before[rows, M:] * c32
    widened = before[rows, :M].astype(np.float64) + 0.123456789 * before[rows, M:].astype(np.float64)
    assert np.any(widened.astype(np.float32) != expected[rows, :M])  # the test can tell the two apart
    traces_module.fold(tr, reset)
    np.testing.assert_array_equal(tr.layer, expected)
    assert tuple(tr.scalars) == (1.0, 0.0)


@pytest.mark.parametrize(
    ("make", "alpha"),
    [
        (lambda: FreeEnergyQ(784, 4, 20, scale="sqrt_inputs", seed=0), 0.28),
        (lambda: NeuralNetQ(784, 4, 20, seed=2), 0.001),
    ],
    ids=["scaled_ferl", "nnrl"],
)
@pytest.mark.parametrize("traces", ["accumulating", "replacing"])
def test_float32_engine_equals_learn(make, alpha, traces):
    """float32 keeps the guarantee of float64: the compiled engine and the Python loop give the same run."""
    hyper = {"gamma": 0.96, "lam": 0.8, "tau0": 1.0, "tauk": 0.01, "seed": 3, "traces": traces}
    agents = [SarsaLambda(make().astype(np.float32), alpha=alpha, **hyper) for _ in range(2)]
    out = run(agents[0], gym.make("ferl/DigitFloor-v0"), 12, seed=21)
    ref = agents[1].learn(gym.make("ferl/DigitFloor-v0"), 12, seed=21)
    np.testing.assert_array_equal(out["steps"], [r["steps"] for r in ref])
    np.testing.assert_array_equal(out["reward"], [r["reward"] for r in ref])
    for name, value in agents[0].approximator.params.items():
        np.testing.assert_array_equal(value, agents[1].approximator.params[name], err_msg=name)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_float32_learns_the_same_greedy_policy(seed):
    """The learning test's runs (scaled FERL, tau0 0.5, tauk 0.01, 6000 episodes): both dtypes succeed."""
    greedy = {}
    for dtype in ("float64", "float32"):
        config = resolve_config(
            "gridworld", "scaled-ferl", episodes=6000, seed=seed, tau0=0.5, tauk=0.01, dtype=dtype
        )
        result = train(config)
        assert result.summary["success"], (dtype, result.summary["greedy_optimal_fraction"])
        assert result.approximator.params["W"].dtype == np.dtype(dtype)
        greedy[dtype] = evaluate_greedy(result.approximator, result.env).greedy
    np.testing.assert_array_equal(greedy["float32"], greedy["float64"])
