"""``ferl sweep``: the runs of a sweep file or of a shipped preset, on a local process pool or on Ray,
resumed by running the same command again (``ferl reproduce TASK`` runs its presets the same way)."""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import Annotated

import typer
from rich.markup import escape
from rich.table import Table

from ferl.cli.app import app, console, err_console, exit_interrupted, fail, say
from ferl.cli.options import (
    AddressOpt,
    Backend,
    BackendOpt,
    JobsOpt,
    OnlyOpt,
    ProgressOpt,
    SweepOutOpt,
    YesOpt,
    parse_methods,
)  # fmt: skip
from ferl.experiments.interrupts import raise_on_sigterm


def _execute_sweep(configs, out, jobs, backend, address, progress):
    """Run a validated sweep with a progress display and a result table."""
    from ferl.experiments.backends import BackendUnavailable, default_jobs, import_ray
    from ferl.experiments.sweep import run_name, run_sweep, scan_runs

    if address is not None and backend is not Backend.ray:
        fail("--address applies to --backend ray only")
    if backend is Backend.ray:
        try:
            import_ray()
        except BackendUnavailable as exc:
            fail(exc)
    names = {run_name(c) for c in configs}
    done, unfinished = scan_runs(out)
    finished = {p.name for p, _ in done}
    for _, reason in unfinished:
        warnings.warn(f"not finished, to be redone: {reason}", stacklevel=1)
    todo = len(names - finished)
    workers = min(jobs or default_jobs(), max(todo, 1))
    where = (
        f"Ray at {address}"
        if address
        else "a local Ray"
        if backend is Backend.ray
        else f"{workers} process(es)"
    )
    say(f"{len(names)} runs into {out}: {len(names & finished)} finished already, {todo} to do on {where}")
    if finished - names:
        say(
            f"{len(finished - names)} other finished runs in {out} (other sweep settings) are in its "
            "summary table too",
            markup="[yellow]note:[/] ",
        )
    try:
        with raise_on_sigterm():
            outcome = run_sweep(
                configs,
                out,
                jobs=jobs,
                backend=backend.value,
                address=address,
                progress=progress,
                console=console,
            )
    except KeyboardInterrupt as exc:
        exit_interrupted(exc, "finished runs are kept; run the same command to resume")
    except (BackendUnavailable, ValueError, OSError) as exc:
        fail(exc)
    table = Table(title="sweep", show_header=False)
    rows = [
        ("runs", str(outcome.total)),
        ("done now", str(outcome.done)),
        ("finished before (skipped)", str(outcome.skipped)),
        ("diverged (of those done now)", str(outcome.diverged)),
        ("failed", str(outcome.failed)),
        ("wall time", f"{outcome.wall_seconds:.1f} s"),
        ("summary", str(outcome.summary_path)),
    ]
    for key, value in rows:
        table.add_row(key, value)
    console.print(table)
    for f in outcome.failures:
        err_console.print(
            f"[bold red]failed:[/] {escape(f.name)}: {escape(f.error)}", highlight=False, soft_wrap=True
        )
    if outcome.failures:
        log = escape(str(out / "failures.log"))
        err_console.print(
            f"[bold red]{outcome.failed} run(s) failed[/] (tracebacks in {log}); "
            "rerun the same command to retry them",
            highlight=False,
            soft_wrap=True,
        )
    return outcome


@app.command()
def sweep(
    config: Annotated[
        Path,
        typer.Argument(
            help="Sweep TOML file (format: ferl.experiments.sweep_spec), or the name of a shipped preset "
            "(ferl/presets: gridworld, gridworld-scale, robot-extended, ...).",
            metavar="SPEC",
        ),
    ],
    out: SweepOutOpt = None,
    jobs: JobsOpt = None,
    backend: BackendOpt = Backend.local,
    address: AddressOpt = None,
    progress: ProgressOpt = True,
    yes: YesOpt = False,
    runs: Annotated[
        int | None,
        typer.Option(min=1, help="Runs (seeds 0..N-1) per setting.", show_default="the file's"),
    ] = None,
    methods: Annotated[
        str | None,
        typer.Option(help="Comma list of the methods to run.", show_default="the file's"),
    ] = None,
    only: OnlyOpt = None,
):
    """Run every combination of a sweep file; finished runs are skipped, so rerun to resume."""
    method_list = parse_methods(methods)
    try:
        config = _sweep_file(config)
        configs = _sweep_configs(config, only, yes, runs=runs, methods=method_list)
    except ValueError as exc:
        fail(exc)
    outcome = _execute_sweep(configs, out or Path("results") / config.stem, jobs, backend, address, progress)
    if not outcome.ok:
        raise typer.Exit(code=1)


def _sweep_file(config: Path) -> Path:
    """``config`` itself, or the shipped preset it names (a bare name, no such file: ``gridworld-scale``)."""
    from ferl.experiments.sweep_spec import preset_path

    if config.exists() or config.suffix or len(config.parts) != 1:
        return config
    try:
        return preset_path(str(config))
    except ValueError as exc:
        raise ValueError(f"{config}: no such sweep file, and {exc}") from None


def _sweep_configs(path, only, yes, **overrides):
    """The run configurations of the sweep file ``path`` with ``overrides`` (runs, episodes, methods) and
    the ``--only`` selection; ``ValueError`` for a bad file or selection, and for more than CONFIRM_ABOVE
    runs (counted after the selection) without ``--yes``."""
    from ferl.experiments.sweep import expand_spec, parse_only, read_sweep_spec, select_runs

    spec = read_sweep_spec(path).with_overrides(**overrides)
    if not only:  # counted before expanding: a mistyped grid of millions is refused at once
        _confirm_size(spec.n_runs, spec.source, yes)
        return expand_spec(spec)
    configs = select_runs(expand_spec(spec), parse_only(only), str(path))
    _confirm_size(len(configs), spec.source, yes)
    return configs


def _confirm_size(n_runs, source, yes):
    """Refuse a sweep of more than CONFIRM_ABOVE runs unless ``--yes`` was given."""
    from ferl.experiments.sweep_spec import CONFIRM_ABOVE

    if n_runs > CONFIRM_ABOVE and not yes:
        raise ValueError(
            f"{source}: {n_runs:,} runs, more than {CONFIRM_ABOVE:,}; pass --yes to run them all"
        )
