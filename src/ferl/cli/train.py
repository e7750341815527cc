"""``ferl train TASK``: one learning run of a task of the table of tasks (``ferl.tasks.TASKS``), its
progress and its summary.

Every task of the table gets its command, built by :func:`train_command` from the learning options that all
tasks share, with the task's defaults (episodes, gamma, tauk), and the task's own environment options
(``Task.cli_options``).
"""

from __future__ import annotations

import enum
import inspect
from functools import partial
from pathlib import Path
from typing import Annotated

import numpy as np
import typer
from rich.markup import escape
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn
from rich.table import Table

from ferl import methods as methods_
from ferl import tasks
from ferl.approximators.base import PAPER_WEIGHT_INIT_STD
from ferl.cli.app import console, exit_interrupted, fail, say, train_app
from ferl.cli.options import (
    AlphaOpt,
    BiasOpt,
    Dtype,
    DtypeOpt,
    HiddenOpt,
    LamOpt,
    Method,
    MethodOpt,
    OutOpt,
    OverwriteOpt,
    ProgressOpt,
    ResumeOpt,
    ScaleAlphaOpt,
    ScaleOpt,
    SeedOpt,
    Tau0Opt,
    TracesOpt,
    TraceType,
    WeightInitOpt,
    either_of,
    method_list,
    per_method,
    scale_value,
)  # fmt: skip
from ferl.experiments.interrupts import raise_on_sigterm

COMPILING = "compiling the learning loop (once, ~20 s)..."


def _say_compiling():
    console.print(COMPILING, highlight=False)


def _say_evaluating(bar):
    bar.stop()  # the bar's last line stays; the evaluation has no progress of its own
    console.print("learning done; evaluating the learned policy ...", highlight=False)


def _run_and_report(config, out, progress, overwrite=False, resume=False):
    from ferl.data.mnist import MnistError
    from ferl.experiments import results
    from ferl.experiments.train import check_out_dir, train

    out = out or Path("runs") / f"{config.task}-{config.method}-seed{config.seed}"
    if resume and not overwrite and results.is_finished(out):
        say(f"{out} holds a finished run already; nothing to resume (--overwrite to run it again)")
        raise typer.Exit()
    try:
        check_out_dir(out, overwrite=overwrite, resume=resume)
    except (ValueError, OSError) as exc:
        fail(exc)
    bar = Progress(
        TextColumn("[bold]{task.description}"),
        BarColumn(bar_width=20),
        MofNCompleteColumn(),
        TextColumn(
            "reward {task.fields[reward]:+.3f} steps {task.fields[steps]:.1f} tau {task.fields[tau]:.4f}"
        ),
        TimeRemainingColumn(),
        console=console,
        disable=not progress,
    )

    with bar:
        task_id = bar.add_task(
            escape(f"{config.method} {config.task}"),
            total=config.episodes,
            reward=0.0,
            steps=0.0,
            tau=config.tau0,
        )

        def on_progress(records):
            if not len(records["reward"]):  # diverged in the first episode: nothing to show
                return
            recent = slice(max(0, len(records["reward"]) - 100), None)
            bar.update(
                task_id,
                completed=len(records["reward"]),
                reward=float(np.mean(records["reward"][recent])),
                steps=float(np.mean(records["steps"][recent])),
                tau=float(records["tau"][-1]),
            )

        try:
            with raise_on_sigterm():
                result = train(
                    config,
                    out,
                    on_progress=on_progress,
                    on_compile=_say_compiling,
                    on_evaluate=partial(_say_evaluating, bar) if progress else None,
                    overwrite=overwrite,
                    resume=resume,
                )
        except KeyboardInterrupt as exc:
            kept = (
                f"the run into {out} did not finish (no run.json); its last checkpoint (at most 30 s of "
                "learning old) is kept: add --resume to the same command to go on from it"
            )
            exit_interrupted(exc, kept)
        except MemoryError:
            fail(f"not enough memory for this run ({config.hidden} hidden nodes, {config.dtype})")
        except (ValueError, MnistError, OSError) as exc:
            fail(exc)
    _print_summary(result.summary, out)
    return result


def _print_summary(summary, out):
    from ferl.analysis.evaluate import summary_rows

    table = Table(title="run summary", show_header=False)
    for key, value in summary_rows(summary, out):
        table.add_row(escape(key), escape(value))
    console.print(table)


def _resolve_and_train(task, method, settings, env_kwargs, out, progress, overwrite, resume):
    from ferl.experiments.config import resolve_config

    settings = dict(settings, scale=scale_value(settings["scale"]), dtype=settings["dtype"].value)
    try:
        config = resolve_config(task, method.value, env_kwargs=env_kwargs, **settings)
    except ValueError as exc:
        fail(exc)
    _run_and_report(config, out, progress, overwrite, resume)


