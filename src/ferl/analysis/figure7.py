"""Figure 7 of the robot navigation task and its table: final steps, Welch t-tests, failed runs (section 3.2).

Runs are grouped by method and goal setting (``config.env_kwargs["n_goals"]``, 4 when absent:
:func:`ferl.analysis.report_parts.n_goals`). The final performance of a run is its mean steps to goal over
its last 100 episodes.

Failed run: the paper's criterion, "failed to learn to navigate to the goal for at least one starting area
and one goal area", as ``ferl.evaluation.visual_navigation`` reads it off the final learning episodes and
records it in ``run.json`` (``success`` / ``failed_pairs``). Runs written before that field existed fall
back to a threshold: final-100 mean steps above ``FAIL_FACTOR`` x the median of scaled FERL's runs at the
same goal setting, capped at half the 2000-step limit (a run that misses one of the 16 start-area/goal pairs
adds about 2000/16 = 125 steps to its mean).
"""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib
import matplotlib.ticker
import numpy as np
from matplotlib.figure import Figure
from scipy import stats

from ferl.analysis import paper_values as pv
from ferl.analysis import report_parts
from ferl.analysis.report_parts import (
    DPI,
    STYLE,
    block_matrix,
    comparison,
    comparison_table,
    episode_axis,
    group,
    label,
    method_color,
    method_key,
    n_goals,
    ordered_methods,
    robot_runs,
    save_figure,
    section,
)

METHOD_COLORS = report_parts.METHOD_COLORS
FAIL_FACTOR = 3.0
FINAL_EPISODES = 100


def final_steps(run, last=FINAL_EPISODES):
    """Mean steps over the run's last ``last`` episodes."""
    steps = np.asarray(run.column("steps"), dtype=float)
    return float(steps[-last:].mean()) if steps.size else math.nan


def welch(a, b):
    """Welch's t-test (unequal variances) of ``a`` against ``b``: (t, p); NaN with fewer than 2 each."""
    if len(a) < 2 or len(b) < 2:
        return math.nan, math.nan
    res = stats.ttest_ind(a, b, equal_var=False)
    return float(res.statistic), float(res.pvalue)


def failure_threshold(scaled_finals, max_steps=pv.ROBOT_MAX_STEPS.value):
    cap = max_steps / 2
    if len(scaled_finals) == 0:
        return cap
    return min(FAIL_FACTOR * float(np.median(scaled_finals)), cap)


def run_failed(run, final, limit):
    """The run's recorded outcome (``failed_pairs`` in run.json), else the final-steps threshold."""
    if "failed_pairs" in run.summary:
        return bool(run.summary["failed_pairs"])
    return bool(final > limit)


LOG_TICKS = (10, 20, 50, 100, 200, 500, 1000, 2000)


def _goals_label(g):
    return f"{g} goal{'s' if g != 1 else ''}"


def _curves(ax, groups, g, methods, block):
    for m in methods:
        if (m, g) not in groups:
            continue
        mat = block_matrix(groups[(m, g)], "steps", block)
        x = (np.arange(mat.shape[1]) + 1) * block
        color = method_color(m)
        ax.plot(
            x,
            np.nanmean(mat, axis=0),
            color=color,
            lw=1.6,
            marker="o" if mat.shape[1] < 3 else None,  # a curve of one or two blocks is a point or two
            label=f"{label(m)} (n={mat.shape[0]})",
        )
        low, high = np.nanpercentile(mat, [25, 75], axis=0)
        ax.fill_between(x, low, high, color=color, alpha=0.15, lw=0)
    ax.set_yscale("log")
    ax.yaxis.set_major_locator(matplotlib.ticker.FixedLocator(LOG_TICKS))
    ax.yaxis.set_major_formatter(matplotlib.ticker.ScalarFormatter())
    ax.yaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
    episode_axis(ax)
    ax.set_title(_goals_label(g))
    ax.grid(alpha=0.3)
    ax.legend(loc="upper right", framealpha=0.85)


