"""The ``ferl`` command line: train one run, benchmark the engine.

Every error a user can cause (a bad option value, a corrupt MNIST file, a run directory that cannot be
written) ends in one red line naming what was wrong and exit status 2, never a traceback. Ctrl-C and
SIGTERM (what ``kill`` and batch schedulers such as SLURM send) stop a run or a sweep the same way, with
one line saying what was kept, and exit status 130 or 143.
"""

from __future__ import annotations

import enum
import signal
import warnings
from contextlib import contextmanager
from functools import partial
from pathlib import Path
from typing import Annotated

import numpy as np
import typer
from rich.console import Console
from rich.markup import escape
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn
from rich.table import Table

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


class Method(enum.StrEnum):
    scaled_ferl = "scaled-ferl"
    ferl = "ferl"
    nnrl = "nnrl"


class Dtype(enum.StrEnum):
    float64 = "float64"
    float32 = "float32"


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


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised where Ctrl-C raises KeyboardInterrupt (see :func:`stop_on_sigterm`)."""


@contextmanager
def stop_on_sigterm():
    """Within the block, SIGTERM raises :class:`Terminated`, so that it stops a run or a sweep as Ctrl-C
    does: the sweep's workers are stopped, finished runs and files are kept, the message is one line."""

    def handler(signum, frame):
        raise Terminated

    try:
        previous = signal.signal(signal.SIGTERM, handler)
    except ValueError:  # not the main thread (the CLI called from a thread): leave SIGTERM alone
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def exit_interrupted(exc: KeyboardInterrupt, kept: str):
    """One line for a Ctrl-C or SIGTERM, naming what was ``kept``; exit status 128 + the signal number."""
    what, code = ("terminated", 143) if isinstance(exc, Terminated) else ("interrupted", 130)
    err_console.print(f"[bold red]{what}:[/] {kept}", highlight=False, soft_wrap=True)
    raise typer.Exit(code=code)


def fail(message: str):
    err_console.print(f"[bold red]error:[/] {message}", highlight=False, soft_wrap=True)
    raise typer.Exit(code=2)


MethodOpt = Annotated[Method, typer.Option("--method", "-m", help="Learning method.")]
Tau0Opt = Annotated[float | None, typer.Option(help="Initial softmax temperature tau0 (eq. 14).")]
TaukOpt = Annotated[float | None, typer.Option(help="Temperature discount rate tauk (eq. 14).")]
SeedOpt = Annotated[int, typer.Option(help="Run seed (environment, initialisation and policy streams).")]
OutOpt = Annotated[Path | None, typer.Option("--out", "-o", help="Directory for the run's files.")]
AlphaOpt = Annotated[float | None, typer.Option(help="Learning rate [Table 1: 0.01*Z or 0.001].")]
GammaOpt = Annotated[float | None, typer.Option(help="Discount factor [Table 1].")]
LamOpt = Annotated[float | None, typer.Option(help="Trace-decay rate lambda [0.8].")]
HiddenOpt = Annotated[int | None, typer.Option(help="Hidden nodes K [20].")]
ScaleOpt = Annotated[
    str | None, typer.Option(help="Scale Z of Q = -F/Z: a number or 'sqrt_inputs' [sqrt(N_s) / 1].")
]
DtypeOpt = Annotated[Dtype, typer.Option(help="Floating-point type of the weights.")]
BiasOpt = Annotated[float, typer.Option(help="Std of the initial RBM biases (paper silent; 0).")]
ProgressOpt = Annotated[bool, typer.Option("--progress/--no-progress", help="Show a progress bar.")]


def _scale_value(scale):
    if scale is None or scale == "sqrt_inputs":
        return scale
    try:
        return float(scale)
    except ValueError:
        fail(f"--scale must be a positive number or 'sqrt_inputs', got {scale!r}")


def _run_and_report(config, out, progress):
    from ferl.data.mnist import MnistError
    from ferl.experiments.train import train

    out = out or Path("runs") / f"{config.task}-{config.method}-seed{config.seed}"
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
            f"{config.method} {config.task}", total=config.episodes, reward=0.0, steps=0.0, tau=config.tau0
        )

        def on_progress(records):
            recent = slice(max(0, len(records["reward"]) - 100), None)
            bar.update(
                task_id,
                completed=len(records["reward"]),
                reward=float(np.mean(records["reward"][recent])),
                steps=float(np.mean(records["steps"][recent])),
                tau=float(records["tau"][-1]),
            )

        try:
            with stop_on_sigterm():
                result = train(config, out, on_progress=on_progress)
        except KeyboardInterrupt as exc:
            exit_interrupted(exc, f"the run into {out} did not finish (no run.json); run the command again")
        except (ValueError, MnistError, OSError) as exc:
            fail(str(exc))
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
        table.add_row(key, value)
    console.print(table)


