"""Tasks for the worker pool's tests (test_workers.py): module-level functions, which a spawned worker
imports by name."""

from __future__ import annotations

import os
import time


def pid_after(seconds: float) -> int:
    """This worker's process id, after ``seconds``."""
    time.sleep(seconds)
    return os.getpid()