def panel_grid(n):
    """``(rows, columns)`` of the learning-curve panels for ``n`` goal settings: one panel per setting with
    data and no empty cell (1: 1 x 1, 2: 1 x 2, 3: 1 x 3, 4: 2 x 2, more: rows of 3)."""
    if n == 4:
        return 2, 2
    columns = min(n, 3)
    return math.ceil(n / columns), columns


def plot_figure7(groups, finals, path, block=100):
    """Draw Figure 7 (:func:`draw_figure7`) into the PNG ``path``; returns ``path``."""
    with matplotlib.rc_context(STYLE):
        save_figure(draw_figure7(groups, finals, block), path, DPI)
    return path


def draw_figure7(groups, finals, block=100):
    """Figure 7 as a matplotlib ``Figure``: a learning-curve panel per goal setting, beside the final bars."""
    goals = sorted({g for _, g in groups})
    methods = ordered_methods(m for m, _ in groups)
    rows, columns = panel_grid(len(goals))
    with matplotlib.rc_context(STYLE):
        fig = Figure(figsize=(4.6 * columns + 4.8, 3.2 * rows + 1.3), layout="constrained")
        left, right = fig.subfigures(1, 2, width_ratios=(4.6 * columns, 4.8))
        grid = left.subplots(rows, columns, sharey=True, squeeze=False)
        axes = grid.ravel()
        for ax in axes[len(goals) :]:  # only when the settings do not fill the last row (5 or more)
            ax.remove()
        for ax, g in zip(axes, goals, strict=False):
            _curves(ax, groups, g, methods, block)
            ax.set_xlabel("episode")
        for ax in grid[:, 0]:
            ax.set_ylabel(f"steps to goal per {block} episodes")
        bar = right.subplots()
        width = 0.8 / len(methods)
        for i, m in enumerate(methods):
            xs = [j + (i - (len(methods) - 1) / 2) * width for j, g in enumerate(goals) if (m, g) in finals]
            vals = [finals[(m, g)] for g in goals if (m, g) in finals]
            bar.bar(
                xs,
                [np.mean(v) for v in vals],
                width,
                yerr=[np.std(v) for v in vals],
                capsize=3,
                color=method_color(m),
                label=label(m),
            )
        bar.set_xticks(range(len(goals)), [str(g) for g in goals])
        bar.set_xlabel("number of goals")
        bar.set_ylabel(f"steps to goal, final {FINAL_EPISODES} episodes")
        bar.set_title("final performance (mean ± std over runs)")
        bar.grid(alpha=0.3, axis="y")
        bar.legend(framealpha=0.85, loc="upper left")
        fig.suptitle(
            "Figure 7: robot navigation, steps to goal (mean over runs, shaded: interquartile range)"
        )
    return fig


def _p_text(p):
    return "—" if not math.isfinite(p) else (f"{p:.1e}" if p < 0.001 else f"{p:.3f}")


def welch_rows(groups, finals):
    """Welch t-tests of scaled FERL against each other method per goal setting, as comparison rows."""
    rows = []
    for m, g in groups:
        if m == "scaled-ferl" or m not in pv.METHODS or ("scaled-ferl", g) not in finals:
            continue  # the paper's claims are about its own methods; the others: the extended comparison
        base, other = finals[("scaled-ferl", g)], finals[(m, g)]
        t, p = welch(base, other)
        better = np.mean(base) < np.mean(other)
        ours = (
            f"t = {t:.2f}, p = {_p_text(p)} ({'scaled FERL fewer steps' if better else 'scaled FERL more'})"
        )
        significant = bool(p < pv.ROBOT_P_VALUE.value)
        if not math.isfinite(p):
            paper, v = "—", "no test (fewer than 2 runs)"
        elif (m, g) in pv.ROBOT_NOT_SIGNIFICANT:
            paper = "very similar to scaled FERL"
            v = "differs: significant at p < 0.001" if significant else pv.MATCHES
        else:
            paper = "scaled FERL better, p < 0.001"
            v = (
                pv.MATCHES
                if significant and better
                else (
                    "differs: scaled FERL worse" if significant else "differs: not significant at p < 0.001"
                )
            )
        quantity = f"{_goals_label(g)}: scaled FERL vs {label(m)}"
        rows.append((g, comparison(quantity, paper, ours, v, "3.2")))
    return [row for _, row in sorted(rows, key=lambda r: r[0])]