@train_app.command("gridworld")
def train_gridworld(
    method: MethodOpt = Method.scaled_ferl,
    tau0: Tau0Opt = None,
    tauk: TaukOpt = None,
    episodes: Annotated[int, typer.Option(help="Learning episodes.")] = 10_000,
    seed: SeedOpt = 0,
    out: OutOpt = None,
    alpha: AlphaOpt = None,
    gamma: GammaOpt = None,
    lam: LamOpt = None,
    hidden: HiddenOpt = None,
    scale: ScaleOpt = None,
    dtype: DtypeOpt = Dtype.float64,
    bias_init_std: BiasOpt = 0.0,
    images_per_state: Annotated[int, typer.Option(help="Images per digit (paper: 20).")] = 20,
    mnist: Annotated[
        Path | None,
        typer.Option(
            help="MNIST IDX directory/file or mnist.npz (default: $FERL_MNIST, else the first 1000 MNIST "
            "training images shipped with ferl)."
        ),
    ] = None,
    progress: ProgressOpt = True,
):
    """The digit floor gridworld (section 2.4) with the Table 1 settings of METHOD."""
    env_kwargs = {"images_per_state": images_per_state}
    if mnist is not None:
        env_kwargs["mnist_path"] = str(mnist)
    settings = dict(episodes=episodes, seed=seed, tau0=tau0, tauk=tauk, alpha=alpha, gamma=gamma, lam=lam)
    settings.update(hidden=hidden, scale=scale, dtype=dtype, bias_init_std=bias_init_std)
    _resolve_and_train("gridworld", method, settings, env_kwargs, out, progress)


def _resolve_and_train(task, method, settings, env_kwargs, out, progress):
    from ferl.experiments.config import resolve_config

    settings = dict(settings, scale=_scale_value(settings["scale"]), dtype=settings["dtype"].value)
    try:
        config = resolve_config(task, method.value, env_kwargs=env_kwargs, **settings)
    except ValueError as exc:
        fail(str(exc))
    _run_and_report(config, out, progress)


class CollisionRule(enum.StrEnum):
    slide = "slide"
    stay = "stay"


