"""Did a robot run learn? The paper's criterion (section 3.2) read off the final learning episodes.

The paper counts a run as failed when the robot "failed to learn to navigate to the goal for at least one
starting area and one goal area". ferl looks at the final ``window`` episodes of learning (default: the
last 10%, at least 100) and calls a (starting area, goal) pair failed when more than half of its episodes
there ran into the time limit without reaching the goal. A run has learned when no pair failed.
"""

from __future__ import annotations

import numpy as np

from ferl.envs.robot_world import CORNERS, START_AREAS
from ferl.experiments.results import episode_column


def final_window(n_episodes, fraction=0.1, minimum=100):
    """Number of final episodes the criterion looks at."""
    return int(min(n_episodes, max(minimum, round(fraction * n_episodes))))


def failed_pairs(records, *, fraction=0.1, minimum=100):
    """The (starting area, goal) pairs, as names like ``"S->NE"``, that the run failed to learn.

    ``records``: per-episode ``reward``, ``start_area`` and ``goal``, the last two as names (a run's
    ``episodes.parquet``) or as the engine's integer codes (``ferl.engine.run``, older files)."""
    n = len(records["reward"])
    if n == 0:
        return []
    last = slice(n - final_window(n, fraction, minimum), n)
    reached = np.asarray(records["reward"])[last] > 0
    start = episode_column("start_area", np.asarray(records["start_area"])[last])  # names, or codes
    goal = episode_column("goal", np.asarray(records["goal"])[last])
    failed = []
    for s in START_AREAS:
        for g in CORNERS:
            mask = (start == s) & (goal == g)
            if mask.any() and reached[mask].mean() < 0.5:
                failed.append(f"{s}->{g}")
    return failed
