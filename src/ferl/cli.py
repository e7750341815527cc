"""The ``ferl`` command line: train one run, benchmark the engine.

Every error a user can cause (a bad option value, a corrupt MNIST file, a run directory that cannot be
written) ends in one red line naming what was wrong and exit status 2, never a traceback. Ctrl-C and
SIGTERM (what ``kill`` and batch schedulers such as SLURM send) stop a run or a sweep the same way, with
one line saying what was kept, and exit status 130 or 143.
"""

from __future__ import annotations

import enum
import warnings
from functools import partial
from pathlib import Path
from typing import Annotated

import numpy as np
import typer
from rich.console import Console
from rich.markup import escape
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn
from rich.table import Table

from ferl import methods as methods_
from ferl import tasks
from ferl.approximators.base import PAPER_WEIGHT_INIT_STD
from ferl.approximators.rbm import DEFAULT_SCALE_ALPHA, SCALE_RULES
from ferl.experiments.config import DEFAULT_TAU0, GRIDWORLD_DEFAULT_TAUK, HIDDEN, LAMBDA, ROBOT_TAUK
from ferl.experiments.interrupts import Terminated, raise_on_sigterm

app = typer.Typer(
    help="Scaled free-energy based reinforcement learning (Elfwing, Uchibe & Doya 2013).",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    add_completion=False,
)
train_app = typer.Typer(help="Run one learning run and save its results.", no_args_is_help=True)
app.add_typer(train_app, name="train")
console = Console()
err_console = Console(stderr=True)


#: The --method choices: every method of the table of methods (ferl.methods), in its order.
Method = enum.StrEnum("Method", {name.replace("-", "_"): name for name in methods_.METHODS})


class Dtype(enum.StrEnum):
    float64 = "float64"
    float32 = "float32"


class TraceType(enum.StrEnum):
    accumulating = "accumulating"
    replacing = "replacing"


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


# Help texts: every option shows its default as "[default: X]" (typer's own line, which rich markup cannot
# eat); a default that the paper's settings decide, or that depends on other options, is shown in words as
# show_default (typer writes it in parentheses). No square brackets in help texts: rich reads them as markup.
def _method_list():
    """'scaled-ferl: negative free energy / sqrt(N_s) ...; ferl: ...' from the table of methods."""
    return "; ".join(f"{name}: {m.summary}" for name, m in methods_.METHODS.items())


def _names(names):
    """'a', 'a and b', 'a, b and c'."""
    return names[0] if len(names) == 1 else ", ".join(names[:-1]) + " and " + names[-1]


def _per_method(values):
    """'0.01 scaled-ferl, 0.002 ferl, ...' from a dict by method name, equal values grouped:
    '0.01 scaled-ferl and scaled-eerl, 0.002 the others'."""
    by_value = {}
    for name, value in values.items():
        by_value.setdefault(value, []).append(name)
    if len(by_value) == 1:
        return f"{next(iter(by_value)):g} for all"
    (common, _), *_ = sorted(by_value.items(), key=lambda kv: -len(kv[1]))
    parts = [f"{v:g} {_names(names)}" for v, names in by_value.items() if v != common]
    return ", ".join([*parts, f"{common:g} the others"])


def _scale_defaults():
    """'sqrt_inputs scaled-ferl and scaled-eerl, 1 ferl and eerl, none for the networks (nnrl...)'."""
    by_rule = {}
    for name, m in methods_.METHODS.items():
        rule = "none" if m.default_scale is None else f"{m.default_scale:g}" if isinstance(
            m.default_scale, float) else m.default_scale  # fmt: skip
        by_rule.setdefault(rule, []).append(name)
    return ", ".join(f"{rule} {_names(names)}" for rule, names in by_rule.items())


def _alpha_defaults():
    scaled = [name for name, m in methods_.METHODS.items() if m.scaled_alpha]
    return f"Table 1: 0.01*Z {_names(scaled)}, 0.001 the others"


