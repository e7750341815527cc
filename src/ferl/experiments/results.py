"""Result files that are never half-written: every file goes to a temporary name first, then is renamed.

A run directory holds ``episodes.parquet``, ``params.npz``, ``learning_curve.png`` and, written last,
``run.json``. A directory without ``run.json`` is an unfinished run.

The columns of ``episodes.parquet`` (described in the README): ``episode``, ``steps`` (and the robot's
``collisions``) are int64; the robot's ``goal`` and ``start_area`` are names ("NE", "S": a dictionary column,
a pandas categorical, whose categories are :data:`NAMED_COLUMNS`' names in the order of their indices in
:mod:`ferl.envs.robot_world`). Older files hold float episode and step
counts and the bare integer codes of goal and start area: :func:`read_episodes` returns both formats alike.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from ferl.envs.robot_world import CORNERS, START_AREAS

RUN_FILE = "run.json"
EPISODES_FILE = "episodes.parquet"
PARAMS_FILE = "params.npz"
CURVE_FILE = "learning_curve.png"
TRAJECTORIES_FILE = "trajectories.parquet"  # robot task: greedy evaluation paths (Figures 8, 9)

#: Columns of ``episodes.parquet`` stored as names: their names by integer code (the engine records codes).
NAMED_COLUMNS = {"goal": CORNERS, "start_area": START_AREAS}
#: Columns of ``episodes.parquet`` that hold counts (int64; older files hold the first two as float64).
INTEGER_COLUMNS = ("episode", "steps", "collisions")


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


def episode_column(name, values):
    """One column of per-episode records as :func:`read_episodes` returns it, from the engine's records, a
    file of either format or this function's own output: counts (:data:`INTEGER_COLUMNS`) as int64, the
    robot's goal and start area (:data:`NAMED_COLUMNS`) as an object array of names; others unchanged."""
    values = np.asarray(values)
    if name in NAMED_COLUMNS and values.dtype.kind in "iuf":  # integer codes (float: an empty array)
        return np.asarray(NAMED_COLUMNS[name], dtype=object)[values.astype(np.int64)]
    if name in NAMED_COLUMNS:
        return values.astype(object)
    if name in INTEGER_COLUMNS and values.dtype.kind == "f":
        counts = values.astype(np.int64)
        if not np.array_equal(counts, values):
            raise ValueError(f"column {name!r} holds non-integer counts")
        return counts
    return values


def episode_table(records):
    """All columns of ``records`` through :func:`episode_column`."""
    return {name: episode_column(name, values) for name, values in records.items()}


def _arrow_column(name, values):
    values = episode_column(name, values)
    if name not in NAMED_COLUMNS:
        return values
    names = NAMED_COLUMNS[name]
    unknown = sorted(set(values.tolist()) - set(names))
    if unknown:
        raise ValueError(f"column {name!r}: unknown names {unknown} (known: {', '.join(names)})")
    codes = np.array([names.index(v) for v in values.tolist()], dtype=np.int8)
    return pa.DictionaryArray.from_arrays(codes, pa.array(names))


def write_episodes(path, records):
    """Per-episode records (``episode``, ``reward``, ``steps``, ``tau`` ...) as a Parquet table, in the
    types of :func:`episode_column` (robot goal and start area as dictionary columns of names)."""
    path = Path(path)
    table = pa.table({k: _arrow_column(k, v) for k, v in records.items()})
    tmp = _tmp_path(path)
    pq.write_table(table, tmp)
    os.replace(tmp, path)


def read_episodes(path, columns=None):
    """The per-episode table of a run (all columns, or those named in ``columns``) as a dict of NumPy
    arrays, in the types of :func:`episode_column` whichever format the file has."""
    table = pq.read_table(path, columns=columns)
    return {name: episode_column(name, table.column(name).to_numpy()) for name in table.column_names}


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