def figure7_section(runs, figure_dir, block=100):
    title = "Figure 7: robot navigation, steps to goal"
    robot = robot_runs(runs)
    if not robot:
        return section(title, skipped="no robot runs: Figure 7 not drawn")
    everything = group(robot, lambda r: (r.method, n_goals(r)))
    # A diverged run stopped at its first NaN: its few episodes are no final steps, and it failed.
    diverged = {k: sum(bool(r.summary.get("diverged")) for r in v) for k, v in everything.items()}
    groups = {
        k: [r for r in v if r.n_episodes and not r.summary.get("diverged")] for k, v in everything.items()
    }
    groups = {k: v for k, v in groups.items() if v}
    if not groups:
        return section(title, skipped="no robot run has any episode: Figure 7 not drawn")
    finals = {k: [final_steps(r) for r in v] for k, v in groups.items()}
    figure = plot_figure7(groups, finals, Path(figure_dir) / "figure7.png", block) if figure_dir else None
    info_rows, fail_rows = [], []
    for m, g in sorted(groups, key=lambda k: (k[1], method_key(k[0]))):
        vals = np.array(finals[(m, g)])
        limit = failure_threshold(finals.get(("scaled-ferl", g), []))
        failed = diverged[(m, g)] + sum(
            run_failed(r, v, limit) for r, v in zip(groups[(m, g)], vals, strict=True)
        )
        total = len(everything[(m, g)])
        info_rows.append(
            [
                str(g),
                label(m),
                str(total),
                f"{vals.mean():.1f}",
                f"{vals.std():.1f}",
                f"{limit:.0f}",
                f"{failed}/{total}",
                str(diverged[(m, g)]),
            ]
        )
        paper = pv.ROBOT_FAILED_RUNS.value.get((m, g))
        if paper is not None:
            n_paper = pv.ROBOT_RUNS.value
            rate = paper / n_paper
            v = pv.verdict(rate, failed / total, pv.rate_tolerance(rate, total))
            fail_rows.append(
                comparison(
                    f"{_goals_label(g)}, {label(m)}: failed runs",
                    f"{paper}/{n_paper}",
                    f"{failed}/{total}",
                    v,
                    "3.2",
                )
            )
    info = {
        "caption": f"Final {FINAL_EPISODES} episodes per run: mean and std over runs",
        "headers": ["goals", "method", "runs", "mean steps", "std", "fail above", "failed", "diverged"],
        "rows": info_rows,
    }
    text = [
        "Left panels: mean over runs of the steps to goal in blocks of 100 episodes (log scale; band: "
        "interquartile range across runs). Right: mean ± std over runs of each run's final-100-episode mean. "
        "Runs that diverged (stopped at a NaN or infinite Q) are left out of both and counted as failed.",
        "Welch t-tests (unequal variances) on the per-run final-100 means, scaled FERL against each method.",
        "A run failed when, in its final 10% of learning episodes (at least 100), more than half of the "
        "episodes of some (starting area, goal) pair ran out of time (run.json `failed_pairs`); runs without "
        f"that record: final-100 mean steps above {FAIL_FACTOR:g}x the median of scaled FERL's runs at the "
        f"same goal setting, capped at half the {pv.ROBOT_MAX_STEPS.value}-step limit.",
        "The paper's zero counts for scaled FERL (all settings) and for FERL at 1 goal are read from "
        "'converged ... in all simulation runs' and 'only failed in one simulation run, in the experiment "
        "with two goals'; the paper gives no NNRL counts below 4 goals.",
    ]
    tables = [info, comparison_table("Figure 7 against the paper", welch_rows(groups, finals) + fail_rows)]
    return section(title, text, figure, tables)
