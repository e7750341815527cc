"""``ferl train TASK``: one learning run of a task of the table of tasks, its progress and its summary."""

from __future__ import annotations

import enum
from functools import partial
from pathlib import Path
from typing import Annotated

import numpy as np
import typer
from rich.markup import escape
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn
from rich.table import Table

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
    method_list,
    per_method,
    scale_value,
)  # fmt: skip
from ferl.experiments.config import GRIDWORLD_DEFAULT_TAUK, ROBOT_TAUK
from ferl.experiments.interrupts import raise_on_sigterm


def _train_help(docstring):
    """A ``ferl train`` command's help: its docstring, then the methods of ferl.methods with their summary."""
    return f"{docstring}\n\nMethods: {method_list()}."


def _tauk_opt(default):
    return typer.Option(help="Temperature discount rate tauk (eq. 14).", show_default=default)


def _gamma_opt(task):
    return typer.Option(help="Discount factor gamma.", show_default=f"Table 1: {tasks.task(task).gamma:g}")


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
    table = Table(title="run summary", show_header=False)
    rows = [
        ("method", summary["config"]["method"]),
        ("episodes", f"{summary['episodes_done']}"),
        ("total steps", f"{summary['total_steps']}"),
        ("mean reward (last 100 episodes)", f"{summary['final_mean_reward']:.4f}"),
        ("mean steps (last 100 episodes)", f"{summary['final_mean_steps']:.2f}"),
    ]
    if "greedy_optimal_fraction" in summary:
        rows.append(("success (greedy optimal for all 160 images)", str(summary["success"])))
        rows.append(("greedy optimal fraction", f"{summary['greedy_optimal_fraction']:.3f}"))
    if "failed_pairs" in summary:
        failed = ", ".join(summary["failed_pairs"]) or "none"
        rows.append(("success (every start area and goal learned)", str(summary["success"])))
        rows.append(("unlearned start->goal pairs", failed))
        rows.append(("final policy solves, from area centres", f"{summary['policy_success_fraction']:.2f}"))
    if "final_scale" in summary:
        rows.append(
            ("learned Z at the end", f"{summary['final_scale']:.4g} (from {summary['config']['scale']:g})")
        )
    if summary["diverged"]:
        rows.append(("DIVERGED in episode", str(summary["diverged_episode"])))
    wall = summary["wall_seconds"]
    rows.append(("learning time", f"{wall:.2f} s ({summary['total_steps'] / max(wall, 1e-9):,.0f} steps/s)"))
    if "kernel_load_seconds" in summary:
        load = summary["kernel_load_seconds"]
        rows.append(
            ("compiled kernels loaded in", f"{load:.2f} s (before learning; compiled once, then cached)")
        )
    rows.append(("data", summary["data_source"]))
    rows.append(("results", str(out)))
    for key, value in rows:
        table.add_row(escape(key), escape(value))
    console.print(table)