# --- the commands, one per task ---------------------------------------------------------------------


def _option(name, annotation, default):
    return inspect.Parameter(name, inspect.Parameter.KEYWORD_ONLY, annotation=annotation, default=default)


def _learning_options(task):
    """The options of every ``ferl train TASK``, with ``task``'s defaults: ``(name, annotation, default)``."""
    tauk = per_method({name: task.default_tauk(name) for name in methods_.METHODS})
    tauk_help = typer.Option(help="Temperature discount rate tauk (eq. 14).", show_default=tauk)
    gamma_help = typer.Option(help="Discount factor gamma.", show_default=f"Table 1: {task.gamma:g}")
    return [
        ("method", MethodOpt, Method(next(iter(methods_.METHODS)))),
        ("tau0", Tau0Opt, None),
        ("tauk", Annotated[float | None, tauk_help], None),
        ("episodes", Annotated[int, typer.Option(help="Learning episodes.")], task.default_episodes),
        ("seed", SeedOpt, 0),
        ("out", OutOpt, None),
        ("alpha", AlphaOpt, None),
        ("gamma", Annotated[float | None, gamma_help], None),
        ("lam", LamOpt, None),
        ("hidden", HiddenOpt, None),
        ("scale", ScaleOpt, None),
        ("scale_alpha", ScaleAlphaOpt, None),
        ("dtype", DtypeOpt, Dtype.float64),
        ("bias_init_std", BiasOpt, 0.0),
        ("weight_init_std", WeightInitOpt, PAPER_WEIGHT_INIT_STD),
        ("traces", TracesOpt, TraceType.accumulating),
    ]


#: The options of every ``ferl train TASK`` after the task's own: how the run is shown and kept.
RUN_OPTIONS = (
    ("progress", ProgressOpt, True),
    ("overwrite", OverwriteOpt, False),
    ("resume", ResumeOpt, False),
)


def _task_option(option):
    """``(name, annotation, default)`` of a task's environment option (a ``ferl.tasks.TaskOption``): a string
    option with choices is a choice of them; an int option with choices is checked by :func:`_env_kwargs`."""
    names = [f"--{option.flag}", *([f"-{option.short}"] if option.short else [])]
    given = {"show_default": option.show_default} if option.show_default is not None else {}
    kind = option.type if option.default is not None else option.type | None
    default = option.default
    if option.choices and option.type is str:
        kind = enum.StrEnum(option.flag.title().replace("-", ""), {c: c for c in option.choices})
        default = None if default is None else kind(default)
    annotation = Annotated[kind, typer.Option(*names, help=option.help, **given)]
    return option.flag.replace("-", "_"), annotation, default


def _env_kwargs(task, given):
    """The environment options (``gym.make`` keywords) of ``task`` from the command's ``given`` options,
    which loses them; an option not given and without a default is left to the environment."""
    env_kwargs = {}
    for option in task.cli_options:
        value = given.pop(option.flag.replace("-", "_"))
        if isinstance(value, enum.Enum | Path):  # a choice, or a path: what run.json records
            value = value.value if isinstance(value, enum.Enum) else str(value)
        if option.choices and (isinstance(value, bool) or value not in option.choices):
            fail(f"--{option.flag} must be {either_of(option.choices)}, got {value}")
        if value is not None:
            env_kwargs[option.env_kwarg] = value
    return env_kwargs


def train_help(task):
    """A ``ferl train TASK`` command's help: the task's summary and the methods of ferl.methods."""
    sentence = task.summary
    if not sentence.endswith("."):
        sentence += f"{' and' if ' with ' in sentence else ' with'} the paper's settings of METHOD."
    return f"{sentence}\n\nMethods: {method_list()}."


def train_command(task):
    """The function of ``ferl train TASK`` for ``task`` (a ``ferl.tasks.Task``), its signature the options
    (typer reads them from it)."""
    options = [*_learning_options(task), *map(_task_option, task.cli_options), *RUN_OPTIONS]
    names = [name for name, _, _ in options]
    if len(set(names)) != len(names):
        raise ValueError(f"task {task.name!r}: an environment option has the name of a learning option")

    def command(**given):
        env_kwargs = _env_kwargs(task, given)
        method, out = given.pop("method"), given.pop("out")
        run = [given.pop(name) for name, _, _ in RUN_OPTIONS]
        settings = dict(given, traces=given["traces"].value)
        _resolve_and_train(task.name, method, settings, env_kwargs, out, *run)

    command.__name__ = command.__qualname__ = f"train_{task.name.replace('-', '_')}"
    command.__doc__ = train_help(task).split("\n\n")[0]
    command.__signature__ = inspect.Signature([_option(*o) for o in options])
    return command


for _task in tasks.TASKS.values():
    train_app.command(_task.name, help=train_help(_task))(train_command(_task))
