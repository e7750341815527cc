"""The commands that come from the table of tasks: ``ferl train TASK`` and ``ferl reproduce TASK`` for each
task (reproduce: each with a shipped preset), ``ferl bench --task`` of each, the rows of the summary table
from the task's evaluation module; and a task of one's own gets its ``ferl train`` command from its entry
alone."""

import typer
import typer.rich_utils
from typer.testing import CliRunner

from ferl import tasks
from ferl.analysis.evaluate import summary_rows
from ferl.cli import app
from ferl.cli.train import train_command, train_help
from ferl.evaluation import digit_floor, visual_navigation
from ferl.experiments.benchmark import benchmark_cases
from ferl.experiments.sweep_spec import preset_names

COMMAND = typer.main.get_command(app)


def test_every_task_has_its_commands(monkeypatch):
    monkeypatch.setattr(typer.rich_utils, "MAX_WIDTH", 400)
    assert set(COMMAND.commands["train"].commands) == set(tasks.TASKS)
    with_presets = {name for name in tasks.TASKS if name in preset_names()}
    assert set(COMMAND.commands["reproduce"].commands) == with_presets
    shown = CliRunner().invoke(app, ["bench", "--help"]).output
    assert f"<{'|'.join([*tasks.TASKS, 'frozenlake', 'all'])}>" in shown


def test_a_task_of_ones_own_gets_its_train_command(monkeypatch):
    monkeypatch.setattr(typer.rich_utils, "MAX_WIDTH", 400)
    toy = tasks.Task(
        "toy", "ferl/Toy-v0", "toy:ToyEnv", max_steps=50, gamma=0.9, default_episodes=123,
        observation_size="toy:N", tauk=0.005, summary="A toy corridor",
        cli_options=(
            tasks.TaskOption("length", "length", "Corridor length (3-5).", default=3, choices=(3, 4, 5),
                             short="l"),
            tasks.TaskOption("floor", "floor", "Floor kind.", type=str, default="ice",
                             choices=("ice", "sand")),
        ),
    )  # fmt: skip
    given = {}
    import ferl.cli.train as cli_train

    monkeypatch.setattr(cli_train, "_resolve_and_train", lambda *args: given.update(args=args))
    toy_app = typer.Typer()
    toy_app.command("toy", help=train_help(toy))(train_command(toy))
    toy_app.command("other")(lambda: None)  # a group, as ferl train is
    runner = CliRunner()
    shown = runner.invoke(toy_app, ["toy", "--help"]).output
    assert "A toy corridor with the paper's settings of METHOD." in shown
    assert "Learning episodes. [default: 123]" in shown and "Table 1: 0.9" in shown and "(0.005)" in shown
    assert "-l" in shown and "Corridor length (3-5). [default: 3]" in shown and "<ice|sand>" in shown
    result = runner.invoke(toy_app, ["toy", "-l", "5", "--floor", "sand", "--episodes", "7"])
    assert result.exit_code == 0, result.output
    task, method, settings, env_kwargs, *_ = given["args"]
    assert (task, method.value, settings["episodes"], env_kwargs) == (
        "toy",
        "scaled-ferl",
        7,
        {"length": 5, "floor": "sand"},
    )
    bad = runner.invoke(toy_app, ["toy", "--length", "6"])
    assert bad.exit_code == 2 and "--length must be 3, 4 or 5, got 6" in bad.output


def _summary(task, env_kwargs, **extra):
    config = {"task": task, "method": "ferl", "env_kwargs": env_kwargs, "scale": 1.0}
    common = dict(
        episodes_done=5, total_steps=50, final_mean_reward=0.5, final_mean_steps=10.0, diverged=False
    )
    return dict(common, config=config, wall_seconds=1.0, data_source="test", **extra)


def test_summary_rows_come_from_the_task():
    grid = _summary("gridworld", {"images_per_state": 5}, success=True, greedy_optimal_fraction=1.0)
    assert digit_floor.summary_rows(grid)[0] == ("success (greedy optimal for all 40 images)", "True")
    assert ("success (greedy optimal for all 160 images)", "False") in summary_rows(
        dict(grid, success=False, config=dict(grid["config"], env_kwargs={})), "out"
    )
    robot = _summary(
        "robot", {"n_goals": 1}, success=False, failed_pairs=["S->NE"], policy_success_fraction=0.5
    )
    rows = dict(summary_rows(robot, "out"))
    assert rows["unlearned start->goal pairs"] == "S->NE" and rows["results"] == "out"
    assert (
        dict(visual_navigation.summary_rows(dict(robot, failed_pairs=[])))["unlearned start->goal pairs"]
        == "none"
    )


def test_bench_cases_come_from_the_task():
    assert [kw for _, _, kw in benchmark_cases("robot")] == [{"n_goals": 1}, {"n_goals": 4}]
    assert benchmark_cases("robot", {"goals": [2]}) == [("robot, 2 goals", 20, {"n_goals": 2})]
    assert benchmark_cases("gridworld") == [("digit floor", 3000, {})]


def test_animate_start_is_the_tasks():
    assert visual_navigation.episode_start("s -> ne") == ("S", "NE")
    assert visual_navigation.episode_start(start="n") == ("N", None)
    for args, message in [
        (("S->NE", "S"), "not both"),
        (("S",), "must look like"),
        ((None, "X"), "start area"),
    ]:
        try:
            visual_navigation.episode_start(*args)
        except ValueError as exc:
            assert message in str(exc)
        else:
            raise AssertionError(args)
