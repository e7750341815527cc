"""The per-state traces of ``ferl.agents.image_traces`` against the row traces of ``ferl.agents.traces``.

Both are the lazy traces of the same Sarsa(lambda) (eq. 3 / 9); the per-state form adds the same numbers in
another order. On the digit floor they must give the same episodes (per-episode steps and rewards), and
parameters that agree to rounding, for every method, a learned Z, float32, many folds per episode and
truncated episodes. A wrong overlap count, a missed fold or a lost pending change shows up as differences
of 1e-4 or more within the first episode.
"""

from __future__ import annotations

import numpy as np
import pytest

from ferl.agents import image_traces, traces
from ferl.agents.sarsa import Schedule, Scratch, sarsa_step, select_action
from ferl.engine import run, runner
from ferl.experiments.config import resolve_config
from ferl.experiments.train import make_agent
from ferl.methods import METHODS


def learn(monkeypatch, images, n_episodes, **config):
    monkeypatch.setattr(runner, "IMAGE_TRACES", images)
    env, agent, seed = make_agent(resolve_config("gridworld", episodes=n_episodes, seed=3, **config))
    records = run(agent, env, n_episodes, seed=seed)
    return records, {name: value.copy() for name, value in agent.approximator.live_arrays().items()}


def assert_same_learning(monkeypatch, n_episodes, rtol=1e-10, **config):
    rows, rows_params = learn(monkeypatch, False, n_episodes, **config)
    images, images_params = learn(monkeypatch, True, n_episodes, **config)
    np.testing.assert_array_equal(images["steps"], rows["steps"])
    np.testing.assert_array_equal(images["reward"], rows["reward"])
    assert rows["steps"].sum() > 5 * n_episodes  # long enough to revisit states and fold mid-episode
    for name, value in rows_params.items():
        atol = 1e-12 if value.dtype == np.float64 else 1e-6
        np.testing.assert_allclose(images_params[name], value, rtol=rtol, atol=atol, err_msg=name)


@pytest.mark.parametrize("method", list(METHODS))
def test_same_learning_as_the_row_traces(monkeypatch, method):
    assert_same_learning(monkeypatch, 150, method=method)


def test_same_learning_with_a_learned_scale(monkeypatch):
    assert_same_learning(monkeypatch, 150, method="scaled-ferl", scale="learnable")


def test_same_learning_with_many_folds_per_episode(monkeypatch):
    """gamma * lambda = 0.096: c falls below traces.FOLD_BELOW every third step."""
    assert_same_learning(monkeypatch, 100, method="ferl", lam=0.1)


def test_same_learning_with_truncated_episodes(monkeypatch):
    assert_same_learning(monkeypatch, 100, method="nnrl", env_kwargs={"max_episode_steps": 7})


def test_same_learning_in_float32(monkeypatch):
    assert_same_learning(monkeypatch, 100, rtol=1e-4, method="scaled-ferl", dtype="float32")


def test_applies_only_to_accumulating_traces_with_decay():
    env, agent, _ = make_agent(resolve_config("gridworld", "scaled-ferl"))
    assert image_traces.applies(agent.traces, agent.gamma, agent.lam)
    assert not image_traces.applies(agent.traces, agent.gamma, 0.0)  # Sarsa(0) resets the traces each step
    _, replacing, _ = make_agent(resolve_config("gridworld", "scaled-ferl", traces="replacing"))
    assert not image_traces.applies(replacing.traces, replacing.gamma, replacing.lam)
    with pytest.raises(ValueError, match="n_keys"):
        image_traces.image_traces(agent.traces, 0)


def _states(env):
    base = env.unwrapped
    return [(base.active_idx[s, base.choice[s]], base.active_count[s, base.choice[s]]) for s in range(9)]


def _steps(agent, tr, env, path, reset_after=None):
    """select_action on path[0], then sarsa_step along path (declaring each state), with a reset of the traces
    (an episode's end fold, which drops the cached forward pass) after step ``reset_after``."""
    model = agent.approximator.kernel_model()
    states = _states(env)
    rng = np.random.default_rng(11)
    ones = np.ones(784)
    traces.declare(tr, path[0])
    action = select_action(model, tr, states[path[0]][0], ones, states[path[0]][1], 1.0, rng, agent._work,
                           agent._q)  # fmt: skip
    out = []
    for t, state in enumerate(path[1:]):
        traces.declare(tr, state)
        idx, nnz = states[state]
        action, delta = sarsa_step(model, tr, action, 0.0, False, idx, ones, nnz,
                                   Schedule(0.96, 0.8, 0.28, 1.0, 0.0), 1.0,
                                   Scratch(rng, agent._work, agent._q))  # fmt: skip
        out.append((action, delta))
        if t == reset_after:
            traces.fold(tr, True)
    traces.fold(tr, True)
    return out, agent.approximator.params


def test_a_reset_mid_walk_sums_s_t_from_its_own_copy():
    """After a reset the learner sums s_t again (sarsa_step's ``state_sums``): the per-state traces give it a
    slot of its own under the spare key, and the walk goes on as with the row traces."""
    path = [4, 5, 4, 3, 6, 4, 5, 7, 4, 4, 2]
    results = []
    for images in (False, True):
        env, agent, seed = make_agent(resolve_config("gridworld", "scaled-ferl", seed=2))
        env.reset(seed=seed)
        tr = image_traces.image_traces(agent.traces, 9) if images else agent.traces
        results.append(_steps(agent, tr, env, path, reset_after=4))
    (rows, rows_params), (images, images_params) = results
    assert [a for a, _ in images] == [a for a, _ in rows]
    np.testing.assert_allclose([d for _, d in images], [d for _, d in rows], rtol=1e-12, atol=1e-15)
    for name, value in rows_params.items():
        np.testing.assert_allclose(images_params[name], value, rtol=1e-12, atol=1e-15, err_msg=name)


def test_overlaps_are_the_shared_pixels():
    env, agent, seed = make_agent(resolve_config("gridworld", "scaled-ferl", seed=1))
    env.reset(seed=seed)
    tr = image_traces.image_traces(agent.traces, 9)
    path = [4, 1, 7, 4, 0, 8, 2, 3, 5, 6]
    model = agent.approximator.kernel_model()
    states = _states(env)
    rng = np.random.default_rng(0)
    traces.declare(tr, path[0])
    action = select_action(model, tr, *states[path[0]][:1], np.ones(784), states[path[0]][1], 1.0, rng,
                           agent._work, agent._q)  # fmt: skip
    for state in path[1:]:
        traces.declare(tr, state)
        idx, nnz = states[state]
        action, _ = sarsa_step(model, tr, action, 0.0, False, idx, np.ones(784), nnz,
                               Schedule(0.96, 0.8, 0.001, 1.0, 0.0), 1.0,
                               Scratch(rng, agent._work, agent._q))  # fmt: skip
    assert tr.n_slots[0] == 9
    pixels = [set(tr.slot_rows[s, : tr.slot_nnz[s]]) for s in range(9)]
    for s in range(9):
        assert pixels[s] == set(states[tr.slot_key[s]][0][: states[tr.slot_key[s]][1]])
    shared = np.array([[len(a & b) for b in pixels] for a in pixels])
    np.testing.assert_array_equal(tr.overlap[:9, :9], shared)
    traces.fold(tr, True)
    assert tr.n_slots[0] == 0 and not tr.mask.any() and np.all(tr.slot_of == -1)
    assert not tr.layer[:, tr.layer.shape[1] // 2 :].any()  # the rows' traces were never used
