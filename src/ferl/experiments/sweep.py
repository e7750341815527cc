"""Sweeps: many learning runs, executed locally or on Ray, whose results are never lost or half-written.

The format of a sweep file is described in :mod:`ferl.experiments.sweep_spec`; the shipped presets
(``ferl/presets/*.toml``, :func:`preset_path`) are such files. :func:`run_sweep` executes a list of run
configurations into an output directory::

    <out>/runs/<task>-<method>-<run_id>/   one finished run: episodes.parquet, params.npz,
                                           learning_curve.png, run.json (written last)
    <out>/summary.parquet                  one row per finished run, rebuilt from the run directories
    <out>/failures.log                     tracebacks of the runs that raised (only when some did)

Each run executes in a worker (:func:`ferl.experiments.backends.execute_run`), which returns its
records, summary and learned model to this driver. The driver writes the run into a temporary sibling
``<out>/runs/.tmp-<name>-<pid>`` with :func:`ferl.experiments.train.save_run` and then renames it into
place, so a run directory exists only complete. Running the same sweep again skips the finished runs
and redoes the rest (temporary directories of dead processes are deleted), so a sweep killed at any
moment and started again ends with exactly the files of an uninterrupted one (the timings ``wall_seconds``,
``cpu_seconds`` and ``kernel_load_seconds`` and the time and command line of ``provenance`` aside).

A run that diverges is a result (``diverged`` in its summary). A run that raises is reported by name,
its traceback goes to ``failures.log``, the sweep goes on, and :class:`SweepOutcome` counts it as failed.
"""

from __future__ import annotations

import json
import os
import shutil
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

from ferl.atomic import atomic_path, fsync_dir
from ferl.experiments import results
from ferl.experiments.backends import (
    BACKENDS,
    BackendUnavailable,
    default_jobs,
    import_ray,
    run_local,
    run_ray,
)
from ferl.experiments.config import RunConfig
from ferl.experiments.sweep_spec import (
    SweepSpec,
    expand_spec,
    load_sweep_spec,
    parse_only,
    preset_names,
    preset_path,
    read_sweep_spec,
    run_id,
    run_name,
    select_runs,
)

__all__ = [
    "BackendUnavailable",
    "RunFailure",
    "SweepOutcome",
    "SweepSpec",
    "build_summary",
    "expand_spec",
    "finished_runs",
    "load_sweep_spec",
    "parse_only",
    "preset_names",
    "preset_path",
    "read_sweep_spec",
    "run_id",
    "run_name",
    "run_sweep",
    "scan_runs",
    "select_runs",
    "write_summary",
]

RUNS_DIR = "runs"
SUMMARY_FILE = "summary.parquet"
FAILURES_FILE = "failures.log"
TMP_PREFIX = ".tmp-"
CHECKPOINT_PREFIX = ".checkpoint-"


@dataclass
class RunFailure:
    """A run whose worker raised: its directory name, configuration, one-line error and traceback."""

    name: str
    config: RunConfig
    error: str
    traceback: str


@dataclass
class SweepOutcome:
    """What :func:`run_sweep` did. ``diverged`` counts the diverged runs among those done now."""

    total: int
    done: int
    skipped: int
    diverged: int
    failed: int
    summary_path: Path
    out_dir: Path
    wall_seconds: float
    failures: list[RunFailure] = field(default_factory=list)

    @property
    def ok(self):
        return self.failed == 0


def _pid_alive(pid):
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError):
        return True
    return True


def clean_stale_tmp(runs_dir: Path):
    """Delete the temporary run directories of processes that no longer run (killed sweeps)."""
    if not runs_dir.is_dir():
        return
    for path in runs_dir.iterdir():
        if not (path.name.startswith(TMP_PREFIX) and path.is_dir()):
            continue
        pid = path.name.rsplit("-", 1)[-1]
        if not pid.isdigit() or int(pid) == os.getpid() or not _pid_alive(int(pid)):
            shutil.rmtree(path, ignore_errors=True)