@train_app.command(
    "gridworld",
    help=_train_help("The digit floor gridworld (section 2.4) with the Table 1 settings of METHOD."),
)
def train_gridworld(
    method: MethodOpt = Method.scaled_ferl,
    tau0: Tau0Opt = None,
    tauk: Annotated[float | None, _tauk_opt(f"{GRIDWORLD_DEFAULT_TAUK:g}")] = None,
    episodes: Annotated[int, typer.Option(help="Learning episodes.")] = 10_000,
    seed: SeedOpt = 0,
    out: OutOpt = None,
    alpha: AlphaOpt = None,
    gamma: Annotated[float | None, _gamma_opt("gridworld")] = None,
    lam: LamOpt = None,
    hidden: HiddenOpt = None,
    scale: ScaleOpt = None,
    scale_alpha: ScaleAlphaOpt = None,
    dtype: DtypeOpt = Dtype.float64,
    bias_init_std: BiasOpt = 0.0,
    weight_init_std: WeightInitOpt = PAPER_WEIGHT_INIT_STD,
    traces: TracesOpt = TraceType.accumulating,
    images_per_state: Annotated[int, typer.Option(help="Images per digit, as in the paper.")] = 20,
    mnist: Annotated[
        Path | None,
        typer.Option(
            help="MNIST IDX directory/file or mnist.npz.",
            show_default="$FERL_MNIST, else the first 1000 MNIST training images shipped with ferl",
        ),
    ] = None,
    progress: ProgressOpt = True,
    overwrite: OverwriteOpt = False,
    resume: ResumeOpt = False,
):
    """The digit floor gridworld (section 2.4) with the Table 1 settings of METHOD."""
    env_kwargs = {"images_per_state": images_per_state}
    if mnist is not None:
        env_kwargs["mnist_path"] = str(mnist)
    settings = dict(episodes=episodes, seed=seed, tau0=tau0, tauk=tauk, alpha=alpha, gamma=gamma, lam=lam)
    settings.update(
        hidden=hidden, scale=scale, scale_alpha=scale_alpha, dtype=dtype, bias_init_std=bias_init_std
    )
    settings.update(weight_init_std=weight_init_std, traces=traces.value)
    _resolve_and_train("gridworld", method, settings, env_kwargs, out, progress, overwrite, resume)


def _resolve_and_train(task, method, settings, env_kwargs, out, progress, overwrite, resume):
    from ferl.experiments.config import resolve_config

    settings = dict(settings, scale=scale_value(settings["scale"]), dtype=settings["dtype"].value)
    try:
        config = resolve_config(task, method.value, env_kwargs=env_kwargs, **settings)
    except ValueError as exc:
        fail(exc)
    _run_and_report(config, out, progress, overwrite, resume)


class CollisionRule(enum.StrEnum):
    slide = "slide"
    stay = "stay"


@train_app.command(
    "robot",
    help=_train_help(
        "The robot visual navigation task (section 2.5) with G goals and the paper's settings of METHOD."
    ),
)
def train_robot(
    goals: Annotated[int, typer.Option("--goals", "-g", help="Number of goal corners G (1-4).")] = 1,
    method: MethodOpt = Method.scaled_ferl,
    tau0: Tau0Opt = None,
    tauk: Annotated[float | None, _tauk_opt(per_method(ROBOT_TAUK))] = None,
    episodes: Annotated[int, typer.Option(help="Learning episodes.")] = 2_000,
    seed: SeedOpt = 0,
    out: OutOpt = None,
    alpha: AlphaOpt = None,
    gamma: Annotated[float | None, _gamma_opt("robot")] = None,
    lam: LamOpt = None,
    hidden: HiddenOpt = None,
    scale: ScaleOpt = None,
    scale_alpha: ScaleAlphaOpt = None,
    dtype: DtypeOpt = Dtype.float64,
    bias_init_std: BiasOpt = 0.0,
    weight_init_std: WeightInitOpt = PAPER_WEIGHT_INIT_STD,
    traces: TracesOpt = TraceType.accumulating,
    collision_rule: Annotated[
        CollisionRule, typer.Option(help="Slide along walls and blocks, or stay in place.")
    ] = CollisionRule.slide,
    progress: ProgressOpt = True,
    overwrite: OverwriteOpt = False,
    resume: ResumeOpt = False,
):
    """The robot visual navigation task (section 2.5) with G goals and the paper's settings of METHOD."""
    if isinstance(goals, bool) or goals not in (1, 2, 3, 4):
        fail(f"--goals must be 1, 2, 3 or 4, got {goals}")
    settings = dict(episodes=episodes, seed=seed, tau0=tau0, tauk=tauk, alpha=alpha, gamma=gamma, lam=lam)
    settings.update(
        hidden=hidden, scale=scale, scale_alpha=scale_alpha, dtype=dtype, bias_init_std=bias_init_std
    )
    settings.update(weight_init_std=weight_init_std, traces=traces.value)
    env_kwargs = {"n_goals": goals, "collision_rule": collision_rule.value}
    _resolve_and_train("robot", method, settings, env_kwargs, out, progress, overwrite, resume)
