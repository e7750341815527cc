"""``ferl report``: the report (figures, tables) of a sweep directory; ``ferl reproduce`` writes it too."""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import Annotated

import typer

from ferl.cli.app import app, err_console, fail, say


def write_report(out, notes=None):
    """Call ferl.analysis.report.write_report(out); a clear message if that module is not installed."""
    from ferl.experiments.sweep import scan_runs, write_summary

    finished, unfinished = scan_runs(out)
    for _, reason in unfinished:
        warnings.warn(f"left out of the report: {reason}", stacklevel=1)
    if not finished:
        fail(f"{out}: no finished runs here (no {out}/runs/<run>/run.json); run a sweep into it first")
    try:
        write_summary(out)  # the report reads a summary that agrees with the run directories
    except OSError as exc:
        fail(exc)
    try:
        from ferl.analysis.report import write_report
    except ModuleNotFoundError as exc:
        if exc.name != "ferl.analysis.report":
            raise
        err_console.print(
            "[yellow]report skipped:[/] ferl.analysis.report is not available in this installation; "
            f"the results are in {out} (summary.parquet, runs/)",
            highlight=False,
            soft_wrap=True,
        )
        return None
    try:
        written = write_report(out, notes=notes) if notes is not None else write_report(out)
    except (ValueError, OSError) as exc:
        fail(f"report: {exc}")
    if isinstance(written, dict):
        say("report written:")
        for name, path in written.items():
            say(f"  {name}: {path}")
    else:
        say(f"report written: {written if written is not None else out}")
    return written


@app.command()
def report(
    directory: Annotated[Path, typer.Argument(help="A sweep directory (with runs/).")],
    notes: Annotated[
        Path | None,
        typer.Option(
            help="A Markdown file of notes (machine, commit, duration) shown after the report's overview.",
            show_default="none",
        ),
    ] = None,
):
    """Write the report (figures, tables) of a finished or partial sweep directory."""
    write_report(directory, notes)
