"""``ferl bench``: steps per second of the compiled engine, per method and task, on one core."""

from __future__ import annotations

import enum
from functools import partial
from typing import Annotated

import typer
from rich.table import Table

from ferl import methods as methods_
from ferl.cli.app import app, console, fail
from ferl.cli.options import Dtype, DtypeOpt, SeedOpt, parse_methods


class BenchTask(enum.StrEnum):
    gridworld = "gridworld"
    robot = "robot"
    frozenlake = "frozenlake"
    all = "all"


@app.command()
def bench(
    task: Annotated[
        BenchTask,
        typer.Option(
            help="Which task to time ('all': digit floor, robot 1 and 4 goals; 'frozenlake': the Python loop "
            "on a user's environment, FrozenLake-v1 with one-hot observations)."
        ),
    ] = (BenchTask.all),
    episodes: Annotated[
        int | None,
        typer.Option(
            min=1, help="Episodes per method.", show_default="3000 digit floor, 20 robot, 3000 frozenlake"
        ),
    ] = None,
    goals: Annotated[
        list[int] | None,
        typer.Option("--goals", "-g", help="Robot goal counts (repeat the option).", show_default="1 and 4"),
    ] = None,
    dtype: DtypeOpt = Dtype.float64,
    seed: SeedOpt = 0,
    methods: Annotated[
        str | None,
        typer.Option(
            help=f"Comma list of methods to time (of {', '.join(methods_.METHODS)}).",
            show_default=", ".join(methods_.PAPER_METHODS) + ", the paper's",
        ),
    ] = None,
):
    """Environment steps per second of the compiled engine, per method and task, on one core.

    The full suite (against a plain NumPy implementation, on all cores, compile times, memory) is
    `python benchmarks/bench.py`.
    """
    from ferl.experiments.benchmark import benchmark_gridworld, benchmark_robot

    method_list = tuple(parse_methods(methods) or methods_.PAPER_METHODS)
    if task is BenchTask.frozenlake:
        _bench_frozen_lake(episodes or 3000, seed, method_list)
        return
    cases = []
    if task in (BenchTask.gridworld, BenchTask.all):
        cases.append(
            (
                "digit floor",
                partial(benchmark_gridworld, episodes or 3000, seed, method_list, dtype=dtype.value),
            )
        )
    if task in (BenchTask.robot, BenchTask.all):
        for g in goals or [1, 4]:
            if g not in (1, 2, 3, 4):
                fail(f"--goals must be 1, 2, 3 or 4, got {g}")
            cases.append(
                (
                    f"robot, {g} goal{'s' * (g > 1)}",
                    partial(benchmark_robot, episodes or 20, seed, method_list, dtype=dtype.value, n_goals=g),
                )
            )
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
