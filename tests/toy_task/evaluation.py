"""The chain's evaluation: the greedy policy reaches the goal on the shortest path (``length - 1`` steps)."""

from __future__ import annotations

from ferl.evaluation.generic import evaluation_rows, setting, setting_label, setting_order
from ferl.evaluation.policy import Evaluation, RunEvaluation, play

__all__ = ["evaluate_learning", "evaluate_policy", "evaluation_rows", "setting", "setting_label",
           "setting_order"]  # fmt: skip


def _greedy_steps(approximator, env):
    env.reset(seed=0)
    return int(play(approximator, env, 1, tau=0.0)["steps"][0])


def evaluate_learning(approximator, env, agent, records, diverged) -> Evaluation:
    if diverged:
        return Evaluation({"success": False})
    return Evaluation({"success": _greedy_steps(approximator, env) == env.unwrapped.length - 1})


def evaluate_policy(approximator, env, task, tau, episodes, seed) -> RunEvaluation:
    success = _greedy_steps(approximator, env) == env.unwrapped.length - 1
    env.reset(seed=seed)
    return RunEvaluation(task, tau, play(approximator, env, episodes, tau=tau, seed=seed), success)
