"""Figure 8 of the robot navigation task: the learned paths of FERL and scaled FERL (section 3.2).

The paths are the ones ``ferl.experiments.train`` records in each robot run's ``trajectories.parquet``
(:func:`ferl.evaluation.robot_paths.trajectory_table`): the end-of-learning policy (softmax at the
run's final temperature, nearly greedy) from the centre of the south starting area to the NE goal (case
``S->NE``) and from the centre of the north starting area to the SW goal (``N->SW``), each starting
facing the outer wall. Per method the first run by seed of the two-goal experiment is shown
(:func:`chosen_runs`); each step's segment has the colour of its action.

The paper's words are compared through numbers computed from the paths: the Jensen-Shannon distance between
the action histograms of the two paths (FERL "selected separate combinations of actions for navigation to
different goal areas": large; scaled FERL "selected similar actions in corresponding positions": small),
and the share of equal actions at corresponding positions, the N->SW path rotated by 180 degrees about
the arena centre (which maps the north start facing the wall onto the south one and SW onto NE).
"""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib
import matplotlib.collections
import matplotlib.lines
import matplotlib.patches
import numpy as np
from matplotlib.figure import Figure
from scipy.spatial.distance import jensenshannon

from ferl.analysis import paper_values as pv
from ferl.analysis.report_parts import (
    DPI,
    STYLE,
    comparison,
    comparison_table,
    label,
    n_goals,
    pct,
    robot_runs,
    save_figure,
    section,
)
from ferl.envs.robot_world import ACTIONS, CORNERS, RobotWorldConfig, build_world
from ferl.envs.visual_navigation import LOWER_COLORS, OBSTACLE_COLOR
from ferl.experiments import results

#: The two cases of Figure 8, in the order they are listed.
CASES = ("S->NE", "N->SW")
#: The paper's colour coding of the actions (section 3.2): red rotate right, green curve right, blue go
#: straight, yellow curve left, cyan rotate left (ferl's actions 0..4 are the paper's 1..5).
ACTION_COLORS = ("#e41a1c", "#2ca02c", "#1f3fd6", "#f2c500", "#00c4d8")
#: The methods of Figures 8 and 9, left panel first.
FIGURE_METHODS = ("ferl", "scaled-ferl")
#: Section titles of Figures 8 and 9.
TITLES = {8: "Figure 8: learned robot trajectories", 9: "Figure 9: hidden activations along the paths"}
#: The goal setting of the paper's Figures 8 and 9.
PAPER_GOALS = pv.FIG8_GOALS.value
#: Two steps are at corresponding positions when, after the 180 degree rotation, their positions are
#: within this many metres and their headings within ``MATCH_HEADING`` radians.
MATCH_RADIUS = 0.1
MATCH_HEADING = math.pi / 6
#: "after the initial part of the trajectory": the path's first quarter is left out.
INITIAL_PART = 0.25
#: "only executed the curve right and the rotate left actions": at least this share of the steps.
ONLY_SHARE = 0.9
PAPER_NE_ACTIONS = tuple(ACTIONS.index(a) for a in pv.FERL_NE_ACTIONS.value)  # curve right, rotate left


# --- trajectories ------------------------------------------------------------------------------------------
def read_trajectories(run):
    """``{case: {"x", "y", "heading", "action", "hidden" (steps + 1, K)}}`` of a run; ``{}`` without one."""
    path = Path(run.path) / results.TRAJECTORIES_FILE
    if not path.is_file():
        return {}
    table = results.read_episodes(path)
    cases = np.asarray(table["case"]).astype(str)
    hidden_cols = sorted((c for c in table if c[0] == "h" and c[1:].isdigit()), key=lambda c: int(c[1:]))
    out = {}
    for case in dict.fromkeys(cases.tolist()):
        rows = np.flatnonzero(cases == case)
        rows = rows[np.argsort(np.asarray(table["step"])[rows], kind="stable")]
        out[case] = {key: np.asarray(table[key])[rows] for key in ("x", "y", "heading")}
        out[case]["action"] = np.asarray(table["action"])[rows].astype(np.int64)
        out[case]["hidden"] = np.column_stack([np.asarray(table[c], dtype=float)[rows] for c in hidden_cols])
    return out


