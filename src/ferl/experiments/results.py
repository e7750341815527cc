"""Result files that are never half-written: every file goes to a temporary name first, then is renamed.

A run directory holds ``episodes.parquet``, ``params.npz``, ``learning_curve.png`` and, written last,
``run.json``. A directory without ``run.json`` is an unfinished run.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

RUN_FILE = "run.json"
EPISODES_FILE = "episodes.parquet"
PARAMS_FILE = "params.npz"
CURVE_FILE = "learning_curve.png"
TRAJECTORIES_FILE = "trajectories.parquet"  # robot task: greedy evaluation paths (Figures 8, 9)


def _tmp_path(path: Path) -> Path:
    return path.with_name(f".{path.name}.{os.getpid()}.tmp")


def atomic_write_bytes(path, data: bytes):
    path = Path(path)
    tmp = _tmp_path(path)
    with open(tmp, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def write_json(path, obj):
    atomic_write_bytes(path, (json.dumps(obj, indent=2, sort_keys=True) + "\n").encode())


def write_episodes(path, records):
    """Per-episode records (``episode``, ``reward``, ``steps``, ``tau`` ...) as a Parquet table."""
    path = Path(path)
    table = pa.table({k: np.asarray(v) for k, v in records.items()})
    tmp = _tmp_path(path)
    pq.write_table(table, tmp)
    os.replace(tmp, path)


def read_episodes(path):
    """The per-episode table of a run as a dict of NumPy arrays."""
    table = pq.read_table(path)
    return {name: table.column(name).to_numpy() for name in table.column_names}


def read_run(directory):
    """``run.json`` of a finished run directory; ``ValueError`` when the run is missing or unfinished."""
    path = Path(directory) / RUN_FILE
    if not path.is_file():
        raise ValueError(f"{directory}: no finished run here ({RUN_FILE} missing)")
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path}: not valid JSON ({exc})") from None


def start_run_dir(directory):
    """Create ``directory`` and remove a stale completion marker, so a rerun is never mistaken for done."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    (directory / RUN_FILE).unlink(missing_ok=True)
    return directory
