"""What a learned digit floor policy does: the paper's success criterion (section 3.1) and its ingredients."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ferl.envs.digit_floor import GOAL_DIGIT, OPTIMAL_ACTION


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