def chosen_runs(runs):
    """Per method of :data:`FIGURE_METHODS`: ``(run, trajectories)`` of the run Figures 8 and 9 show.

    The first run by seed of the two-goal experiment whose trajectories hold both cases; else the first of
    the fewest goals (above 2 first) with both cases; else any run with a trajectory. Methods without any
    robot trajectory are absent.
    """
    chosen = {}
    for method in FIGURE_METHODS:
        candidates = sorted(
            (r for r in robot_runs(runs) if r.method == method),
            key=lambda r: (n_goals(r) != PAPER_GOALS, n_goals(r) < PAPER_GOALS, n_goals(r), r.seed, r.name),
        )
        fallback = None
        for run in candidates:
            traj = read_trajectories(run)
            if set(CASES) <= set(traj):
                chosen[method] = (run, traj)
                break
            if traj and fallback is None:
                fallback = (run, traj)
        else:
            if fallback is not None:
                chosen[method] = fallback
    return chosen


def case_outcome(run, case, traj):
    """``(reached, steps)`` of a case from run.json's ``evaluation``, else read off the path."""
    evaluation = run.summary.get("evaluation") or {}
    if case in evaluation:
        return bool(evaluation[case]["reached"]), int(evaluation[case]["steps"])
    steps = int(traj["x"].size - 1)
    return steps < pv.ROBOT_MAX_STEPS.value, steps


def action_counts(traj):
    """Steps per action (length 5) of one path; the final row (action -1) is left out."""
    actions = traj["action"][traj["action"] >= 0]
    return np.bincount(actions, minlength=len(ACTIONS))[: len(ACTIONS)]


def js_distance(counts_a, counts_b):
    """Jensen-Shannon distance (base 2, in [0, 1]) between two action histograms; NaN if one is empty."""
    a, b = np.asarray(counts_a, dtype=float), np.asarray(counts_b, dtype=float)
    if a.sum() == 0 or b.sum() == 0:
        return math.nan
    return float(jensenshannon(a / a.sum(), b / b.sum(), base=2))


def rotate_half_turn(traj):
    """The path rotated by 180 degrees about the arena centre: (x, y, heading) -> (-x, -y, heading + pi)."""
    heading = (traj["heading"] + 2 * math.pi) % (2 * math.pi) - math.pi
    return {**traj, "x": -traj["x"], "y": -traj["y"], "heading": heading}


def _one_way_agreement(a, b, radius, max_heading):
    keep_a, keep_b = a["action"] >= 0, b["action"] >= 0
    pa = np.column_stack([a["x"], a["y"]])[keep_a]
    pb = np.column_stack([b["x"], b["y"]])[keep_b]
    if not len(pa) or not len(pb):
        return 0, 0
    ha, hb = a["heading"][keep_a], b["heading"][keep_b]
    acts_a, acts_b = a["action"][keep_a], b["action"][keep_b]
    matched = agree = 0
    for i in range(len(pa)):
        dist = np.hypot(*(pb - pa[i]).T)
        turn = np.abs((hb - ha[i] + math.pi) % (2 * math.pi) - math.pi)
        ok = (dist < radius) & (turn < max_heading)
        if ok.any():
            j = np.flatnonzero(ok)[np.argmin(dist[ok])]
            matched += 1
            agree += int(acts_a[i] == acts_b[j])
    return agree, matched


def corresponding_agreement(traj_a, traj_b, radius=MATCH_RADIUS, max_heading=MATCH_HEADING):
    """``(share, matched)``: how often the two paths take the same action at corresponding poses.

    ``traj_b`` is rotated by 180 degrees about the centre; a step of either path is matched to the nearest
    step of the other within ``radius`` metres and ``max_heading`` radians of heading. ``share`` is the
    fraction of matched steps (both directions together) with the same action, NaN when none matched.
    """
    b = rotate_half_turn(traj_b)
    agree_ab, n_ab = _one_way_agreement(traj_a, b, radius, max_heading)
    agree_ba, n_ba = _one_way_agreement(b, traj_a, radius, max_heading)
    matched = n_ab + n_ba
    return ((agree_ab + agree_ba) / matched if matched else math.nan), matched


def later_share(traj, actions, initial=INITIAL_PART):
    """Share of the steps after the path's first ``initial`` fraction that take one of ``actions``."""
    acts = traj["action"][traj["action"] >= 0]
    rest = acts[int(math.ceil(initial * acts.size)) :]
    return float(np.isin(rest, actions).mean()) if rest.size else math.nan


def world_of(run):
    return build_world(RobotWorldConfig(**run.config.get("env_kwargs", {})))


def run_caption(run, traj, wanted=PAPER_GOALS):
    """'seed 0, 2 goals', with a note when the run is a fallback (other goal setting, or one case only)."""
    goals = n_goals(run)
    notes = []
    if goals != wanted:
        notes.append(f"no {wanted}-goal run with both paths")
    if not set(CASES) <= set(traj):
        notes.append("only " + ", ".join(traj))
    note = f" ({'; '.join(notes)})" if notes else ""
    return f"seed {run.seed}, {goals} goal{'s' if goals != 1 else ''}{note}"


