"""Look at a learned run: its policy played without learning, and the task's success criterion for it.

:func:`evaluate_run` reads a run directory (``ferl.experiments.train.load_run``) and plays ``episodes``
episodes with the learned action values and no learning, either greedily (argmax_a Q(s, a), ties to the
lowest action) or with the softmax of eq. 13 at the temperature learning ended with (eq. 14 at the last
episode), the policy the run's own evaluation and Figure 8 use. Besides the played episodes it gives the
task's criterion (its evaluation module's ``evaluate_policy``, ``ferl.tasks.Task.evaluation``):

- digit floor: section 3.1's criterion, whether the greedy action is optimal for all 20 images of all 8
  non-goal states (``ferl.evaluation.digit_floor.evaluate_greedy``, greedy by definition);
- robot: for every (starting area, goal) pair, the episode from the centre of the area facing the outer
  wall (``ferl.evaluation.robot_paths``: reached, steps), and the played episodes of that pair (the
  paper's run fails when some pair is not learned, section 3.2).
"""

from __future__ import annotations

from ferl import tasks
from ferl.agents.sarsa import temperature
from ferl.evaluation.policy import RunEvaluation, play, policy
from ferl.experiments.train import load_run

__all__ = ["RunEvaluation", "evaluate_run", "evaluation_rows", "pair_rows", "play", "policy", "summary_rows"]


def evaluate_run(run, episodes=100, *, greedy=False, seed=0) -> RunEvaluation:
    """Evaluate a finished run: ``run`` is a run directory or what ``load_run`` returned.

    ``greedy`` plays argmax_a Q(s, a); otherwise the softmax at the run's final temperature.
    """
    if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 0:
        raise ValueError(f"episodes must be an integer >= 0, got {episodes!r}")
    stored = load_run(run) if not hasattr(run, "approximator") else run
    config, approximator, env = stored.config, stored.approximator, stored.env
    tau = 0.0 if greedy else temperature(config.tau0, config.tauk, stored.summary["episodes_done"])
    evaluation = tasks.task(config.task).evaluation_module
    return evaluation.evaluate_policy(approximator, env, config.task, tau, episodes, seed)


def _steps(value):
    return "-" if value is None or value != value else f"{value:.1f}"


def evaluation_rows(evaluation: RunEvaluation) -> list[tuple[str, str]]:
    """The lines of ``ferl evaluate``'s table for ``evaluation``: the policy, the played episodes, and the
    task's own lines (its evaluation module's ``evaluation_rows``)."""
    played = len(evaluation.episodes["steps"])
    tau = evaluation.tau
    policy = "greedy (argmax Q)" if tau == 0.0 else f"softmax at the final temperature tau = {tau:.4g}"
    rows = [("policy", policy), ("episodes played", str(played))]
    rows.append(("reached the goal", f"{evaluation.reached_fraction:.1%}" if played else "-"))
    rows.append(("mean steps to the goal (episodes that reached it)", _steps(evaluation.mean_steps_to_goal)))
    return rows + tasks.task(evaluation.task).evaluation_module.evaluation_rows(evaluation)


#: The columns of :func:`pair_rows`.
PAIR_COLUMNS = ("pair", "from centre", "steps", "episodes", "reached", "mean steps")


def pair_rows(evaluation: RunEvaluation) -> list[tuple[str, ...]]:
    """One row of :data:`PAIR_COLUMNS` per (start area, goal) pair of ``evaluation`` (none for a task
    without pairs)."""
    return [
        (p["pair"], "reached" if p["from_centre_reached"] else "not reached", str(p["from_centre_steps"]),
         str(p["episodes"]), str(p["reached"]), _steps(p["mean_steps_reached"]))
        for p in evaluation.pairs
    ]  # fmt: skip


def summary_rows(summary: dict, out) -> list[tuple[str, str]]:
    """The lines of the table that ``ferl train`` prints for a finished run's ``summary`` (``run.json``)
    written into ``out``: the learning, the task's criterion (its evaluation module's ``summary_rows``),
    the learned scale, divergence and times."""
    rows = [
        ("method", summary["config"]["method"]),
        ("episodes", f"{summary['episodes_done']}"),
        ("total steps", f"{summary['total_steps']}"),
        ("mean reward (last 100 episodes)", f"{summary['final_mean_reward']:.4f}"),
        ("mean steps (last 100 episodes)", f"{summary['final_mean_steps']:.2f}"),
    ]
    rows += tasks.task(summary["config"]["task"]).evaluation_module.summary_rows(summary)
    if "final_scale" in summary:
        rows.append(
            ("learned Z at the end", f"{summary['final_scale']:.4g} (from {summary['config']['scale']:g})")
        )
    if summary["diverged"]:
        rows.append(("DIVERGED in episode", str(summary["diverged_episode"])))
    wall = summary["wall_seconds"]
    rows.append(("learning time", f"{wall:.2f} s ({summary['total_steps'] / max(wall, 1e-9):,.0f} steps/s)"))
    if "kernel_load_seconds" in summary:
        load = summary["kernel_load_seconds"]
        rows.append(
            ("compiled kernels loaded in", f"{load:.2f} s (before learning; compiled once, then cached)")
        )
    rows.append(("data", summary["data_source"]))
    rows.append(("results", str(out)))
    return rows
