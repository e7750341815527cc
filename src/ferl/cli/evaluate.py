"""``ferl evaluate`` and ``ferl animate``: a finished run's learned policy played without learning, as a
table of the task's criterion or as an animation of one episode."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.markup import escape
from rich.table import Table

from ferl import tasks
from ferl.cli.app import app, console, fail, say

#: ``ferl animate --max-steps``: the longest step cap of the tasks of the table.
_STEP_CAP = max(t.max_steps for t in tasks.TASKS.values())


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
    max_steps: Annotated[
        int, typer.Option(min=0, help="Stop the episode after this many steps.")
    ] = _STEP_CAP,
):
    """Record the end-of-learning policy of a finished robot run as an animation of one episode."""
    from ferl.analysis.animate import animate_episode, animated_tasks, episode_start, load_for_animation
    from ferl.experiments import results

    if not run_dir.is_dir():
        fail(f"{run_dir}: no such run directory")
    if not (run_dir / results.RUN_FILE).is_file():
        fail(f"{run_dir}: not a finished run (no {results.RUN_FILE})")
    try:
        task = results.read_run(run_dir)["config"]["task"]
    except (ValueError, KeyError, OSError) as exc:
        fail(f"{run_dir}: cannot read {results.RUN_FILE}: {exc}")
    shown = animated_tasks()
    if task not in shown:
        what = " or ".join(shown)
        fail(f"{run_dir}: not a {what} run (task {task!r}); ferl animate shows the {what} task only")
    try:
        start_at = episode_start(task, case, start, goal)
    except ValueError as exc:
        fail(exc)
    if out.suffix.lower() not in (".gif", ".mp4"):
        fail(f"--out must end in .gif or .mp4, got {str(out)!r}")
    try:
        stored, env = load_for_animation(run_dir)
    except (ValueError, OSError, KeyError) as exc:
        fail(f"{run_dir}: cannot load the run: {exc}")
    try:
        outcome = animate_episode(stored, env, out, start_at, seed=seed, max_steps=max_steps)
    except (ValueError, ImportError, OSError) as exc:
        fail(exc)
    steps = outcome["steps"]
    result = (
        f"reached in {steps} steps" if outcome["terminated"] else f"not reached (stopped after {steps} steps)"
    )
    say(f"animation written: {outcome['path']}")
    say(f"episode {outcome['description']}: {result}")


# --- ferl evaluate ----------------------------------------------------------------------------------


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
    from ferl.analysis.evaluate import PAIR_COLUMNS, evaluate_run, evaluation_rows, pair_rows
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
    for key, value in evaluation_rows(ev):
        table.add_row(key, value)
    console.print(table)
    if ev.pairs:
        pairs = Table(title="start area -> goal")
        for col in PAIR_COLUMNS:
            pairs.add_column(col, justify="right")
        for row in pair_rows(ev):
            pairs.add_row(*row)
        console.print(pairs)
