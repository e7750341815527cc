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

__all__ = ["RunEvaluation", "evaluate_run", "play", "policy"]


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


def evaluation_rows(evaluation: RunEvaluation) -> list[tuple[str, str]]:
    """The task's own lines of ``ferl evaluate``'s table for ``evaluation``."""
    return tasks.task(evaluation.task).evaluation_module.evaluation_rows(evaluation)