@train_app.command("robot")
def train_robot(
    goals: Annotated[int, typer.Option("--goals", "-g", help="Number of goal corners G (1-4).")] = 1,
    method: MethodOpt = Method.scaled_ferl,
    tau0: Tau0Opt = None,
    tauk: TaukOpt = None,
    episodes: Annotated[int, typer.Option(help="Learning episodes.")] = 2_000,
    seed: SeedOpt = 0,
    out: OutOpt = None,
    alpha: AlphaOpt = None,
    gamma: GammaOpt = None,
    lam: LamOpt = None,
    hidden: HiddenOpt = None,
    scale: ScaleOpt = None,
    dtype: DtypeOpt = Dtype.float64,
    bias_init_std: BiasOpt = 0.0,
    collision_rule: Annotated[
        CollisionRule, typer.Option(help="Slide along walls and blocks, or stay in place.")
    ] = CollisionRule.slide,
    progress: ProgressOpt = True,
):
    """The robot visual navigation task (section 2.5) with G goals and the paper's settings of METHOD."""
    if isinstance(goals, bool) or goals not in (1, 2, 3, 4):
        fail(f"--goals must be 1, 2, 3 or 4, got {goals}")
    settings = dict(episodes=episodes, seed=seed, tau0=tau0, tauk=tauk, alpha=alpha, gamma=gamma, lam=lam)
    settings.update(hidden=hidden, scale=scale, dtype=dtype, bias_init_std=bias_init_std)
    env_kwargs = {"n_goals": goals, "collision_rule": collision_rule.value}
    _resolve_and_train("robot", method, settings, env_kwargs, out, progress)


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
        int | None, typer.Option(min=1, help="Episodes per method [floor 3000, robot 20, frozenlake 3000].")
    ] = None,
    goals: Annotated[
        list[int] | None, typer.Option("--goals", "-g", help="Robot goal counts [1 and 4].")
    ] = None,
    dtype: DtypeOpt = Dtype.float64,
    seed: SeedOpt = 0,
):
    """Environment steps per second of the compiled engine, per method and task, on one core.

    The full suite (against a plain NumPy implementation, on all cores, compile times, memory) is
    `python benchmarks/bench.py`.
    """
    from ferl.experiments.benchmark import benchmark_gridworld, benchmark_robot

    if task is BenchTask.frozenlake:
        _bench_frozen_lake(episodes or 3000, seed)
        return
    cases = []
    if task in (BenchTask.gridworld, BenchTask.all):
        cases.append(("digit floor", partial(benchmark_gridworld, episodes or 3000, seed, dtype=dtype.value)))
    if task in (BenchTask.robot, BenchTask.all):
        for g in goals or [1, 4]:
            if g not in (1, 2, 3, 4):
                fail(f"--goals must be 1, 2, 3 or 4, got {g}")
            cases.append(
                (
                    f"robot, {g} goal{'s' * (g > 1)}",
                    partial(benchmark_robot, episodes or 20, seed, dtype=dtype.value, n_goals=g),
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


def _bench_frozen_lake(episodes, seed):
    """``ferl bench --task frozenlake``: the Python loop of ``SarsaLambda.learn`` on a user's environment."""
    from ferl.experiments.benchmark import benchmark_frozen_lake
    from ferl.experiments.config import METHODS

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
    for method in METHODS:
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
    typer.Option("--jobs", "-j", min=1, help="Parallel runs (default: all cores); 1 runs in this process."),
]
BackendOpt = Annotated[
    Backend,
    typer.Option(
        help="Where runs execute: a local process pool, or Ray tasks (needs the ray extra of ferl)."
    ),
]
AddressOpt = Annotated[
    str | None, typer.Option(help="Ray cluster address ('auto', 'ray://host:10001'); default a local Ray.")
]
SweepOutOpt = Annotated[
    Path | None, typer.Option("--out", "-o", help="Sweep directory (default: results/NAME).")
]


def _fail_text(message):
    """:func:`fail` with a message taken literally (paths, TOML keys and pip extras contain brackets)."""
    fail(escape(str(message)))


def _say(message, markup=""):
    console.print(f"{markup}{escape(message)}", highlight=False, soft_wrap=True)


def _execute_sweep(configs, out, jobs, backend, address, progress):
    """Run a validated sweep with a progress display and a result table."""
    from ferl.experiments.backends import BackendUnavailable, default_jobs, import_ray
    from ferl.experiments.sweep import finished_runs, run_name, run_sweep

    if address is not None and backend is not Backend.ray:
        fail("--address applies to --backend ray only")
    if backend is Backend.ray:
        try:
            import_ray()
        except BackendUnavailable as exc:
            _fail_text(exc)
    names = {run_name(c) for c in configs}
    finished = {p.name for p in finished_runs(out)}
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
        with stop_on_sigterm():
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
        _fail_text(exc)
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


def _write_report(out):
    """Call ferl.analysis.report.write_report(out); a clear message if that module is not installed."""
    from ferl.experiments.sweep import finished_runs, write_summary

    if not finished_runs(out):
        _fail_text(f"{out}: no finished runs here (no {out}/runs/<run>/run.json); run a sweep into it first")
    try:
        write_summary(out)  # the report reads a summary that agrees with the run directories
    except OSError as exc:
        _fail_text(exc)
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
        written = write_report(out)
    except (ValueError, OSError) as exc:
        _fail_text(f"report: {exc}")
    if isinstance(written, dict):
        _say("report written:")
        for name, path in written.items():
            _say(f"  {name}: {path}")
    else:
        _say(f"report written: {written if written is not None else out}")
    return written


@app.command()
def sweep(
    config: Annotated[Path, typer.Argument(help="Sweep TOML file (format: ferl.experiments.sweep_spec).")],
    out: SweepOutOpt = None,
    jobs: JobsOpt = None,
    backend: BackendOpt = Backend.local,
    address: AddressOpt = None,
    progress: ProgressOpt = True,
):
    """Run every combination of a sweep file; finished runs are skipped, so rerun to resume."""
    from ferl.experiments.sweep import load_sweep_spec

    try:
        configs = load_sweep_spec(config)
    except ValueError as exc:
        _fail_text(exc)
    outcome = _execute_sweep(configs, out or Path("results") / config.stem, jobs, backend, address, progress)
    if not outcome.ok:
        raise typer.Exit(code=1)


def _reproduce(preset, quick, runs, episodes, methods, out, jobs, backend, address, progress):
    from ferl.experiments.config import METHODS
    from ferl.experiments.sweep import expand_spec, preset_path, read_sweep_spec

    name = f"{preset}-quick" if quick else preset
    method_list = None
    if methods is not None:
        method_list = [m.strip() for m in methods.split(",") if m.strip()]
        bad = [m for m in method_list if m not in METHODS]
        if bad or not method_list:
            _fail_text(
                f"--methods: unknown method {bad[0] if bad else methods!r} (choose from {', '.join(METHODS)})"
            )
        method_list = list(dict.fromkeys(method_list))
    try:
        spec = read_sweep_spec(preset_path(name)).with_overrides(
            runs=runs, episodes=episodes, methods=method_list
        )
        configs = expand_spec(spec)
    except ValueError as exc:
        _fail_text(exc)
    out = out or Path("results") / name
    outcome = _execute_sweep(configs, out, jobs, backend, address, progress)
    if outcome.done or outcome.skipped:
        _write_report(out)
    if not outcome.ok:
        raise typer.Exit(code=1)


RunsOpt = Annotated[
    int | None, typer.Option(min=1, help="Runs (seeds 0..N-1) per setting (default: the preset's).")
]
MethodsOpt = Annotated[
    str | None, typer.Option(help="Comma list of methods, e.g. scaled-ferl,ferl (default: all three).")
]
QuickOpt = Annotated[bool, typer.Option("--quick", help="The reduced preset (<name>-quick.toml): minutes.")]


def _episodes_help(preset, note=""):
    """The help of ``reproduce PRESET --episodes``, with the defaults read from the shipped presets."""
    from ferl.experiments.sweep_spec import preset_path, read_sweep_spec

    full, quick = (read_sweep_spec(preset_path(name)).episodes for name in (preset, f"{preset}-quick"))
    return f"Learning episodes per run (default {full}{note}; quick: {quick})."


@reproduce_app.command("gridworld")
def reproduce_gridworld(
    quick: QuickOpt = False,
    runs: RunsOpt = None,
    episodes: Annotated[
        int | None,
        typer.Option(min=1, help=_episodes_help("gridworld", ": the paper ran past 25,000")),
    ] = None,
    methods: MethodsOpt = None,
    out: SweepOutOpt = None,
    jobs: JobsOpt = None,
    backend: BackendOpt = Backend.local,
    address: AddressOpt = None,
    progress: ProgressOpt = True,
):
    """Digit floor study (section 3.1): 3 methods x 9 exploration schedules x 20 runs, then the report."""
    _reproduce("gridworld", quick, runs, episodes, methods, out, jobs, backend, address, progress)


@reproduce_app.command("robot")
def reproduce_robot(
    quick: QuickOpt = False,
    runs: RunsOpt = None,
    episodes: Annotated[
        int | None,
        typer.Option(min=1, help=_episodes_help("robot", ": the paper does not say; see robot.toml")),
    ] = None,
    methods: MethodsOpt = None,
    out: SweepOutOpt = None,
    jobs: JobsOpt = None,
    backend: BackendOpt = Backend.local,
    address: AddressOpt = None,
    progress: ProgressOpt = True,
):
    """Robot navigation study (section 3.2): 1-4 goals x 3 methods x 10 runs, then the report."""
    _reproduce("robot", quick, runs, episodes, methods, out, jobs, backend, address, progress)


@app.command()
def report(directory: Annotated[Path, typer.Argument(help="A sweep directory (with runs/).")]):
    """Write the report (figures, tables) of a finished or partial sweep directory."""
    _write_report(directory)


# --- ferl animate -----------------------------------------------------------------------------------


def _animate_start(case, start, goal):
    """``(start area or None, goal corner or None)`` from ``--case`` or ``--start`` / ``--goal``."""
    from ferl.envs.robot_world import CORNERS, START_AREAS

    if case is not None and (start is not None or goal is not None):
        fail("give either --case or --start/--goal, not both")
    if case is not None:
        parts = case.split("->")
        if len(parts) != 2:
            _fail_text(f"--case must look like S->NE (start area->goal corner), got {case!r}")
        start, goal = (p.strip() for p in parts)
    if start is not None and start.upper() not in START_AREAS:
        _fail_text(f"unknown start area {start!r} (choose from {', '.join(START_AREAS)})")
    if goal is not None and goal.upper() not in CORNERS:
        _fail_text(f"unknown goal corner {goal!r} (choose from {', '.join(CORNERS)})")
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
        str | None, typer.Option(help="A start->goal case, e.g. S->NE or N->SW (Figure 8's cases).")
    ] = None,
    start: Annotated[
        str | None, typer.Option(help="Starting area S, N, E or W: its centre, facing the outer wall.")
    ] = None,
    goal: Annotated[
        str | None, typer.Option(help="Goal corner SW, SE, NE or NW (in the run's goal set).")
    ] = None,
    out: Annotated[
        Path, typer.Option("--out", "-o", help="Animation file (.gif, or .mp4 with imageio).")
    ] = Path("episode.gif"),
    seed: Annotated[int, typer.Option(help="Episode seed (wheel noise; start and goal when not given).")] = 0,
    max_steps: Annotated[int, typer.Option(min=0, help="Stop the episode after this many steps.")] = 2000,
):
    """Record the end-of-learning policy of a finished robot run as an animation of one episode."""
    import gymnasium as gym

    from ferl.agents.sarsa import softmax_sample
    from ferl.analysis.robot_trajectories import FACING_WALL, start_area_centre
    from ferl.envs.robot_world import CORNERS
    from ferl.envs.visual_navigation import record_episode
    from ferl.experiments import results
    from ferl.experiments.train import load_run

    if not run_dir.is_dir():
        _fail_text(f"{run_dir}: no such run directory")
    if not (run_dir / results.RUN_FILE).is_file():
        _fail_text(f"{run_dir}: not a finished run (no {results.RUN_FILE})")
    try:
        task = results.read_run(run_dir)["config"]["task"]
    except (ValueError, KeyError, OSError) as exc:
        _fail_text(f"{run_dir}: cannot read {results.RUN_FILE}: {exc}")
    if task != "robot":
        _fail_text(f"{run_dir}: not a robot run (task {task!r}); ferl animate shows the robot task only")
    area, corner = _animate_start(case, start, goal)
    if out.suffix.lower() not in (".gif", ".mp4"):
        _fail_text(f"--out must end in .gif or .mp4, got {str(out)!r}")
    try:
        stored = load_run(run_dir)
        env = gym.make("ferl/VisualNavigation-v0", render_mode="rgb_array", **stored.config.env_kwargs)
    except (ValueError, OSError, KeyError) as exc:
        _fail_text(f"{run_dir}: cannot load the run: {exc}")
    approximator = stored.approximator
    # The end-of-learning softmax policy, as for Figure 8 (see ferl.analysis.robot_trajectories).
    tau = stored.config.tau0 / (1.0 + stored.config.tauk * stored.summary["episodes_done"])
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
        _fail_text(exc)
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
    from ferl.analysis.evaluate import evaluate_run
    from ferl.experiments import results

    if not run_dir.is_dir():
        _fail_text(f"{run_dir}: no such run directory")
    if not (run_dir / results.RUN_FILE).is_file():
        _fail_text(f"{run_dir}: not a finished run (no {results.RUN_FILE})")
    try:
        ev = evaluate_run(run_dir, episodes, greedy=greedy, seed=seed)
    except (ValueError, OSError, KeyError, TypeError) as exc:
        _fail_text(f"{run_dir}: cannot evaluate the run: {exc}")
    table = Table(title=f"evaluation of {escape(str(run_dir))}", show_header=False)
    policy = "greedy (argmax Q)" if ev.tau == 0.0 else f"softmax at the final temperature tau = {ev.tau:.4g}"
    rows = [("policy", policy), ("episodes played", str(len(ev.episodes["steps"])))]
    rows.append(("reached the goal", f"{ev.reached_fraction:.1%}" if len(ev.episodes["steps"]) else "-"))
    rows.append(("mean steps to the goal (episodes that reached it)", _fmt_steps(ev.mean_steps_to_goal)))
    if ev.task == "gridworld":
        rows.append(("success (greedy optimal for all 160 images)", str(ev.success)))
        rows.append(("greedy optimal fraction", f"{ev.greedy_optimal_fraction:.3f}"))
    else:
        solved = sum(p["from_centre_reached"] for p in ev.pairs)
        rows.append(("success (every pair reached from its area centre)", str(ev.success)))
        rows.append(("pairs reached from the area centres", f"{solved} of {len(ev.pairs)}"))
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
