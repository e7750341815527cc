"""``ferl evaluate`` and ``ferl animate``: a finished run's learned policy played without learning, as a
table of the task's criterion or as an animation of one episode."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import numpy as np
import typer
from rich.markup import escape
from rich.table import Table

from ferl.cli.app import app, console, fail, say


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
    say(f"animation written: {outcome['path']}")
    say(f"episode from {where} to goal {goal_name}: {result}")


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