MethodOpt = Annotated[
    Method,
    typer.Option("--method", "-m", help="Learning method (ferl.methods; the methods are listed above)."),
]


def _train_help(docstring):
    """A ``ferl train`` command's help: its docstring, then the methods of ferl.methods with their summary."""
    return f"{docstring}\n\nMethods: {_method_list()}."


Tau0Opt = Annotated[
    float | None,
    typer.Option(help="Initial softmax temperature tau0 (eq. 14).", show_default=f"{DEFAULT_TAU0:g}"),
]
SeedOpt = Annotated[
    int, typer.Option(min=0, help="Run seed (environment, initialisation and policy streams).")
]
OutOpt = Annotated[
    Path | None,
    typer.Option(
        "--out", "-o", help="Directory for the run's files.", show_default="runs/TASK-METHOD-seedSEED"
    ),
]
AlphaOpt = Annotated[float | None, typer.Option(help="Learning rate alpha.", show_default=_alpha_defaults())]
LamOpt = Annotated[float | None, typer.Option(help="Trace-decay rate lambda.", show_default=f"{LAMBDA:g}")]
HiddenOpt = Annotated[int | None, typer.Option(help="Hidden nodes K.", show_default=str(HIDDEN))]
ScaleOpt = Annotated[
    str | None,
    typer.Option(
        help="Scale Z of Q = -F/Z (or -<E>/Z): a number, or sqrt_inputs (sqrt(N_s)), hidden_aware "
        "(sqrt(N_s)*K/20) or learnable (Z learned from sqrt(N_s), step size --scale-alpha).",
        show_default=_scale_defaults(),
    ),
]
ScaleAlphaOpt = Annotated[
    float | None,
    typer.Option(
        min=0.0,
        help="Step size of a learned Z; with a number as --scale, > 0 learns Z from that number.",
        show_default=f"{DEFAULT_SCALE_ALPHA:g} with --scale learnable, else 0: Z fixed",
    ),
]
DtypeOpt = Annotated[Dtype, typer.Option(help="Floating-point type of the weights.")]
BiasOpt = Annotated[float, typer.Option(help="Std of the initial RBM biases (the paper is silent).")]
WeightInitOpt = Annotated[
    float,
    typer.Option(
        help="Std of the initial input weights W; 0.001 reads the paper's 'variance 0.001' as the std.",
        show_default="sqrt(0.001) = 0.0316, the paper's 0.001 read as a variance",
    ),
]
TracesOpt = Annotated[
    TraceType,
    typer.Option(help="Eligibility traces: the paper's accumulating, or replacing (Singh & Sutton 1996)."),
]
ProgressOpt = Annotated[bool, typer.Option("--progress/--no-progress", help="Show a progress bar.")]
OverwriteOpt = Annotated[
    bool, typer.Option("--overwrite", help="Replace a finished (or checkpointed) run in the --out directory.")
]
ResumeOpt = Annotated[
    bool,
    typer.Option(
        "--resume",
        help="Go on from the checkpoint of an interrupted run in --out (same options as the first time).",
    ),
]


def _tauk_opt(default):
    return typer.Option(help="Temperature discount rate tauk (eq. 14).", show_default=default)


def _gamma_opt(task):
    return typer.Option(help="Discount factor gamma.", show_default=f"Table 1: {tasks.task(task).gamma:g}")


def _scale_value(scale):
    if scale is None or scale in SCALE_RULES:
        return scale
    try:
        value = float(scale)
    except ValueError:
        value = None
    if value is None or not value > 0 or value == float("inf"):
        fail(f"--scale must be a positive number or one of {', '.join(SCALE_RULES)}, got {scale!r}")
    return value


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
        _say(f"{out} holds a finished run already; nothing to resume (--overwrite to run it again)")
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

    settings = dict(settings, scale=_scale_value(settings["scale"]), dtype=settings["dtype"].value)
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
    tauk: Annotated[float | None, _tauk_opt(_per_method(ROBOT_TAUK))] = None,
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

    method_list = tuple(_parse_methods(methods) or methods_.PAPER_METHODS)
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