def clean_finished_checkpoints(runs_dir: Path):
    """Delete the checkpoints of runs that are finished (by this sweep, another sweep or ``ferl train``):
    nothing resumes from them. The checkpoints of unfinished runs stay for the sweep that resumes them."""
    if not runs_dir.is_dir():
        return
    for path in runs_dir.glob(f"{CHECKPOINT_PREFIX}*.npz"):
        name = path.name.removeprefix(CHECKPOINT_PREFIX).removesuffix(".npz")
        if results.is_finished(runs_dir / name):
            path.unlink(missing_ok=True)


def scan_runs(out_dir) -> tuple[list[tuple[Path, dict]], list[tuple[Path, str]]]:
    """One pass over ``<out_dir>/runs``: ``(finished, unfinished)``, sorted by directory.

    ``finished``: ``(directory, run.json summary)`` of every finished run (a valid ``run.json`` whose files
    exist and open, :func:`ferl.experiments.results.check_finished`); ``unfinished``: ``(directory,
    reason)`` of every other directory with a ``run.json``. Each run directory is checked once.
    """
    runs_dir = Path(out_dir) / RUNS_DIR
    finished, unfinished = [], []
    if not runs_dir.is_dir():
        return finished, unfinished
    for p in sorted(runs_dir.iterdir()):
        if p.name.startswith(".") or not p.is_dir():
            continue
        try:
            finished.append((p, results.check_finished(p)))
        except ValueError as exc:
            if (p / results.RUN_FILE).is_file():
                unfinished.append((p, str(exc)))
    return finished, unfinished


def finished_runs(out_dir) -> list[Path]:
    """The finished run directories under ``<out_dir>/runs``, sorted (:func:`scan_runs`)."""
    return [p for p, _ in scan_runs(out_dir)[0]]


def checkpoint_path(runs_dir: Path, config: RunConfig) -> Path:
    """Where a sweep's worker keeps the checkpoint of an unfinished run (hidden from the run scan)."""
    return Path(runs_dir) / f"{CHECKPOINT_PREFIX}{run_name(config)}.npz"


def write_run(runs_dir: Path, config: RunConfig, payload: dict) -> Path:
    """Write a worker's result as ``runs_dir/<name>``: into a temporary sibling, then one rename."""
    from ferl.experiments.train import save_run

    name = run_name(config)
    final = runs_dir / name
    tmp = runs_dir / f"{TMP_PREFIX}{name}-{os.getpid()}"
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir(parents=True)
    trajectories = payload.get("trajectories")
    save_run(tmp, config, payload["records"], payload["summary"], payload["approximator"], trajectories)
    fsync_dir(tmp)
    if results.is_finished(final):  # another sweep finished the same run meanwhile
        shutil.rmtree(tmp)
        checkpoint_path(runs_dir, config).unlink(missing_ok=True)
        return final
    if final.exists():  # an unfinished directory (a crash, a corrupt file): replace it
        shutil.rmtree(final)
    os.rename(tmp, final)
    fsync_dir(runs_dir)
    checkpoint_path(runs_dir, config).unlink(missing_ok=True)
    return final


# --- summary table --------------------------------------------------------------------------------

_CONFIG_COLUMNS = [
    ("task", pa.string()),
    ("method", pa.string()),
    ("episodes", pa.int64()),
    ("seed", pa.int64()),
    ("tau0", pa.float64()),
    ("tauk", pa.float64()),
    ("alpha", pa.float64()),
    ("gamma", pa.float64()),
    ("lam", pa.float64()),
    ("hidden", pa.int64()),
    ("scale", pa.float64()),
    ("dtype", pa.string()),
    ("bias_init_std", pa.float64()),
    ("weight_init_std", pa.float64()),
    ("traces", pa.string()),
    ("scale_alpha", pa.float64()),  # 0: Z fixed; a learned Z's final value is the final_scale column
]
_RESULT_COLUMNS = [
    ("success", pa.bool_()),
    ("greedy_optimal_fraction", pa.float64()),
    ("final_mean_reward", pa.float64()),
    ("final_mean_steps", pa.float64()),
    ("episodes_done", pa.int64()),
    ("total_steps", pa.int64()),
    ("diverged", pa.bool_()),
    ("diverged_episode", pa.int64()),
    ("wall_seconds", pa.float64()),
    ("cpu_seconds", pa.float64()),
    ("kernel_load_seconds", pa.float64()),
    ("data_source", pa.string()),
    ("ferl_version", pa.string()),
    ("ferl_source_sha256", pa.string()),
]
_SKIP = {"config", "seed"} | {name for name, _ in _RESULT_COLUMNS}