# --- drawing -----------------------------------------------------------------------------------------------
def _rgb(color):
    return tuple(c / 255 for c in color)


def draw_arena(ax, world):
    """The top-down arena of Figure 3: walls, obstacles, goal quarter circles (the goal set's shaded),
    landmarks in their lower colours and the dotted starting rectangles."""
    half = world.half
    ax.add_patch(matplotlib.patches.Rectangle((-half, -half), 2 * half, 2 * half, fc="#f7f7f2", ec="none"))
    goal_set = {int(g) for g in world.goal_set}
    inward = (0, 90, 180, 270)  # where each corner's quarter circle (SW, SE, NE, NW) starts, degrees
    for k, (cx, cy) in enumerate(world.corners):
        theta = inward[k]
        if k in goal_set:
            ax.add_patch(
                matplotlib.patches.Wedge(
                    (cx, cy), world.goal_radius, theta, theta + 90, fc="#dcdcdc", ec="none", zorder=1
                )
            )
        ax.add_patch(
            matplotlib.patches.Arc(
                (cx, cy),
                2 * world.goal_radius,
                2 * world.goal_radius,
                theta1=theta,
                theta2=theta + 90,
                ls="--",
                lw=1.0,
                color="0.35",
                zorder=2,
            )
        )
        dx, dy = np.sign(cx), np.sign(cy)
        r = 0.5 * world.goal_radius
        ax.text(cx - dx * r, cy - dy * r, CORNERS[k], ha="center", va="center", fontsize=8, color="0.3")
    for x0, x1, y0, y1 in world.start_areas:
        ax.add_patch(
            matplotlib.patches.Rectangle(
                (x0, y0), x1 - x0, y1 - y0, fill=False, ls=":", lw=1.0, ec="0.4", zorder=2
            )
        )
    for x0, x1, y0, y1 in world.obstacles:
        ax.add_patch(
            matplotlib.patches.Rectangle((x0, y0), x1 - x0, y1 - y0, fc=_rgb(OBSTACLE_COLOR), zorder=3)
        )
    ax.add_patch(
        matplotlib.patches.Rectangle((-half, -half), 2 * half, 2 * half, fill=False, lw=2.5, ec="k", zorder=4)
    )
    for k, (lx, ly) in enumerate(world.landmarks):
        ax.add_patch(
            matplotlib.patches.Circle((lx, ly), world.landmark_radius, fc=_rgb(LOWER_COLORS[k]), zorder=4)
        )
    extent = float(np.max(np.abs(world.landmarks))) + world.landmark_radius + 0.05
    ax.set_xlim(-extent, extent)
    ax.set_ylim(-extent, extent)
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])


#: Rotations in place have no segment to colour: each is a dot at its position, rotate right the larger.
ROTATION_DOTS = {0: 5.0, 4: 2.6}


def draw_path(ax, traj, reached, name=""):
    """One path, each step's segment in its action's colour (rotations in place as dots); a start circle
    with a heading arrow, an end star (goal reached) or cross, and ``name`` written at both ends."""
    x, y, actions = traj["x"], traj["y"], traj["action"]
    if x.size > 1:
        segments = np.stack([np.column_stack([x[:-1], y[:-1]]), np.column_stack([x[1:], y[1:]])], axis=1)
        colors = [ACTION_COLORS[a] if 0 <= a < len(ACTION_COLORS) else "gray" for a in actions[:-1]]
        ax.add_collection(
            matplotlib.collections.LineCollection(segments, colors=colors, lw=2.2, zorder=6, capstyle="round")
        )
    for action, size in ROTATION_DOTS.items():
        at = actions == action
        ax.plot(x[at], y[at], "o", ms=size, mfc=ACTION_COLORS[action], mec="none", ls="", zorder=6.5)
    ax.plot(x[0], y[0], "o", ms=8, mfc="white", mec="k", zorder=7)
    ax.annotate(
        "",
        xy=(x[0] + 0.16 * math.cos(traj["heading"][0]), y[0] + 0.16 * math.sin(traj["heading"][0])),
        xytext=(x[0], y[0]),
        arrowprops={"arrowstyle": "->", "lw": 1.2, "color": "k"},
        zorder=7,
    )
    if reached:
        ax.plot(x[-1], y[-1], "*", ms=14, mfc="gold", mec="k", zorder=8)
    else:
        ax.plot(x[-1], y[-1], "X", ms=10, mfc="k", mec="white", zorder=8)
    if name:
        box = {"boxstyle": "round,pad=0.15", "fc": "white", "ec": "0.5", "alpha": 0.85}
        ax.text(x[0] + 0.07, y[0], name, fontsize=8, va="center", zorder=9, bbox=box)
        ax.annotate(
            f"{name} end",
            (x[-1], y[-1]),
            xytext=(0.0, -14.0 if y[-1] > 0 else 14.0),
            textcoords="offset points",
            ha="center",
            va="center",
            fontsize=8,
            zorder=9,
            bbox=box,
        )


