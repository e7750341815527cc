"""Result files that are never half-written, and the one rule of what makes a run finished.

A run directory holds ``episodes.parquet``, ``params.npz``, ``learning_curve.png`` (robot runs also
``trajectories.parquet``) and, written last, ``run.json``. Every file is written through
:func:`ferl.atomic.atomic_path` (temporary name, fsync, rename, fsync of the directory).

A run is **finished** (:func:`check_finished`) when its ``run.json`` is a JSON object with a valid
configuration and every data file it lists (``files``: name -> size in bytes; older runs: the
standard files) exists with that size and opens: the Parquet footer reads, the ``.npz`` archive's
central directory reads. Anything less (no ``run.json``, ``{}``, a truncated parquet) is an
unfinished run that a sweep redoes and a report leaves out with a warning naming the reason.

The columns of ``episodes.parquet`` (described in the README): ``episode``, ``steps`` (and the robot's
``collisions``) are int64; the robot's ``goal`` and ``start_area`` are names ("NE", "S": a dictionary column,
a pandas categorical, whose categories are :data:`NAMED_COLUMNS`' names in the order of their indices in
:mod:`ferl.envs.robot_world`). Older files hold float episode and step
counts and the bare integer codes of goal and start area: :func:`read_episodes` returns both formats alike.
"""

from __future__ import annotations

import json
import zipfile
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from ferl import tasks
from ferl.atomic import atomic_path, atomic_write_bytes

RUN_FILE = "run.json"
EPISODES_FILE = "episodes.parquet"
PARAMS_FILE = "params.npz"
CURVE_FILE = "learning_curve.png"
TRAJECTORIES_FILE = "trajectories.parquet"  # robot task: greedy evaluation paths (Figures 8, 9)
CHECKPOINT_FILE = "checkpoint.npz"  # an unfinished run's state at an episode boundary (ferl train --resume)
#: Files a run.json written before the ``files`` list existed must have.
LEGACY_REQUIRED = (EPISODES_FILE, PARAMS_FILE)
#: Columns of ``episodes.parquet`` stored as names: their names by integer code (the engine records codes;
#: each task names its own, ``ferl.tasks.Task.named_records``).
NAMED_COLUMNS = {name: names for t in tasks.TASKS.values() for name, names in t.named_records.items()}
#: Columns of ``episodes.parquet`` that hold counts (int64; older files hold the first two as float64).
INTEGER_COLUMNS = ("episode", "steps", "collisions")

__all__ = [
    "CHECKPOINT_FILE",
    "EPISODES_FILE",
    "PARAMS_FILE",
    "RUN_FILE",
    "TRAJECTORIES_FILE",
    "atomic_write_bytes",
    "check_finished",
    "episode_column",
    "episode_table",
    "file_list",
    "is_finished",
    "read_episodes",
    "read_run",
    "write_episodes",
    "write_json",
]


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
    table = pa.table({k: _arrow_column(k, v) for k, v in records.items()})
    with atomic_path(path) as tmp:
        pq.write_table(table, tmp)


def read_episodes(path, columns=None):
    """The per-episode table of a run (all columns, or those named in ``columns``) as a dict of NumPy
    arrays, in the types of :func:`episode_column` whichever format the file has."""
    table = pq.read_table(path, columns=columns)
    return {name: episode_column(name, table.column(name).to_numpy()) for name in table.column_names}


def file_list(directory, names) -> dict[str, int]:
    """``{name: size in bytes}`` of the files ``names`` in ``directory`` (for ``run.json``'s ``files``)."""
    return {name: (Path(directory) / name).stat().st_size for name in names}


def read_run(directory):
    """``run.json`` of a run directory as a dict; ``ValueError`` when it is missing or not a JSON object."""
    path = Path(directory) / RUN_FILE
    if not path.is_file():
        raise ValueError(f"{directory}: no finished run here ({RUN_FILE} missing)")
    try:
        summary = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ValueError(f"{path}: not valid JSON ({exc})") from None
    except OSError as exc:
        raise ValueError(f"{path}: cannot read ({exc.strerror or exc})") from None
    if not isinstance(summary, dict):
        raise ValueError(f"{path}: not a run summary (a JSON {type(summary).__name__}, not an object)")
    return summary


def _check_file(path: Path, size):
    if not path.is_file():
        raise ValueError(f"{path}: missing")
    if size is not None and path.stat().st_size != size:
        raise ValueError(f"{path}: {path.stat().st_size} bytes, run.json says {size} (truncated?)")
    try:
        if path.suffix == ".parquet":
            pq.read_metadata(path)  # the footer: a truncated or foreign file fails here
        elif path.suffix == ".npz":
            with zipfile.ZipFile(path):  # the central directory, at the end of the file
                pass
    except (OSError, ValueError, zipfile.BadZipFile, pa.ArrowException) as exc:
        raise ValueError(f"{path}: does not open ({exc})") from None


#: directory -> (the stats of run.json and its files, when they last passed the checks). A sweep and its
#: report scan the same runs several times; a run whose files have not changed is not opened again.
_checked: dict[Path, tuple] = {}


def _stats(directory: Path, names) -> tuple:
    out = []
    for name in (RUN_FILE, *names):
        st = (directory / name).stat()
        out.append((name, st.st_size, st.st_mtime_ns, st.st_ino))
    return tuple(out)


def check_finished(directory) -> dict:
    """``run.json`` of a finished run (see the module docstring); ``ValueError`` saying what is missing."""
    from ferl.experiments.config import RunConfig

    directory = Path(directory)
    summary = read_run(directory)
    where = directory / RUN_FILE
    config = summary.get("config")
    if not isinstance(config, dict):
        raise ValueError(f"{where}: no configuration ('config' missing or not an object)")
    try:
        RunConfig(**config)
    except TypeError as exc:
        raise ValueError(f"{where}: configuration not understood ({exc})") from None
    files = summary.get("files")
    if files is None:
        files = dict.fromkeys(LEGACY_REQUIRED)
    elif not isinstance(files, dict):
        raise ValueError(f"{where}: 'files' is not an object")
    try:
        if _checked.get(directory) == _stats(directory, files):
            return summary
    except OSError:
        pass  # a file is missing: the checks below say which
    for name, size in files.items():
        _check_file(directory / name, size)
    _checked[directory] = _stats(directory, files)
    return summary


def is_finished(directory) -> bool:
    """Whether ``directory`` holds a finished run (:func:`check_finished` without the reason)."""
    try:
        check_finished(directory)
    except ValueError:
        return False
    return True