# --- sweeps: ferl sweep, ferl reproduce, ferl report ------------------------------------------------

reproduce_app = typer.Typer(
    help="Reproduce a study of the paper (a shipped sweep preset), then write its report.",
    no_args_is_help=True,
)
app.add_typer(reproduce_app, name="reproduce")


class Backend(enum.StrEnum):
    local = "local"
    ray = "ray"


JobsOpt = Annotated[
    int | None,
    typer.Option(
        "--jobs", "-j", min=1, help="Parallel runs; 1 runs in this process.", show_default="all cores"
    ),
]
BackendOpt = Annotated[
    Backend,
    typer.Option(
        help="Where runs execute: a local process pool, or Ray tasks (needs the ray extra of ferl)."
    ),
]
AddressOpt = Annotated[
    str | None,
    typer.Option(help="Ray cluster address ('auto', 'ray://host:10001').", show_default="a local Ray"),
]
YesOpt = Annotated[
    bool, typer.Option("--yes", help="Run a sweep of more than 10,000 runs without refusing it.")
]
OnlyOpt = Annotated[
    list[str] | None,
    typer.Option(
        metavar="KEY=V[,V]",
        help="Only the runs whose recorded KEY (hidden, tau0, scale, n_goals, ...) is one of these "
        "values (repeat for more keys). With --runs and --methods: a part of a study first, into the "
        "same directory; the whole study later skips the runs it finished.",
        show_default="every run",
    ),
]
SweepOutOpt = Annotated[
    Path | None,
    typer.Option("--out", "-o", help="Sweep directory.", show_default="results/NAME of the sweep or preset"),
]