def plot_figure8(panels, path):
    """``panels``: list of (title, world, [(case, traj, reached, steps)])."""
    with matplotlib.rc_context(STYLE):
        fig = Figure(figsize=(5.6 * len(panels), 6.4), layout="constrained")
        axes = fig.subplots(1, len(panels), squeeze=False)[0]
        for ax, (title, world, paths) in zip(axes, panels, strict=True):
            draw_arena(ax, world)
            lines = []
            for case, traj, reached, steps in paths:
                draw_path(ax, traj, reached, case)
                lines.append(f"{case}: {'reached' if reached else 'not reached'}, {steps} steps")
            ax.set_title(title + "\n" + "; ".join(lines), fontsize=10)
        handles = [
            matplotlib.lines.Line2D([], [], color=c, lw=3, marker="o" if a in ROTATION_DOTS else "", ms=6)
            for a, c in enumerate(ACTION_COLORS)
        ]
        labels = [f"{name} (in place: dot)" if a in ROTATION_DOTS else name for a, name in enumerate(ACTIONS)]
        handles += [
            matplotlib.lines.Line2D([], [], ls="", marker="o", ms=8, mfc="white", mec="k"),
            matplotlib.lines.Line2D([], [], ls="", marker="*", ms=13, mfc="gold", mec="k"),
            matplotlib.lines.Line2D([], [], ls="", marker="X", ms=9, mfc="k", mec="white"),
        ]
        labels += ["start (arrow: heading)", "goal reached", "end, goal not reached"]
        fig.legend(handles, labels, loc="outside lower center", ncol=4, frameon=False)
        fig.suptitle("Figure 8: learned paths S->NE and N->SW, coloured by the action taken")
        save_figure(fig, path, DPI)
    return path


# --- the section -------------------------------------------------------------------------------------------
def no_trajectories(runs, figure):
    """The section of a figure that has no robot trajectories to show, or ``None`` when it has some."""
    title = TITLES
    robot = [r for r in robot_runs(runs) if r.method in FIGURE_METHODS]
    if not robot_runs(runs):
        return section(title[figure], skipped=f"no robot runs: Figure {figure} not drawn")
    if chosen_runs(runs):
        return None
    if not robot:
        text = [f"Figure {figure} not drawn: no FERL or scaled FERL robot runs in these results."]
    else:
        text = [
            f"Figure {figure} not drawn: none of the {len(robot)} FERL and scaled FERL robot runs has "
            f"{results.TRAJECTORIES_FILE} (the learned paths that ferl.experiments.train records at the end "
            "of a robot run that did not diverge; runs written before that was recorded, or synthetic runs, "
            "have none)."
        ]
    return section(title[figure], text)


