"""Figure 5 of the digit floor task: the learned Q-values of scaled FERL along the path to the goal, by
action type (optimal, into a wall, away from the goal, negatively rewarded), against the optimal values
(section 3.1).
"""

from __future__ import annotations

import math
from collections import defaultdict
from pathlib import Path

import matplotlib
import matplotlib.lines
import numpy as np
from matplotlib.figure import Figure

from ferl.analysis import paper_values as pv
from ferl.analysis.figure4 import schedule_label
from ferl.analysis.report_parts import (
    DPI,
    STYLE,
    comparison,
    comparison_table,
    grid_runs,
    group,
    save_figure,
    section,
)
from ferl.envs.digit_floor import GOAL_DIGIT, N_ACTIONS, OPTIMAL_ACTION, STEPS_TO_GOAL, neighbour

#: "almost perfect Q-values for the optimal actions": largest error of a state's mean Q below this.
ALMOST_PERFECT = 0.05
ACTION_TYPES = ("optimal", "wall", "away", "negative")
TYPE_COLORS = {"optimal": "red", "wall": "blue", "away": "purple", "negative": "black"}
TYPE_LABELS = {
    "optimal": "optimal",
    "wall": "into a wall",
    "away": "away from the goal",
    "negative": "negatively rewarded (enters 5 early)",
}


# --- action types and Q-values ------------------------------------------------------------------------------
def action_type(digit, action):
    """optimal / wall (stays put) / negative (enters 5 prematurely) / away (to another state)."""
    target = neighbour(digit, action)
    if action == OPTIMAL_ACTION[digit]:
        return "optimal"
    if target == digit:
        return "wall"
    if target == GOAL_DIGIT:
        return "negative"
    return "away"


def optimal_q(digit, kind, gamma):
    """Q* of an action type: gamma^(t-1), gamma^t, gamma^(t+1) or the premature reward (-0.01)."""
    if kind == "negative":
        return pv.PREMATURE_REWARD.value
    return gamma ** (STEPS_TO_GOAL[digit] + pv.OPTIMAL_Q.value[kind])


def q_value_stats(stored_runs):
    """{(digit, type): (mean, std, n)} of Q over all images, runs and actions of the type."""
    samples = defaultdict(list)
    for stored in stored_runs:
        images = stored.env.unwrapped.images
        for digit in pv.PATH.value:
            for image in images[digit - 1]:
                q = stored.approximator.values(image)
                for a in range(N_ACTIONS):
                    samples[(digit, action_type(digit, a))].append(float(q[a]))
    return {k: (float(np.mean(v)), float(np.std(v)), len(v)) for k, v in samples.items()}


def _in_order(stats, digit):
    chain = [stats[(digit, k)][0] for k in ACTION_TYPES if (digit, k) in stats]
    return all(a > b for a, b in zip(chain, chain[1:], strict=False))


def plot_figure5(panels, gamma, path):
    """``panels``: list of (schedule, n_runs, stats)."""
    path_digits = pv.PATH.value
    x = np.arange(len(path_digits))
    offsets = dict(zip(ACTION_TYPES, (-0.18, -0.06, 0.06, 0.18), strict=True))
    with matplotlib.rc_context(STYLE):
        wide = len(panels) > 1  # one panel (a quick study) is too narrow for the title and legend on a line
        fig = Figure(figsize=(4.8 * len(panels) if wide else 6.4, 4.4 if wide else 4.9), layout="constrained")
        axes = fig.subplots(1, len(panels), sharey=True, squeeze=False)[0]
        for ax, (schedule, n_runs, stats) in zip(axes, panels, strict=True):
            for kind in ACTION_TYPES:
                idx = [i for i, d in enumerate(path_digits) if (d, kind) in stats]
                vals = np.array([stats[(path_digits[i], kind)][:2] for i in idx])
                if kind == "negative":
                    for i in idx:
                        ax.hlines(
                            optimal_q(path_digits[i], kind, gamma),
                            i - 0.3,
                            i + 0.3,
                            colors="black",
                            linestyles="--",
                            lw=1,
                        )
                else:
                    ax.plot(
                        x[idx],
                        [optimal_q(path_digits[i], kind, gamma) for i in idx],
                        "--",
                        color=TYPE_COLORS[kind],
                        lw=1,
                    )
                ax.errorbar(
                    x[idx] + offsets[kind],
                    vals[:, 0],
                    yerr=vals[:, 1],
                    fmt="o",
                    ms=5,
                    capsize=3,
                    color=TYPE_COLORS[kind],
                    label=TYPE_LABELS[kind],
                )
            ax.set_xticks(x, [str(d) for d in path_digits])
            ax.set_xlabel("state (along the path to the goal)")
            ax.set_title(f"{schedule_label(schedule)} ({n_runs} runs)")
            ax.grid(alpha=0.3)
        axes[0].set_ylabel("learned Q-value (scaled FERL)")
        handles, labels = axes[0].get_legend_handles_labels()
        handles.append(matplotlib.lines.Line2D([], [], color="gray", ls="--"))
        labels.append("optimal Q-value of the type")
        fig.legend(handles, labels, loc="outside lower center", ncol=5 if wide else 2, frameon=False)
        title = "Figure 5: learned Q-values, mean ± std over images and runs; dashed: optimal values"
        fig.suptitle(title if wide else title.replace("; ", ";\n"))
        save_figure(fig, path, DPI)
    return path