def _column(values, type_=None):
    if type_ is not None:
        return pa.array(values, type=type_)
    try:
        return pa.array(values)
    except (pa.ArrowInvalid, pa.ArrowTypeError):  # mixed types across runs: keep them as JSON text
        return pa.array([None if v is None else json.dumps(v) for v in values], type=pa.string())


def _sort_key(row):
    cfg = [row[name] for name, _ in _CONFIG_COLUMNS if name != "seed"]
    return (row["env_kwargs"], [(v is None, v if v is not None else 0) for v in cfg], row["seed"])


def build_summary(out_dir) -> pa.Table:
    """One row per finished run under ``<out_dir>/runs``: run id, every config value, the results.

    Columns: ``run_id``, ``run_dir``, the configuration (``task`` ... ``scale_alpha``), ``env_kwargs``
    (sorted JSON) and one ``env_<key>`` column per environment option, then ``success``,
    ``greedy_optimal_fraction`` (null for the robot task), ``final_mean_reward``, ``final_mean_steps``,
    ``episodes_done``, ``total_steps``, ``diverged``, ``diverged_episode``, ``wall_seconds``,
    ``cpu_seconds`` and ``kernel_load_seconds`` (null for runs of older versions), ``data_source``,
    ``ferl_version``, ``ferl_source_sha256`` (null for runs of older versions) and any further scalar
    values a task records in ``run.json``.
    """
    rows = []
    for directory, summary in scan_runs(out_dir)[0]:
        try:
            config = RunConfig(**summary["config"])
        except (ValueError, TypeError, KeyError) as exc:  # a run.json of another ferl version
            warnings.warn(f"{directory}: left out of the summary ({exc})", stacklevel=2)
            continue
        row = {"run_id": run_id(config), "run_dir": directory.name}
        row.update({name: getattr(config, name) for name, _ in _CONFIG_COLUMNS})
        row["env_kwargs"] = json.dumps(config.env_kwargs, sort_keys=True)
        row["_env"] = config.env_kwargs
        row.update({name: summary.get(name) for name, _ in _RESULT_COLUMNS})
        row["_extra"] = {
            k: v
            for k, v in summary.items()
            if k not in _SKIP and (v is None or isinstance(v, bool | int | float | str))
        }
        rows.append(row)
    rows.sort(key=_sort_key)
    env_keys = sorted({k for r in rows for k in r["_env"]})
    extra_keys = sorted({k for r in rows for k in r["_extra"]})
    columns = {
        "run_id": _column([r["run_id"] for r in rows], pa.string()),
        "run_dir": _column([r["run_dir"] for r in rows], pa.string()),
    }
    for name, type_ in _CONFIG_COLUMNS:
        columns[name] = _column([r[name] for r in rows], type_)
    columns["env_kwargs"] = _column([r["env_kwargs"] for r in rows], pa.string())
    for key in env_keys:
        columns[f"env_{key}"] = _column([r["_env"].get(key) for r in rows])
    for name, type_ in _RESULT_COLUMNS:
        columns[name] = _column([r[name] for r in rows], type_)
    for key in extra_keys:
        if key not in columns:
            columns[key] = _column([r["_extra"].get(key) for r in rows])
    return pa.table(columns)


