"""The table of tasks (ferl.tasks): each task's environment, settings and compiled loop in one place."""

import gymnasium as gym
import numpy as np
import pytest

import ferl  # noqa: F401  (registers the environments)
from ferl import tasks
from ferl.engine import runner
from ferl.envs.digit_floor import DigitFloorEnv
from ferl.envs.visual_navigation import VisualNavigationEnv
from ferl.experiments import config
from ferl.methods import METHODS


def test_the_table_names_both_tasks():
    assert tuple(tasks.TASKS) == ("gridworld", "robot") == config.TASKS
    for name, spec in tasks.TASKS.items():
        assert tasks.task(name) is spec and spec.name == name


@pytest.mark.parametrize("name", ["maze", "", None, ["robot"]])
def test_an_unknown_task_is_a_value_error_naming_the_choices(name):
    with pytest.raises(ValueError, match=r"task must be one of gridworld, robot, got"):
        tasks.task(name)


def test_table1_settings():
    grid, robot = tasks.task("gridworld"), tasks.task("robot")
    assert (grid.gamma, robot.gamma) == (0.96, 0.98)
    assert (grid.default_episodes, robot.default_episodes) == (10_000, 2_000)
    assert all(grid.default_tauk(m) == 0.01 for m in METHODS)
    assert {m: robot.default_tauk(m) for m in ("scaled-ferl", "ferl", "nnrl")} == {
        "scaled-ferl": 0.01,
        "ferl": 0.002,
        "nnrl": 0.002,
    }
    assert (grid.always_recorded, robot.always_recorded) == ((), ("n_goals",))
    assert (grid.record_keys, robot.record_keys) == ((), ("goal", "collisions", "start_area"))


def test_the_old_names_of_config_and_train_read_the_table():
    from ferl.experiments.train import ENV_IDS

    assert config.GAMMA == {"gridworld": 0.96, "robot": 0.98}
    assert config.DEFAULT_EPISODES == {"gridworld": 10_000, "robot": 2_000}
    assert config.ALWAYS_RECORDED == {"gridworld": (), "robot": ("n_goals",)}
    assert {tasks.task("gridworld").default_tauk(name) for name in METHODS} == {0.01}  # Table 1
    robot_tauk = {name: tasks.task("robot").default_tauk(name) for name in METHODS}
    assert robot_tauk == {name: 0.01 if name.startswith("scaled-") else 0.002 for name in METHODS}
    assert ENV_IDS == {"gridworld": "ferl/DigitFloor-v0", "robot": "ferl/VisualNavigation-v0"}
    assert tasks.task("robot").record_keys == ("goal", "collisions", "start_area")


@pytest.mark.parametrize(
    ("name", "env_kwargs"),
    [("gridworld", {}), ("robot", {}), ("robot", {"n_goals": 1}), ("robot", {"n_goals": 3})],
)
def test_n_inputs_is_the_observation_size(name, env_kwargs):
    spec = tasks.task(name)
    env = gym.make(spec.env_id, **env_kwargs)
    assert spec.n_inputs(env_kwargs) == int(np.prod(env.observation_space.shape))
    assert config.n_inputs_for(name, env_kwargs) == spec.n_inputs(env_kwargs)
    env.close()


@pytest.mark.parametrize(
    ("name", "cls", "cap"), [("gridworld", DigitFloorEnv, 1000), ("robot", VisualNavigationEnv, 2000)]
)
def test_the_environment_its_step_cap_and_its_compiled_loop(name, cls, cap):
    spec = tasks.task(name)
    assert spec.env_class is cls and spec.max_steps == cap
    assert gym.spec(spec.env_id).max_episode_steps == cap
    env = gym.make(spec.env_id)
    assert tasks.task_of_env(env.unwrapped) is spec
    assert tasks.task_of_env(env) is None  # wrapped: not the task's class itself
    module, limit = runner._compiled_loop(env)
    assert module is tasks.load(spec.loop) and limit == cap
    env.close()


