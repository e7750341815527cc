"""A tiny real robot run (20 learning episodes, 2 goals) for the Figure 8/9 and ``ferl animate`` tests."""

from __future__ import annotations

import pytest

from ferl.experiments.config import resolve_config
from ferl.experiments.train import train


@pytest.fixture(scope="session")
def tiny_robot_run(tmp_path_factory):
    """``OUT`` holding ``OUT/runs/robot-scaled-ferl-2-0``, a finished run with ``trajectories.parquet``."""
    out = tmp_path_factory.mktemp("tiny-robot")
    config = resolve_config("robot", "scaled-ferl", episodes=20, seed=0, env_kwargs={"n_goals": 2})
    train(config, out / "runs" / "robot-scaled-ferl-2-0")
    return out
