"""Environments of the paper, each one Gymnasium file over compiled dynamics shared with the engine."""

import gymnasium as gym


def register_envs() -> None:
    """Register the environments of ``ferl.tasks`` (``ferl/DigitFloor-v0``, ``ferl/VisualNavigation-v0``)
    with their step caps (idempotent)."""
    from ferl.tasks import TASKS

    for spec in TASKS.values():
        if spec.env_id not in gym.registry:
            gym.register(id=spec.env_id, entry_point=spec.entry_point, max_episode_steps=spec.max_steps)
