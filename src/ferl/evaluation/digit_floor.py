"""The digit floor's evaluation (section 3.1): is the greedy action optimal for every image of every state?

The task's evaluation module (``ferl.evaluation.generic`` lists its functions); the study setting is the
temperature schedule of eq. 14, as in the generic evaluation.
"""

from __future__ import annotations

import inspect
from dataclasses import dataclass

import numpy as np

from ferl.envs.digit_floor import GOAL_DIGIT, OPTIMAL_ACTION, DigitFloorEnv
from ferl.evaluation.generic import setting, setting_label, setting_order
from ferl.evaluation.policy import Evaluation, RunEvaluation, play

__all__ = ["evaluate_greedy", "evaluate_learning", "evaluate_policy", "evaluation_rows", "setting",
           "setting_label", "setting_order", "summary_rows", "benchmark_cases"]  # fmt: skip


@dataclass(frozen=True)
class GreedyEvaluation:
    """Greedy actions argmax_a Q(s, a) for every image of every non-goal state."""

    digits: np.ndarray  # (n,) digit of each evaluated image
    greedy: np.ndarray  # (n,) greedy action
    optimal: np.ndarray  # (n,) optimal action
    q_values: np.ndarray  # (n, 4)

    @property
    def optimal_fraction(self):
        """Share of the images whose greedy action is the optimal one."""
        return float(np.mean(self.greedy == self.optimal))

    @property
    def success(self):
        """Section 3.1: successful learning = greedy action optimal for all 20 images of all 8 states."""
        return bool(np.all(self.greedy == self.optimal))


def evaluate_greedy(approximator, env):
    """Evaluate ``approximator`` on the image sets of a (reset) ``DigitFloorEnv``."""
    base = env.unwrapped
    if base.images is None:
        raise ValueError("the environment has no images yet: call reset() first")
    digits, greedy, optimal, q_values = [], [], [], []
    for digit in range(1, 10):
        if digit == GOAL_DIGIT:
            continue
        for image in base.images[digit - 1]:
            q = approximator.values(image)
            digits.append(digit)
            q_values.append(q)
            greedy.append(int(np.argmax(q)))
            optimal.append(OPTIMAL_ACTION[digit])
    return GreedyEvaluation(np.array(digits), np.array(greedy), np.array(optimal), np.array(q_values))


def evaluate_learning(approximator, env, agent, records, diverged) -> Evaluation:
    """``success`` (greedy optimal for every image) and ``greedy_optimal_fraction``
    (:func:`evaluate_greedy`); ``False`` and 0 for a diverged run."""
    if diverged:
        return Evaluation({"success": False, "greedy_optimal_fraction": 0.0})
    evaluation = evaluate_greedy(approximator, env)
    return Evaluation({"success": evaluation.success, "greedy_optimal_fraction": evaluation.optimal_fraction})


def evaluate_policy(approximator, env, task, tau, episodes, seed) -> RunEvaluation:
    """Section 3.1's criterion (:func:`evaluate_greedy` on the run's image sets: ``env`` is reset with its
    seed) and ``episodes`` played from the environment's own random stream."""
    criterion = evaluate_greedy(approximator, env)
    played = play(approximator, env, episodes, tau=tau, seed=seed)
    return RunEvaluation(
        task, tau, played, criterion.success, criterion.optimal_fraction, n_checked=len(criterion.digits)
    )


def evaluation_rows(evaluation) -> list[tuple[str, str]]:
    return [
        (f"success (greedy optimal for all {evaluation.n_checked} images)", str(evaluation.success)),
        ("greedy optimal fraction", f"{evaluation.greedy_optimal_fraction:.3f}"),
    ]


def summary_rows(summary: dict) -> list[tuple[str, str]]:
    """Section 3.1's criterion of a finished run (:func:`evaluate_learning`), for ``ferl train``'s table."""
    default = inspect.signature(DigitFloorEnv).parameters["images_per_state"].default
    per_state = summary["config"].get("env_kwargs", {}).get("images_per_state", default)
    n_images = per_state * len(OPTIMAL_ACTION)  # every image of every non-goal state
    return [
        (f"success (greedy optimal for all {n_images} images)", str(summary["success"])),
        ("greedy optimal fraction", f"{summary['greedy_optimal_fraction']:.3f}"),
    ]


def benchmark_cases(task, values) -> list[tuple[str, int, dict]]:
    """``ferl bench``: 3000 episodes of the paper's digit floor (most of them short, once learned)."""
    return [(task.title, 3000, {})]