def figure5_section(runs, figure_dir):
    title = "Figure 5: learned Q-values of scaled FERL"
    groups = group([r for r in grid_runs(runs) if r.method == "scaled-ferl"], lambda r: r.schedule)
    present = [s for s in pv.FIG5_SCHEDULES.value if s in groups]
    if not present:
        return section(
            title,
            skipped="no scaled FERL gridworld runs at the Figure 5 schedules "
            "(τ0/τk = 0.5/0.01, 1/0.001, 2/0.0005)",
        )
    panels, comp, gammas, dropped = [], [], set(), 0
    for s in present:
        usable = [r for r in groups[s] if not r.summary.get("diverged")]
        dropped += len(groups[s]) - len(usable)
        steps = np.array([r.summary.get("final_mean_steps", math.nan) for r in groups[s]], dtype=float)
        steps = steps[np.isfinite(steps)]  # a run that diverged before its first episode has none
        paper = pv.FINAL_STEPS.value[s]
        se = float(np.std(steps, ddof=1) / math.sqrt(steps.size)) if steps.size > 1 else math.nan
        mean = float(steps.mean()) if steps.size else math.nan
        comp.append(
            comparison(
                f"{schedule_label(s)}: steps to goal, final 100 episodes",
                f"{paper:g}",
                f"{mean:.1f} ± {steps.std():.1f}" if steps.size else "—",
                pv.verdict(paper, mean, pv.steps_tolerance(paper, se)),
                "3.1",
            )
        )
        if not usable:
            continue
        stats = q_value_stats([r.load() for r in usable])
        gammas.update(r.config["gamma"] for r in usable)
        panels.append((s, len(usable), stats))
        n_order = sum(_in_order(stats, d) for d in pv.PATH.value)
        n_paper = pv.Q_ORDER.value[s]
        fast = n_paper < len(pv.PATH.value)
        want = "fewer than 8 (several states in the wrong order)" if fast else "8 (clear separation)"
        ok = n_order < 8 if fast else n_order == 8
        comp.append(
            comparison(
                f"{schedule_label(s)}: states with mean Q in the optimal order",
                want,
                f"{n_order} of 8",
                pv.MATCHES if ok else "differs",
                "3.1",
            )
        )
        if fast:
            gamma = usable[0].config["gamma"]
            err = max(abs(stats[(d, "optimal")][0] - optimal_q(d, "optimal", gamma)) for d in pv.PATH.value)
            comp.append(
                comparison(
                    f"{schedule_label(s)}: max |Q(optimal) − γ^(t−1)|",
                    "≈ 0 ('almost perfect')",
                    f"{err:.3f}",
                    pv.MATCHES if err < ALMOST_PERFECT else "larger than the paper",
                    "3.1",
                )
            )
    gamma = sorted(gammas)[0] if gammas else 0.96
    figure = plot_figure5(panels, gamma, Path(figure_dir) / "figure5.png") if figure_dir and panels else None
    text = [
        "Q-values at the end of learning for every image of every state on the path 1-2-3-6-9-8-7-4, mean ± "
        "std over all 20 images, all runs and all actions of a type. Types come from the floor's dynamics: "
        "optimal = the optimal action; wall = the move leaves the agent in place; negative = enters 5 from "
        "2, 6 or 8; away = any other move (one step further from the goal).",
        f"Dashed: Q* = γ^(t−1) (optimal), γ^t (wall), γ^(t+1) (away), −0.01 (negative), t = steps to goal, "
        f"γ = {gamma:g}. The paper's text gives τ0 = 0.01 for the left panel; read as 0.5.",
        "Order check: a state is in order when mean Q(optimal) > Q(wall) > Q(away) > Q(negative) for the "
        f"types it has. 'Almost perfect' = every state's mean Q(optimal) within {ALMOST_PERFECT} of "
        "γ^(t−1). Steps match within max(10%, two standard errors).",
    ]
    if missing := [schedule_label(s) for s in pv.FIG5_SCHEDULES.value if s not in groups]:
        text.append("Not in these results: " + "; ".join(missing) + ".")
    if dropped:
        text.append(f"{dropped} diverged runs are left out of the Q-values.")
    return section(title, text, figure, [comparison_table("Figure 5 against the paper", comp)])
