"""``ferl bench``: steps per second of the compiled engine, per method and task, on one core."""

from __future__ import annotations

import enum
import inspect
from functools import partial
from typing import Annotated

import typer
from rich.table import Table

from ferl import methods as methods_
from ferl import tasks
from ferl.cli.app import app, console, fail
from ferl.cli.options import Dtype, DtypeOpt, SeedOpt, either_of, names_in_words, parse_methods
from ferl.experiments.benchmark import FROZEN_LAKE, FROZEN_LAKE_EPISODES, benchmark_cases


def _timed_tasks():
    """The tasks of the table that have a compiled learning loop."""
    return [t for t in tasks.TASKS.values() if t.loop]


#: The --task choices: the tasks of the table, the Python loop on FrozenLake, and all of the table's.
BenchTask = enum.StrEnum(
    "BenchTask", {name: name for name in [*(t.name for t in _timed_tasks()), FROZEN_LAKE, "all"]}
)


def _varied_options():
    """``(task, option)`` of the int options with choices of the table's tasks: ``ferl bench`` takes several
    values of each (``--goals 1 --goals 2``)."""
    return [(t, o) for t in _timed_tasks() for o in t.cli_options if o.choices and o.type is int]


def _options():
    """``(name, annotation, default)`` of the options of ``ferl bench``."""
    episodes_default = ", ".join(
        [
            *(f"{benchmark_cases(t.name)[0][1]} {t.title}" for t in _timed_tasks()),
            f"{FROZEN_LAKE_EPISODES} {FROZEN_LAKE}",
        ]
    )
    cases = "; ".join(label for t in _timed_tasks() for label, _, _ in benchmark_cases(t.name))
    task_help = (
        f"Which task to time ('all': {cases}; '{FROZEN_LAKE}': the Python loop on a user's environment, "
        "FrozenLake-v1 with one-hot observations)."
    )
    options = [
        ("task", Annotated[BenchTask, typer.Option(help=task_help)], BenchTask("all")),
        (
            "episodes",
            Annotated[
                int | None, typer.Option(min=1, help="Episodes per method.", show_default=episodes_default)
            ],
            None,
        ),
    ]
    for task, option in _varied_options():
        used = [
            str(kw[option.env_kwarg]) for _, _, kw in benchmark_cases(task.name) if option.env_kwarg in kw
        ]
        names = [f"--{option.flag}", *([f"-{option.short}"] if option.short else [])]
        given = typer.Option(
            *names,
            help=f"{option.help.rstrip('.')}, of {task.title}: the values to time (repeat the option).",
            show_default=names_in_words(used),
        )
        options.append((option.flag.replace("-", "_"), Annotated[list[int] | None, given], None))
    methods = typer.Option(
        help=f"Comma list of methods to time (of {', '.join(methods_.METHODS)}).",
        show_default=", ".join(methods_.PAPER_METHODS) + ", the paper's",
    )
    return [
        *options,
        ("dtype", DtypeOpt, Dtype.float64),
        ("seed", SeedOpt, 0),
        ("methods", Annotated[str | None, methods], None),
    ]


def bench(**given):
    """Environment steps per second of the compiled engine, per method and task, on one core.

    The full suite (against a plain NumPy implementation, on all cores, compile times, memory) is
    `python benchmarks/bench.py`.
    """
    from ferl.experiments.benchmark import benchmark_task

    task, episodes, seed, dtype = (given[k] for k in ("task", "episodes", "seed", "dtype"))
    method_list = tuple(parse_methods(given["methods"]) or methods_.PAPER_METHODS)
    if task == FROZEN_LAKE:
        _bench_frozen_lake(episodes or FROZEN_LAKE_EPISODES, seed, method_list)
        return
    values = {}  # {task: {flag: [value, ...]}} of the options given
    for spec, option in _varied_options():
        chosen = given[option.flag.replace("-", "_")] or []
        for value in chosen:
            if value not in option.choices:
                fail(f"--{option.flag} must be {either_of(option.choices)}, got {value}")
        if chosen:
            values.setdefault(spec.name, {})[option.flag] = chosen
    cases = []
    for spec in _timed_tasks():
        if task in (spec.name, "all"):
            for label, default_episodes, env_kwargs in benchmark_cases(spec.name, values.get(spec.name)):
                run = partial(benchmark_task, spec.name, episodes or default_episodes, seed, method_list)
                cases.append((label, partial(run, dtype=dtype.value, env_kwargs=env_kwargs)))
    table = Table(title=f"learning steps per second, one core, {dtype.value}")
    for col in ("task", "method", "steps", "seconds", "steps/s", "us/step"):
        table.add_column(col, justify="right")
    for label, measure in cases:
        try:
            rows = measure()
        except ValueError as exc:
            fail(str(exc))
        for r in rows:
            table.add_row(
                label,
                r["method"],
                f"{r['steps']:,}",
                f"{r['seconds']:.2f}",
                f"{r['steps_per_second']:,.0f}",
                f"{r['us_per_step']:.2f}",
            )
    console.print(table)


def _bench_frozen_lake(episodes, seed, method_list):
    """``ferl bench --task frozenlake``: the Python loop of ``SarsaLambda.learn`` on a user's environment."""
    from ferl.experiments.benchmark import benchmark_frozen_lake

    table = Table(title="SarsaLambda.learn on FrozenLake-v1, one-hot observations (Python loop), one core")
    columns = (  # env alone: random actions, no learner
        "method",
        "steps",
        "steps/s",
        "env us/step",
        "ferl us/step",
        "ferl steps/s",
        "env alone steps/s",
    )
    for col in columns:
        table.add_column(col, justify="right")
    for method in method_list:
        r = benchmark_frozen_lake(method, episodes, seed)
        env_us = 1e6 * r["env_seconds"] / r["steps"]
        table.add_row(
            method, f"{r['steps']:,}", f"{r['steps_per_second']:,.0f}", f"{env_us:.2f}",
            f"{r['agent_us_per_step']:.2f}", f"{r['agent_steps_per_second']:,.0f}",
            f"{r['env_alone_steps_per_second']:,.0f}",
        )  # fmt: skip
    console.print(table)


bench.__signature__ = inspect.Signature(
    [inspect.Parameter(n, inspect.Parameter.KEYWORD_ONLY, annotation=a, default=d) for n, a, d in _options()]
)
app.command()(bench)
