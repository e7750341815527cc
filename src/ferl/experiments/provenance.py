"""Where and when a result was made: what a reader of an old ``run.json`` needs beside its configuration."""

from __future__ import annotations

import os
import platform
import shlex
import sys
from datetime import UTC, datetime
from importlib.metadata import PackageNotFoundError, version

#: The libraries whose versions a run records (they decide its numbers or its files).
LIBRARIES = ("numpy", "numba", "gymnasium")


def cpu_name() -> str:
    """The processor's model name (Linux: ``/proc/cpuinfo``), else what :mod:`platform` knows of it."""
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown"


def _version(name):
    try:
        return version(name)
    except PackageNotFoundError:
        return None


def provenance() -> dict:
    """``utc`` (ISO 8601, when the run was written), ``command`` (the command line of the process, as a
    shell would take it), ``python``, the :data:`LIBRARIES`' versions, ``cpu``, ``cpu_count`` and
    ``platform`` (operating system and machine)."""
    return {
        "utc": datetime.now(UTC).isoformat(timespec="seconds"),
        "command": shlex.join(sys.argv),
        "python": platform.python_version(),
        **{name: _version(name) for name in LIBRARIES},
        "cpu": cpu_name(),
        "cpu_count": os.cpu_count(),
        "platform": platform.platform(),
    }