def figure8_section(runs, figure_dir):
    if (empty := no_trajectories(runs, 8)) is not None:
        return empty
    title = TITLES[8]
    chosen = chosen_runs(runs)
    panels, rows, stats = [], [], {}
    for method in FIGURE_METHODS:
        if method not in chosen:
            continue
        run, traj = chosen[method]
        paths = []
        for case in [c for c in CASES if c in traj] + [c for c in traj if c not in CASES]:
            reached, steps = case_outcome(run, case, traj[case])
            paths.append((case, traj[case], reached, steps))
            counts = action_counts(traj[case])
            shares = [pct(c / counts.sum()) if counts.sum() else "—" for c in counts]
            rows.append([label(method), run.name, str(n_goals(run)), case, "yes" if reached else "no"])
            rows[-1] += [str(steps), *shares]
        panels.append((f"{label(method)}: {run_caption(run, traj)}", world_of(run), paths))
        both = set(CASES) <= set(traj)
        stats[method] = {
            "reached": sum(p[2] for p in paths),
            "n": len(paths),
            "js": js_distance(*(action_counts(traj[c]) for c in CASES)) if both else math.nan,
            "agree": corresponding_agreement(traj[CASES[0]], traj[CASES[1]]) if both else (math.nan, 0),
            "ne_share": later_share(traj["S->NE"], PAPER_NE_ACTIONS) if "S->NE" in traj else math.nan,
        }
    figure = plot_figure8(panels, Path(figure_dir) / "figure8.png") if figure_dir else None
    info = {
        "caption": "Greedy paths of the shown runs: outcome (run.json `evaluation`) and share of each action",
        "headers": ["method", "run", "goals", "case", "reached", "steps", *ACTIONS],
        "rows": rows,
    }
    comp = []
    for method, st in stats.items():
        comp.append(
            comparison(
                f"{label(method)}: paths that reach their goal",
                "all (the paths of Figure 8 reach NE and SW)",
                f"{st['reached']} of {st['n']}",
                pv.MATCHES if st["reached"] == st["n"] else "differs: a learned path does not reach its goal",
                "3.2",
            )
        )
    # The action comparisons read the paper's paths, which reach their goals; say when ours do not.
    caveat = "" if all(st["reached"] == st["n"] for st in stats.values()) else " (not every path reaches)"
    if "ferl" in stats and math.isfinite(stats["ferl"]["ne_share"]):
        share = stats["ferl"]["ne_share"]
        comp.append(
            comparison(
                f"FERL S->NE after its first {INITIAL_PART:.0%}: share of curve right + rotate left",
                "≈ 100% ('only executed the curve right and the rotate left actions')",
                pct(share),
                pv.MATCHES + caveat if share >= ONLY_SHARE else "differs: other actions too",
                "3.2",
            )
        )
    if len(stats) == 2:
        f, s = stats["ferl"]["js"], stats["scaled-ferl"]["js"]
        if math.isfinite(f) and math.isfinite(s):
            comp.append(
                comparison(
                    "Jensen-Shannon distance between the action histograms of S->NE and N->SW",
                    "FERL > scaled FERL (separate vs similar actions for the two goals)",
                    f"FERL {f:.2f} vs scaled FERL {s:.2f}",
                    pv.MATCHES + caveat if f > s else "differs: FERL's paths are not more different",
                    "3.2",
                )
            )
        (fa, fn), (sa, sn) = stats["ferl"]["agree"], stats["scaled-ferl"]["agree"]
        if math.isfinite(fa) and math.isfinite(sa):
            v = pv.MATCHES + caveat if sa > fa else "differs: scaled FERL does not agree more"
            ours = f"scaled FERL {pct(sa)} of {sn} matched steps vs FERL {pct(fa)} of {fn}"
        else:
            v = "no corresponding positions in a method's paths"
            ours = f"matched steps: FERL {fn}, scaled FERL {sn}"
        comp.append(
            comparison(
                "same action at corresponding positions (N->SW rotated 180°)",
                "scaled FERL > FERL ('similar actions in corresponding positions')",
                ours,
                v,
                "3.2",
            )
        )
    text = [
        "Greedy policy argmax_a Q(s, a) from the centre of the south starting area to the NE goal and from "
        "the centre of the north starting area to the SW goal, both starting facing the outer wall, as "
        "recorded at the end of learning (trajectories.parquet). Segment colour = action taken at its "
        "start: red rotate right, green curve right, blue go straight, yellow curve left, cyan rotate left "
        "(the paper's colour coding). Purple: obstacles; dashed quarter circles: goal areas (shaded: the "
        "run's goal set); dotted: starting areas; circles outside: landmarks in their lower colours (SW red, "
        "SE green, NE blue, NW black).",
        "Shown per method: the first run by seed of the 2-goal experiment (else of another goal setting "
        "whose trajectories hold both cases, named in the panel title).",
        "Jensen-Shannon distance (base 2: 0 = same action mix, 1 = disjoint actions) between the action "
        "histograms of the two paths. Corresponding positions: the N->SW path rotated by 180° about the "
        f"arena centre (which maps the north start onto the south one and SW onto NE); a step is matched to "
        f"the nearest step of the other path within {MATCH_RADIUS} m and {math.degrees(MATCH_HEADING):.0f}° "
        f"of heading. 'Only' curve right and rotate left = at least {ONLY_SHARE:.0%} of the steps after the "
        f"path's first {INITIAL_PART:.0%} (the paper's 'after the initial part').",
    ]
    missing = [label(m) for m in FIGURE_METHODS if m not in chosen]
    if missing:
        text.append(f"No robot trajectories of {', '.join(missing)}: its panel is left out.")
    tables = [info] + ([comparison_table("Figure 8 against the paper", comp)] if comp else [])
    return section(title, text, figure, tables)