def write_summary(out_dir) -> Path:
    """Rebuild ``<out_dir>/summary.parquet`` from the run directories (atomically); its path."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / SUMMARY_FILE
    table = build_summary(out_dir)
    with atomic_path(path) as tmp:
        pq.write_table(table, tmp)
    return path


# --- the driver -----------------------------------------------------------------------------------


def _progress(console, total):
    from rich.console import Console
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    return Progress(
        TextColumn("[bold]sweep"),
        BarColumn(bar_width=30),
        MofNCompleteColumn(),
        TextColumn("runs"),
        TimeElapsedColumn(),
        TextColumn("eta"),
        TimeRemainingColumn(),
        TextColumn("diverged {task.fields[diverged]}  failed {task.fields[failed]}"),
        console=console or Console(stderr=True),
    )


def run_sweep(
    configs, out_dir, jobs=None, backend="local", address=None, progress=True, console=None
) -> SweepOutcome:
    """Run every configuration not finished yet in ``out_dir``; write each run and the summary table.

    ``configs``: a list of :class:`RunConfig` (e.g. from :func:`load_sweep_spec`) or a :class:`SweepSpec`.
    ``jobs``: worker processes (local) or CPUs / runs in flight (Ray); default all cores; ``jobs=1``
    with the local backend runs in this process. ``backend``: ``"local"`` or ``"ray"`` (``address``: a
    Ray cluster, else a local Ray instance). ``progress``: one rich progress display for the sweep.
    """
    start = time.perf_counter()
    if isinstance(configs, SweepSpec):
        configs = expand_spec(configs)
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {', '.join(BACKENDS)}, got {backend!r}")
    if backend == "local" and address is not None:
        raise ValueError("address applies to the ray backend only")
    if jobs is not None and (isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1):
        raise ValueError(f"jobs must be a positive integer, got {jobs!r}")
    if backend == "ray":
        import_ray()  # fail now, with the install hint, rather than after the checks

    out_dir = Path(out_dir)
    runs_dir = out_dir / RUNS_DIR
    runs_dir.mkdir(parents=True, exist_ok=True)
    clean_stale_tmp(runs_dir)
    clean_finished_checkpoints(runs_dir)
    unique = list({run_name(c): c for c in configs}.values())
    todo = [c for c in unique if not results.is_finished(runs_dir / run_name(c))]
    skipped = len(unique) - len(todo)
    done = diverged = 0
    failures: list[RunFailure] = []

    checkpoints = [checkpoint_path(runs_dir, c) for c in todo]
    if backend == "ray":
        stream = run_ray(todo, jobs, address, checkpoints)
    else:
        stream = run_local(todo, jobs or default_jobs(), checkpoints)
    display = _progress(console, len(todo)) if progress and todo else None
    try:
        if display is not None:
            display.start()
            bar = display.add_task("sweep", total=len(todo), diverged=0, failed=0)
        for i, payload in stream:
            config = todo[i]
            if payload["ok"]:
                write_run(runs_dir, config, payload)
                done += 1
                diverged += bool(payload["summary"].get("diverged"))
            else:
                failures.append(RunFailure(run_name(config), config, payload["error"], payload["traceback"]))
                line = (
                    f"run {run_name(config)} ({config.method}, seed {config.seed}) failed: {payload['error']}"
                )
                if display is not None:
                    display.console.print(f"[red]{line}[/]", highlight=False, soft_wrap=True)
            if display is not None:
                display.update(bar, advance=1, diverged=diverged, failed=len(failures))
    finally:
        if display is not None:
            display.stop()
        stream.close()
        summary_path = write_summary(out_dir)
        _write_failures(out_dir, failures)
    return SweepOutcome(
        total=len(unique),
        done=done,
        skipped=skipped,
        diverged=diverged,
        failed=len(failures),
        summary_path=summary_path,
        out_dir=out_dir,
        wall_seconds=time.perf_counter() - start,
        failures=failures,
    )


def _write_failures(out_dir: Path, failures):
    path = out_dir / FAILURES_FILE
    if not failures:
        path.unlink(missing_ok=True)
        return
    text = "\n".join(
        f"=== {f.name}\nconfig: {json.dumps(f.config.to_dict(), sort_keys=True)}\n{f.traceback}"
        for f in failures
    )
    results.atomic_write_bytes(path, text.encode())
