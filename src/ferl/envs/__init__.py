"""Environments of the paper, each one Gymnasium file over compiled dynamics shared with the engine."""


def register_envs() -> None:
    """Register the environments of ``ferl.tasks`` (``ferl/DigitFloor-v0``, ``ferl/VisualNavigation-v0``)
    with their step caps (idempotent)."""
    from ferl.tasks import TASKS, register_env

    for spec in TASKS.values():
        register_env(spec)
