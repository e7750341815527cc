"""The evaluation of a task that has no criterion of its own, and the functions every evaluation module has.

A task's evaluation module (``ferl.tasks.Task.evaluation``) provides:

``evaluate_learning(approximator, env, agent, records, diverged) -> Evaluation``
    the summary entries of a finished run (``run.json``): ``records`` are its episodes, ``diverged`` tells
    that it stopped at a NaN or infinite Q.
``evaluate_policy(approximator, env, task, tau, episodes, seed) -> RunEvaluation``
    the learned policy at temperature ``tau`` (0: greedy) played for ``episodes`` episodes, and the
    task's success criterion for it (``ferl evaluate``).
``evaluation_rows(evaluation) -> list[tuple[str, str]]``
    the task's own lines of ``ferl evaluate``'s table.
``summary_rows(summary) -> list[tuple[str, str]]``
    the task's own lines of the summary table that ``ferl train TASK`` prints, from a finished run's
    summary (what ``evaluate_learning`` added to it).
``benchmark_cases(task, values) -> list[tuple[str, int, dict]]``
    what ``ferl bench`` times of the task: ``(label, episodes, env_kwargs)`` per case; ``values`` are the
    values of the task's int options with choices that ``ferl bench`` was given (``{flag: [value, ...]}``;
    an option not given: the cases' own).
``setting(config) -> tuple``, ``setting_label(value) -> str``, ``setting_order(value) -> tuple``
    the setting of the task that a study of it varies, read from a run's recorded ``config``, in words and
    in the paper's order (reports group runs by it).

Here: no success criterion (``success`` is ``None``), and the setting is the temperature schedule of
eq. 14, ``(tau0, tauk)``.
"""

from __future__ import annotations

from ferl.evaluation.policy import Evaluation, RunEvaluation, play


def evaluate_learning(approximator, env, agent, records, diverged) -> Evaluation:
    """No entries beyond the common ones of a run's summary."""
    return Evaluation({})


def evaluate_policy(approximator, env, task, tau, episodes, seed) -> RunEvaluation:
    """``episodes`` played from ``env`` reset once with ``seed``."""
    env.reset(seed=seed)
    played = play(approximator, env, episodes, tau=tau, seed=seed)
    return RunEvaluation(task, tau, played, None)


def evaluation_rows(evaluation) -> list[tuple[str, str]]:
    return []


def summary_rows(summary: dict) -> list[tuple[str, str]]:
    return []


def setting(config: dict) -> tuple:
    """The temperature schedule of eq. 14, ``(tau0, tauk)``."""
    return (float(config["tau0"]), float(config["tauk"]))


def setting_label(value: tuple) -> str:
    return f"τ0 = {value[0]:g}, τk = {value[1]:g}"


def setting_order(value: tuple) -> tuple:
    """tau0 ascending, then tauk descending (the paper's order of Figure 4 and Table 2)."""
    return (value[0], -value[1])


def benchmark_cases(task, values) -> list[tuple[str, int, dict]]:
    """One case: 100 episodes of the environment's defaults."""
    return [(task.title or task.name, 100, {})]
