"""Did a robot run learn? The paper's criterion (section 3.2) read off the final learning episodes.

The paper counts a run as failed when the robot "failed to learn to navigate to the goal for at least one
starting area and one goal area". ferl looks at the final ``window`` episodes of learning (default: the
last 10%, at least 100) and calls a (starting area, goal) pair failed when more than half of its episodes
there ran into the time limit without reaching the goal. A run has learned when no pair failed.
"""

from __future__ import annotations

import numpy as np

from ferl.envs.robot_world import CORNERS, START_AREAS


def final_window(n_episodes, fraction=0.1, minimum=100):
    """Number of final episodes the criterion looks at."""
    return int(min(n_episodes, max(minimum, round(fraction * n_episodes))))


def failed_pairs(records, *, fraction=0.1, minimum=100):
    """The (starting area, goal) pairs, as names like ``"S->NE"``, that the run failed to learn."""
    n = len(records["reward"])
    if n == 0:
        return []
    last = slice(n - final_window(n, fraction, minimum), n)
    reached = np.asarray(records["reward"])[last] > 0
    start = np.asarray(records["start_area"])[last]
    goal = np.asarray(records["goal"])[last]
    failed = []
    for s in range(len(START_AREAS)):
        for g in range(len(CORNERS)):
            mask = (start == s) & (goal == g)
            if mask.any() and reached[mask].mean() < 0.5:
                failed.append(f"{START_AREAS[s]}->{CORNERS[g]}")
    return failed
