"""The forward pass that sarsa_step carries from step to step always belongs to the state learned from.

Up to c6f69f4 the cache was trusted when a state's nonzero count and first index matched those of the cached
one, and two different images can share both. Now the learner keeps its own copy of s_t
(``Traces.state_*``) and s_t is never an argument of ``sarsa_step``: these tests drive the kernels directly
with such look-alike states and check the cache against a pass made from scratch after every step.
"""

from __future__ import annotations

import numpy as np
import pytest

from ferl.agents import SarsaLambda
from ferl.agents import traces as tr_
from ferl.agents.sarsa import Schedule, Scratch, sarsa_step, select_action
from ferl.approximators import ExpectedEnergyQ, FreeEnergyQ, NeuralNetQ, protocol

N, A, K = 30, 3, 6


def look_alike_states():
    """Three binary states with the same nonzero count and the same first index, different elsewhere."""
    states = []
    for rest in ([3, 4, 5], [10, 11, 12], [20, 25, 29]):
        idx = np.array([1, *rest], dtype=np.int64)
        states.append((idx, np.ones(idx.size)))
    return states


def fresh_pre_activations(agent, idx, val):
    """The pre-activations of ``(idx, val)`` under the learner's current parameters, from scratch."""
    tr = agent.traces
    model = agent.approximator.kernel_model()
    tr_.input_sums(tr, idx, val, idx.size)
    x = np.zeros(K)
    bias = protocol.pre_activations(model, tr.sums, tr.scalars[1], x)
    return x, bias


@pytest.mark.parametrize(
    "make",
    [
        lambda: FreeEnergyQ(N, A, K, scale="sqrt_inputs", seed=1),
        lambda: ExpectedEnergyQ(N, A, K, scale=2.0, seed=1),
        lambda: NeuralNetQ(N, A, K, activation="silu", seed=1),
    ],
    ids=["fe", "ee", "nn-silu"],
)
def test_cache_matches_a_fresh_pass_after_every_step(make):
    q = make()
    agent = SarsaLambda(q, alpha=0.05, gamma=0.9, lam=0.8, tau0=1.0, tauk=0.0, seed=0)
    states = look_alike_states()
    work, qbuf, rng = np.zeros((2, K)), np.zeros(A), np.random.default_rng(0)
    model, tr = q.kernel_model(), agent.traces
    idx, val = states[0]
    action = select_action(model, tr, idx, val, idx.size, 1.0, rng, work, qbuf)
    np.testing.assert_array_equal(tr.state_idx[: idx.size], idx)
    for t in range(12):
        nidx, nval = states[(t + 1) % len(states)]
        action, delta = sarsa_step(model, tr, action, 1.0, False, nidx, nval, nidx.size,
                                   Schedule(0.9, 0.8, 0.05, 1.0, 0.0), 1.0,
                                   Scratch(rng, work, qbuf))  # fmt: skip
        assert np.isfinite(delta) and delta != 0.0  # the parameters changed at every step
        assert tr.state_nnz[0] == nidx.size
        np.testing.assert_array_equal(tr.state_idx[: nidx.size], nidx)  # s_{t+1} became the learner's s_t
        cached, cached_bias = tr.fwd.copy(), tr.fwd_info[1]
        x, bias = fresh_pre_activations(agent, nidx, nval)
        np.testing.assert_allclose(cached, x, rtol=1e-12, atol=1e-12)
        assert cached_bias == pytest.approx(bias, rel=1e-12, abs=1e-12)
        wrong, _ = fresh_pre_activations(agent, *states[t % len(states)])
        assert not np.allclose(cached, wrong)  # the look-alikes really differ


def test_a_reset_of_the_traces_makes_the_step_recompute_its_pass():
    q = FreeEnergyQ(N, A, K, scale=1.0, seed=2)
    agent = SarsaLambda(q, alpha=0.5, gamma=0.9, lam=0.8, tau0=1.0, tauk=0.0, seed=0)
    (idx, val), (nidx, nval), _ = look_alike_states()
    work, qbuf, rng = np.zeros((2, K)), np.zeros(A), np.random.default_rng(0)
    model, tr = q.kernel_model(), agent.traces
    action = select_action(model, tr, idx, val, idx.size, 1.0, rng, work, qbuf)
    tr_.fold(tr, True)  # drops the cached pass (an episode end)
    assert tr.fwd_info[0] == 0.0
    tr.fwd[:] = 1e9  # a stale cache would poison Q(s_t, a_t)
    _, delta = sarsa_step(model, tr, action, 0.0, False, nidx, nval, nidx.size,
                          Schedule(0.9, 0.8, 0.5, 1.0, 0.0), 1.0, Scratch(rng, work, qbuf))  # fmt: skip
    assert np.isfinite(delta) and abs(delta) < 10.0
