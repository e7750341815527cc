"""The ``ferl`` app: its command groups, its consoles, and the one-line ends of a command (an error a user
caused, an interruption).

Every error a user can cause (a bad option value, a corrupt MNIST file, a run directory that cannot be
written) ends in one red line naming what was wrong and exit status 2, never a traceback (:func:`fail`).
Ctrl-C and SIGTERM (what ``kill`` and batch schedulers such as SLURM send) stop a run or a sweep the same
way, with one line saying what was kept, and exit status 130 or 143 (:func:`exit_interrupted`).
"""

from __future__ import annotations

import warnings
from typing import Annotated

import typer
from rich.console import Console
from rich.markup import escape

from ferl.experiments.interrupts import Terminated

app = typer.Typer(
    help="Scaled free-energy based reinforcement learning (Elfwing, Uchibe & Doya 2013).",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    add_completion=False,
)
train_app = typer.Typer(help="Run one learning run and save its results.", no_args_is_help=True)
app.add_typer(train_app, name="train")
reproduce_app = typer.Typer(
    help="Reproduce a study of the paper (a shipped sweep preset), then write its report.",
    no_args_is_help=True,
)
app.add_typer(reproduce_app, name="reproduce")
console = Console()
err_console = Console(stderr=True)


def _print_version(value: bool):
    if value:
        from ferl import __version__
        from ferl.compiled import package_stamp

        console.print(f"ferl {__version__} (source sha256 {package_stamp()[:12]})", highlight=False)
        raise typer.Exit()


@app.callback()
def _main(
    version: Annotated[
        bool,
        typer.Option(
            "--version", callback=_print_version, is_eager=True,
            help="Print the version and the source hash that run.json records, then exit.",
        ),
    ] = False,
):  # fmt: skip
    """Options of ``ferl`` itself; every command shows the library's warnings (a run left out of a summary,
    ...) as one yellow line each."""

    def show(message, category, filename, lineno, file=None, line=None):
        err_console.print(f"[yellow]warning:[/] {escape(str(message))}", highlight=False, soft_wrap=True)

    warnings.showwarning = show


def exit_interrupted(exc: KeyboardInterrupt, kept: str):
    """One line for a Ctrl-C or SIGTERM, naming what was ``kept``; exit status 128 + the signal number."""
    what, code = ("terminated", 143) if isinstance(exc, Terminated) else ("interrupted", 130)
    err_console.print(f"[bold red]{what}:[/] {escape(kept)}", highlight=False, soft_wrap=True)
    raise typer.Exit(code=code)


def fail(message):
    """One red line and exit status 2; the message is taken literally (paths, TOML keys and pip extras
    hold brackets that rich would read as markup)."""
    err_console.print(f"[bold red]error:[/] {escape(str(message))}", highlight=False, soft_wrap=True)
    raise typer.Exit(code=2)


def say(message, markup=""):
    """One line on the console, taken literally (after ``markup``, which rich reads)."""
    console.print(f"{markup}{escape(message)}", highlight=False, soft_wrap=True)