def test_env_defaults_are_the_environment_options():
    assert "n_goals" in tasks.task("robot").env_defaults()
    assert "render_mode" not in tasks.task("gridworld").env_defaults()
    for name in tasks.TASKS:
        assert config.env_defaults(name) == tasks.task(name).env_defaults()


def test_a_diverged_run_is_evaluated_without_playing():
    grid = tasks.task("gridworld").evaluation_module.evaluate_learning(None, None, None, {}, diverged=True)
    assert grid == ({"success": False, "greedy_optimal_fraction": 0.0}, None)
    robot = tasks.task("robot").evaluation_module.evaluate_learning(None, None, None, {}, diverged=True)
    assert robot == ({"failed_pairs": ["diverged"], "success": False, "policy_success_fraction": 0.0}, None)


def test_empty_records_have_the_tasks_keys():
    for spec in tasks.TASKS.values():
        records = runner.empty_records(spec.record_keys)
        assert tuple(records) == runner.RECORD_KEYS + spec.record_keys
        assert all(v.size == 0 for v in records.values())


def test_the_setting_a_study_varies_is_read_from_the_recorded_config():
    grid, robot = tasks.task("gridworld"), tasks.task("robot")
    assert grid.setting({"tau0": 1, "tauk": 0.001, "env_kwargs": {}}) == (1.0, 0.001)
    assert robot.setting({"tau0": 0.5, "tauk": 0.01, "env_kwargs": {"n_goals": 2}}) == (2,)
    assert robot.setting({"tau0": 0.5, "tauk": 0.01}) == (4,)  # runs that did not record it: the default
    assert grid.setting_label((0.5, 0.01)) == "τ0 = 0.5, τk = 0.01"
    assert (robot.setting_label((1,)), robot.setting_label((3,))) == ("1 goal", "3 goals")
    schedules = [(1.0, 0.0005), (0.5, 0.001), (1.0, 0.01), (0.5, 0.01)]
    paper_order = [(0.5, 0.01), (0.5, 0.001), (1.0, 0.01), (1.0, 0.0005)]
    assert sorted(schedules, key=grid.setting_order) == paper_order
    assert sorted([(4,), (1,), (2,)], key=robot.setting_order) == [(1,), (2,), (4,)]
    assert len(grid.setting_headers) == len(grid.setting({"tau0": 0.5, "tauk": 0.01}))
    assert len(robot.setting_headers) == 1
    assert (grid.curve_column, robot.curve_column) == ("reward", "steps")
    assert (grid.reward_reaches_one, robot.reward_reaches_one) == (True, False)


def test_each_task_writes_its_own_lines_of_ferl_evaluate():
    from ferl.evaluation.policy import RunEvaluation

    grid_eval = RunEvaluation("gridworld", 0.0, {}, True, 0.9875, n_checked=160)
    assert tasks.task("gridworld").evaluation_module.evaluation_rows(grid_eval) == [
        ("success (greedy optimal for all 160 images)", "True"),
        ("greedy optimal fraction", "0.988"),
    ]
    pairs = [{"from_centre_reached": True}, {"from_centre_reached": False}, {"from_centre_reached": True}]
    robot_eval = RunEvaluation("robot", 0.1, {}, False, pairs=pairs)
    assert tasks.task("robot").evaluation_module.evaluation_rows(robot_eval) == [
        ("success (every pair reached from its area centre)", "False"),
        ("pairs reached from the area centres", "2 of 3"),
    ]


def test_named_records_are_the_tasks_and_the_result_files_store_them_as_names():
    from ferl.envs.robot_world import CORNERS, START_AREAS
    from ferl.experiments import results

    assert tasks.task("gridworld").named_records == {}
    assert tasks.task("robot").named_records == {"goal": CORNERS, "start_area": START_AREAS}
    assert set(tasks.task("robot").named_records) <= set(tasks.task("robot").record_keys)
    assert results.NAMED_COLUMNS == {"goal": CORNERS, "start_area": START_AREAS}