def _say(message, markup=""):
    console.print(f"{markup}{escape(message)}", highlight=False, soft_wrap=True)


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
    _say(f"{len(names)} runs into {out}: {len(names & finished)} finished already, {todo} to do on {where}")
    if finished - names:
        _say(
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


def _write_report(out, notes=None):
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
        _say("report written:")
        for name, path in written.items():
            _say(f"  {name}: {path}")
    else:
        _say(f"report written: {written if written is not None else out}")
    return written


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
    method_list = _parse_methods(methods)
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


def _parse_methods(methods):
    """The methods of a ``--methods a,b`` list (each of ferl.methods, repeats dropped); None for None."""
    if methods is None:
        return None
    names = tuple(methods_.METHODS)
    method_list = [m.strip() for m in methods.split(",") if m.strip()]
    bad = [m for m in method_list if m not in names]
    if bad or not method_list:
        fail(f"--methods: unknown method {bad[0] if bad else methods!r} (choose from {', '.join(names)})")
    return list(dict.fromkeys(method_list))


def _reproduce(preset, quick, runs, episodes, methods, out, jobs, backend, address, progress, yes=False,
               extended=False, only=None):  # fmt: skip
    from ferl.experiments.sweep import preset_path

    if quick and extended:
        fail("give --quick or --extended, not both (the extended study has no quick form)")
    name = f"{preset}-quick" if quick else f"{preset}-extended" if extended else preset
    method_list = _parse_methods(methods)
    try:
        configs = _sweep_configs(
            preset_path(name), only, yes, runs=runs, episodes=episodes, methods=method_list
        )
    except ValueError as exc:
        fail(exc)
    out = out or Path("results") / name
    outcome = _execute_sweep(configs, out, jobs, backend, address, progress)
    if outcome.done or outcome.skipped:
        _write_report(out)
    if not outcome.ok:
        raise typer.Exit(code=1)


MethodsOpt = Annotated[
    str | None,
    typer.Option(
        help=f"Comma list of methods, e.g. scaled-ferl,ferl (of {', '.join(methods_.METHODS)}).",
        show_default="the preset's: the paper's three; --extended: the four new ones",
    ),
]
QuickOpt = Annotated[bool, typer.Option("--quick", help="The reduced preset (<name>-quick.toml): minutes.")]
ExtendedOpt = Annotated[
    bool,
    typer.Option(
        "--extended",
        help="The new methods ("
        + ", ".join(m for m in methods_.METHODS if m not in methods_.PAPER_METHODS)
        + ") in the same study (<name>-extended.toml); compare with the paper's by the same --out.",
    ),
]


def _preset_default(preset, what):
    """``"50000; quick: 6000"``: the number of runs or episodes of a shipped preset and of its quick form."""
    from ferl.experiments.sweep_spec import preset_path, read_sweep_spec

    specs = [read_sweep_spec(preset_path(name)) for name in (preset, f"{preset}-quick")]
    full, quick = (spec.episodes if what == "episodes" else len(spec.seeds) for spec in specs)
    return f"{full}; quick: {quick}"


def _runs_opt(preset):
    return typer.Option(
        min=1, help="Runs (seeds 0..N-1) per setting.", show_default=_preset_default(preset, "runs")
    )


@reproduce_app.command("gridworld")
def reproduce_gridworld(
    quick: QuickOpt = False,
    extended: ExtendedOpt = False,
    runs: Annotated[int | None, _runs_opt("gridworld")] = None,
    episodes: Annotated[
        int | None,
        typer.Option(
            min=1,
            help="Learning episodes per run (the paper ran past 25,000).",
            show_default=_preset_default("gridworld", "episodes"),
        ),
    ] = None,
    methods: MethodsOpt = None,
    out: SweepOutOpt = None,
    jobs: JobsOpt = None,
    backend: BackendOpt = Backend.local,
    address: AddressOpt = None,
    progress: ProgressOpt = True,
    yes: YesOpt = False,
    only: OnlyOpt = None,
):
    """Digit floor study (section 3.1): 3 methods x 9 exploration schedules x 20 runs, then the report
    (--extended: the 4 new methods, 720 runs)."""
    _reproduce(
        "gridworld",
        quick,
        runs,
        episodes,
        methods,
        out,
        jobs,
        backend,
        address,
        progress,
        yes,
        extended,
        only,
    )


@reproduce_app.command("robot")
def reproduce_robot(
    quick: QuickOpt = False,
    extended: ExtendedOpt = False,
    runs: Annotated[int | None, _runs_opt("robot")] = None,
    episodes: Annotated[
        int | None,
        typer.Option(
            min=1,
            help="Learning episodes per run (the paper does not say; see robot.toml).",
            show_default=_preset_default("robot", "episodes"),
        ),
    ] = None,
    methods: MethodsOpt = None,
    out: SweepOutOpt = None,
    jobs: JobsOpt = None,
    backend: BackendOpt = Backend.local,
    address: AddressOpt = None,
    progress: ProgressOpt = True,
    yes: YesOpt = False,
    only: OnlyOpt = None,
):
    """Robot navigation study (section 3.2): 1-4 goals x 3 methods x 10 runs, then the report
    (--extended: the 4 new methods with 1 and 4 goals, 80 runs)."""
    _reproduce(
        "robot", quick, runs, episodes, methods, out, jobs, backend, address, progress, yes, extended, only
    )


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
    _write_report(directory, notes)


# --- ferl animate -----------------------------------------------------------------------------------


def _animate_start(case, start, goal):
    """``(start area or None, goal corner or None)`` from ``--case`` or ``--start`` / ``--goal``."""
    from ferl.envs.robot_world import CORNERS, START_AREAS

    if case is not None and (start is not None or goal is not None):
        fail("give either --case or --start/--goal, not both")
    if case is not None:
        parts = case.split("->")
        if len(parts) != 2:
            fail(f"--case must look like S->NE (start area->goal corner), got {case!r}")
        start, goal = (p.strip() for p in parts)
    if start is not None and start.upper() not in START_AREAS:
        fail(f"unknown start area {start!r} (choose from {', '.join(START_AREAS)})")
    if goal is not None and goal.upper() not in CORNERS:
        fail(f"unknown goal corner {goal!r} (choose from {', '.join(CORNERS)})")
    return (start.upper() if start else None), (goal.upper() if goal else None)


def _record_from(env, policy, path, options, seed, max_steps):
    """:func:`ferl.envs.visual_navigation.record_episode` with reset options (a start pose, a goal)."""
    from ferl.envs.visual_navigation import save_episode_animation

    obs, _ = env.reset(seed=seed, options=options)
    frames = [env.render()]
    steps, terminated, truncated, total = 0, False, False, 0.0
    while steps < max_steps and not (terminated or truncated):
        obs, reward, terminated, truncated, _ = env.step(policy(obs))
        total += float(reward)
        steps += 1
        frames.append(env.render())
    fps = env.metadata.get("render_fps", 10)
    return {
        "steps": steps,
        "return": total,
        "terminated": terminated,
        "path": save_episode_animation(frames, path, fps),
    }


@app.command()
def animate(
    run_dir: Annotated[Path, typer.Argument(help="A robot run directory (with run.json).")],
    case: Annotated[
        str | None,
        typer.Option(
            help="A start->goal case, e.g. 'S->NE' or 'N->SW' (Figure 8's cases), in quotes: the shell "
            "reads an unquoted > as a redirection.",
            show_default="--start and --goal",
        ),
    ] = None,
    start: Annotated[
        str | None,
        typer.Option(
            help="Starting area S, N, E or W: its centre, facing the outer wall.",
            show_default="random, as in learning",
        ),
    ] = None,
    goal: Annotated[
        str | None,
        typer.Option(
            help="Goal corner SW, SE, NE or NW (in the run's goal set).",
            show_default="random, as in learning",
        ),
    ] = None,
    out: Annotated[
        Path, typer.Option("--out", "-o", help="Animation file (.gif, or .mp4 with imageio).")
    ] = Path("episode.gif"),
    seed: Annotated[
        int, typer.Option(min=0, help="Episode seed (wheel noise; start and goal when not given).")
    ] = 0,
    max_steps: Annotated[int, typer.Option(min=0, help="Stop the episode after this many steps.")] = 2000,
):
    """Record the end-of-learning policy of a finished robot run as an animation of one episode."""
    import gymnasium as gym

    from ferl.agents.sarsa import softmax_sample, temperature
    from ferl.envs.robot_world import CORNERS
    from ferl.envs.visual_navigation import record_episode
    from ferl.evaluation.robot_paths import FACING_WALL, start_area_centre
    from ferl.experiments import results
    from ferl.experiments.train import load_run

    if not run_dir.is_dir():
        fail(f"{run_dir}: no such run directory")
    if not (run_dir / results.RUN_FILE).is_file():
        fail(f"{run_dir}: not a finished run (no {results.RUN_FILE})")
    try:
        task = results.read_run(run_dir)["config"]["task"]
    except (ValueError, KeyError, OSError) as exc:
        fail(f"{run_dir}: cannot read {results.RUN_FILE}: {exc}")
    if task != "robot":
        fail(f"{run_dir}: not a robot run (task {task!r}); ferl animate shows the robot task only")
    area, corner = _animate_start(case, start, goal)
    if out.suffix.lower() not in (".gif", ".mp4"):
        fail(f"--out must end in .gif or .mp4, got {str(out)!r}")
    try:
        stored = load_run(run_dir)
        env = gym.make("ferl/VisualNavigation-v0", render_mode="rgb_array", **stored.config.env_kwargs)
    except (ValueError, OSError, KeyError) as exc:
        fail(f"{run_dir}: cannot load the run: {exc}")
    approximator = stored.approximator
    # The end-of-learning softmax policy, as for Figure 8 (see ferl.evaluation.robot_paths).
    tau = temperature(stored.config.tau0, stored.config.tauk, stored.summary["episodes_done"])
    rng = np.random.default_rng(seed)

    def policy(obs):
        return int(softmax_sample(approximator.values(obs), tau, rng))

    try:
        if area is None and corner is None:
            outcome = record_episode(env, policy, out, seed=seed, max_steps=max_steps)
        else:
            options = {}
            if area is not None:
                x, y = start_area_centre(env.unwrapped.world, area)
                options["pose"] = (x, y, FACING_WALL[area])
            if corner is not None:
                options["goal"] = corner
            outcome = _record_from(env, policy, out, options, seed, max_steps)
    except (ValueError, ImportError, OSError) as exc:
        fail(exc)
    finally:
        env.close()
    where = f"the centre of start area {area}, facing the wall" if area else "a random start"
    goal_name = CORNERS[int(env.unwrapped.goal)]
    steps = outcome["steps"]
    result = (
        f"reached in {steps} steps" if outcome["terminated"] else f"not reached (stopped after {steps} steps)"
    )
    _say(f"animation written: {outcome['path']}")
    _say(f"episode from {where} to goal {goal_name}: {result}")


# --- ferl evaluate ----------------------------------------------------------------------------------


def _fmt_steps(value):
    return "-" if value is None or value != value else f"{value:.1f}"


@app.command()
def evaluate(
    run_dir: Annotated[Path, typer.Argument(help="A finished run directory (with run.json).")],
    episodes: Annotated[int, typer.Option(min=0, help="Episodes to play with the learned policy.")] = 100,
    greedy: Annotated[
        bool, typer.Option("--greedy", help="Play argmax Q (ties: lowest action), not the final softmax.")
    ] = False,
    seed: Annotated[int, typer.Option(help="Seed of the softmax draws (robot: also of the starts).")] = 0,
):
    """Play a learned run's policy without learning: its success criterion, steps to the goal and, for the
    robot, every start area and goal pair."""
    from ferl.analysis.evaluate import evaluate_run, evaluation_rows
    from ferl.experiments import results

    if not run_dir.is_dir():
        fail(f"{run_dir}: no such run directory")
    if not (run_dir / results.RUN_FILE).is_file():
        fail(f"{run_dir}: not a finished run (no {results.RUN_FILE})")
    try:
        ev = evaluate_run(run_dir, episodes, greedy=greedy, seed=seed)
    except (ValueError, OSError, KeyError, TypeError) as exc:
        fail(f"{run_dir}: cannot evaluate the run: {exc}")
    table = Table(title=f"evaluation of {escape(str(run_dir))}", show_header=False)
    policy = "greedy (argmax Q)" if ev.tau == 0.0 else f"softmax at the final temperature tau = {ev.tau:.4g}"
    rows = [("policy", policy), ("episodes played", str(len(ev.episodes["steps"])))]
    rows.append(("reached the goal", f"{ev.reached_fraction:.1%}" if len(ev.episodes["steps"]) else "-"))
    rows.append(("mean steps to the goal (episodes that reached it)", _fmt_steps(ev.mean_steps_to_goal)))
    rows += evaluation_rows(ev)
    for key, value in rows:
        table.add_row(key, value)
    console.print(table)
    if ev.pairs:
        pairs = Table(title="start area -> goal")
        for col in ("pair", "from centre", "steps", "episodes", "reached", "mean steps"):
            pairs.add_column(col, justify="right")
        for p in ev.pairs:
            centre = "reached" if p["from_centre_reached"] else "not reached"
            pairs.add_row(
                p["pair"], centre, str(p["from_centre_steps"]),
                str(p["episodes"]), str(p["reached"]), _fmt_steps(p["mean_steps_reached"]),
            )  # fmt: skip
        console.print(pairs)


def main():
    app()
