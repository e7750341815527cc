"""Environments of the paper, each one Gymnasium file over compiled dynamics shared with the engine."""

import gymnasium as gym


def register_envs() -> None:
    """Register ``ferl/DigitFloor-v0`` and ``ferl/VisualNavigation-v0`` (idempotent)."""
    specs = {
        "ferl/DigitFloor-v0": ("ferl.envs.digit_floor:DigitFloorEnv", 1000),
        "ferl/VisualNavigation-v0": ("ferl.envs.visual_navigation:VisualNavigationEnv", 2000),
    }
    for env_id, (entry_point, max_steps) in specs.items():
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=entry_point, max_episode_steps=max_steps)
