"""A task made by ARCHITECTURE.md's recipe and nothing else (``tests/toy_task``): its environment module, its
compiled loop module, its evaluation module and one entry in the task table, registered from outside ferl.
Configurations, learning in the compiled loop and in ``learn``, the run's files, loading and evaluation
must all take it without a line of ferl changed."""

from __future__ import annotations

import json

import numpy as np
import pytest

from ferl import tasks
from ferl.analysis.evaluate import evaluate_run
from ferl.experiments.config import resolve_config
from ferl.experiments.train import load_run, train
from toy_task import TASK


@pytest.fixture(scope="module", autouse=True)
def toy_task():
    tasks.register(TASK)
    yield TASK
    del tasks.TASKS[TASK.name]


def test_the_table_gives_the_toy_tasks_settings():
    config = resolve_config("toy-chain", "scaled-ferl", env_kwargs={"length": 5})
    assert (config.gamma, config.tauk, config.episodes) == (0.9, 0.05, 200)
    assert config.scale == pytest.approx(np.sqrt(5))  # Z = sqrt(N_s), N_s from the task's observation size
    assert config.env_kwargs == {"length": 5}
    assert tasks.task("toy-chain").env_defaults() == {"length": 6}
    assert resolve_config("toy-chain", "ferl").tauk == 0.05


def test_a_second_task_of_the_same_name_is_refused():
    from dataclasses import replace

    with pytest.raises(ValueError, match="toy-chain"):
        tasks.register(replace(TASK, gamma=0.5))


@pytest.mark.parametrize("method", ["scaled-ferl", "nnrl"])
def test_the_toy_task_learns_writes_loads_and_evaluates(method, tmp_path):
    config = resolve_config("toy-chain", method, episodes=150, seed=1, tau0=0.5, alpha=0.05, hidden=8)
    result = train(config, tmp_path / "run")
    assert result.summary["success"] is True  # the greedy path is the shortest, 5 steps
    assert result.summary["final_mean_steps"] < 7  # random walks take about 25
    stored = json.loads((tmp_path / "run" / "run.json").read_text())
    assert stored["config"]["task"] == "toy-chain" and stored["episodes_done"] == 150
    loaded = load_run(tmp_path / "run")
    for name, value in result.approximator.params.items():
        np.testing.assert_array_equal(loaded.approximator.params[name], value)
    evaluation = evaluate_run(tmp_path / "run", 5, greedy=True)
    assert evaluation.success and evaluation.reached_fraction == 1.0
    assert np.all(evaluation.episodes["steps"] == 5)


def test_the_engine_runs_the_toy_tasks_compiled_loop_with_the_episodes_of_learn():
    import gymnasium as gym

    from ferl.engine import run, uses_compiled_loop
    from ferl.experiments.train import make_agent

    config = resolve_config("toy-chain", "scaled-ferl", episodes=60, seed=2, hidden=8)
    env, agent, env_seed = make_agent(config)
    _, python_agent, _ = make_agent(config)
    assert uses_compiled_loop(env)
    records = run(agent, env, 60, seed=env_seed)
    reference = python_agent.learn(gym.make(TASK.env_id), 60, seed=env_seed)
    for key in ("reward", "steps", "tau"):
        np.testing.assert_array_equal(records[key], [r[key] for r in reference], err_msg=key)
    for name, value in agent.approximator.params.items():
        np.testing.assert_array_equal(python_agent.approximator.params[name], value, err_msg=name)
    assert records["steps"][-10:].mean() < records["steps"][:10].mean()  # it learned
