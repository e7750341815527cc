"""Figure 4 of the digit floor task (learning curves per exploration schedule) and the success rates of
section 3.1, with the helpers that name and order the schedules ``(tau0, tauk)``.

Builders take the finished runs and a folder for the PNG and return a section dict
(:mod:`ferl.analysis.report_parts`).
"""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib
import numpy as np
from matplotlib.figure import Figure

from ferl import tasks
from ferl.analysis import paper_values as pv
from ferl.analysis.report_parts import (
    DPI,
    STYLE,
    block_matrix,
    comparison,
    comparison_table,
    episode_axis,
    grid_runs,
    group,
    label,
    lengths,
    ordered_methods,
    pct,
    save_figure,
    section,
)

TAU0_COLORS = {0.5: "tab:red", 1.0: "tab:green", 2.0: "tab:blue"}
TAUK_STYLES = {0.01: "-", 0.001: "--", 0.0005: ":"}
#: "close to the maximum reward of 1" (Figure 4): final-100 average reward, mean over runs, at least this.
CONVERGED_REWARD = 0.9
#: "reached close to 1" in the fastest schedule's curve: a 100-episode block mean at least this.
CLOSE_TO_ONE = 0.95
#: Episode counts (2500, 5250) match when within this fraction of the paper's.
EPISODE_TOLERANCE = 0.2


# --- schedules ----------------------------------------------------------------------------------------------
def schedule_label(schedule):
    """'τ0 = 0.5, τk = 0.01' (``ferl.tasks``: the digit floor's setting in words)."""
    return tasks.task("gridworld").setting_label(schedule)


def schedule_key(schedule):
    """The paper's order: tau0 ascending, then tauk descending (0.01, 0.001, 0.0005)."""
    return tasks.task("gridworld").setting_order(schedule)


def short_schedules(schedules, limit=4, among=()):
    """'0.5/0.01; 1/0.001' (tau0/tauk); past ``limit`` 'all but ...' of ``among``, or a count."""
    schedules = sorted(schedules, key=schedule_key)
    if not schedules:
        return "none"
    if len(schedules) > limit:
        rest = [s for s in among if s not in schedules]
        if among and set(schedules) <= set(among):
            return "all" if not rest else "all but " + short_schedules(rest, limit)
        return f"{len(schedules)} schedules"
    return "; ".join(f"{t0:g}/{tk:g}" for t0, tk in schedules)


# --- success rates (section 3.1) ----------------------------------------------------------------------------
def success_rates(runs):
    """{(method, schedule): (successful runs, runs)} from each run.json's ``success``."""
    groups = group(grid_runs(runs), lambda r: (r.method, r.schedule))
    return {k: (sum(bool(r.summary.get("success")) for r in v), len(v)) for k, v in groups.items()}


def _rate_cell(rate):
    return "—" if rate is None else f"{rate[0]}/{rate[1]} ({pct(rate[0] / rate[1])})"


def _best_and_mean(rates, method):
    per = {s: k / n for (m, s), (k, n) in rates.items() if m == method}
    best = max(per.values())
    return best, [s for s, r in per.items() if r == best], float(np.mean(list(per.values()))), per


def success_section(runs, figure_dir=None):
    title = "Success rates (section 3.1)"
    rates = success_rates(runs)
    if not rates:
        return section(title, skipped="no gridworld runs: no success rates")
    methods = ordered_methods(r.method for r in grid_runs(runs))
    schedules = sorted({s for _, s in rates}, key=schedule_key)
    headers = ["τ0", "τk"] + [f"{label(m)} ferl" for m in methods] + ["scaled FERL paper"]
    rows = []
    for s in schedules:
        cells = [_rate_cell(rates.get((m, s))) for m in methods]
        rows.append([f"{s[0]:g}", f"{s[1]:g}", *cells, pct(pv.SCALED_FERL_SUCCESS.value.get(s))])
    info = {"caption": "Successful runs per method and schedule", "headers": headers, "rows": rows}
    comp = []
    for s in schedules:
        if ("scaled-ferl", s) in rates and s in pv.SCALED_FERL_SUCCESS.value:
            k, n = rates[("scaled-ferl", s)]
            paper = pv.SCALED_FERL_SUCCESS.value[s]
            v = pv.verdict(paper, k / n, pv.rate_tolerance(paper, n))
            comp.append(
                comparison(f"scaled FERL success, {schedule_label(s)}", pct(paper), pct(k / n), v, "3.1")
            )
    for m in methods:
        best, best_at, mean, per = _best_and_mean(rates, m)
        n_runs = sum(n for (mm, _), (_, n) in rates.items() if mm == m)
        n_best = min(rates[(m, s)][1] for s in best_at)
        where = short_schedules(best_at, 3, list(per))
        if m == "scaled-ferl":
            paper_per = [pv.SCALED_FERL_SUCCESS.value[s] for s in per if s in pv.SCALED_FERL_SUCCESS.value]
            if not paper_per:
                continue
            p_best, p_where, p_mean = max(paper_per), "8 of 9 schedules", float(np.mean(paper_per))
        elif m in pv.BEST_SUCCESS:
            p_best, p_sched = pv.BEST_SUCCESS[m].value
            p_where, p_mean = short_schedules([p_sched]), pv.MEAN_SUCCESS[m].value
        else:
            continue
        v = pv.verdict(p_best, best, pv.rate_tolerance(p_best, n_best))
        if m != "scaled-ferl" and p_sched not in best_at:
            v += " (best at another schedule)"
        comp.append(
            comparison(
                f"{label(m)} best success (at τ0/τk)",
                f"{pct(p_best)} ({p_where})",
                f"{pct(best)} ({where})",
                v,
                "3.1",
            )
        )
        if m != "scaled-ferl" and set(pv.SCHEDULES) - set(per):
            continue  # the paper gives this method's average over all 9 schedules only: not comparable
        v = pv.verdict(p_mean, mean, pv.rate_tolerance(p_mean, n_runs))
        comp.append(
            comparison(
                f"{label(m)} average success over {len(per)} of 9 schedules",
                pct(p_mean),
                pct(mean),
                v,
                "3.1",
            )
        )
    text = [
        "Successful learning (section 3.1): at the end of learning the greedy action argmax_a Q(s, a) is "
        "the optimal action for all 20 images of all 8 non-goal states (run.json `success`; a run that "
        "diverged counts as unsuccessful). The average is the mean of the per-schedule rates over the "
        "schedules present; for FERL and NNRL, whose average the paper gives over its 9 schedules only, it "
        "is compared when all 9 are present.",
        "A rate matches when it is within two binomial standard errors of the paper's (at least one run).",
    ]
    return section(title, text, tables=[info, comparison_table("Success rates against the paper", comp)])


# --- Figure 4 -----------------------------------------------------------------------------------------------
def plot_figure4(runs, path, block=100):
    groups = group(grid_runs(runs), lambda r: (r.method, r.schedule))
    methods = ordered_methods(r.method for r in grid_runs(runs))
    with matplotlib.rc_context(STYLE):
        columns = min(len(methods), 4)  # the paper's three in one row; more methods in rows of four
        rows = math.ceil(len(methods) / columns)
        fig = Figure(figsize=(4.6 * columns, 4.2 * rows + 0.4), layout="constrained")
        grid = fig.subplots(rows, columns, sharex=True, sharey=True, squeeze=False)
        axes = grid.ravel()[: len(methods)]
        for ax in grid.ravel()[len(methods) :]:
            ax.remove()
        legend = {}
        for ax, method in zip(axes, methods, strict=True):
            counts = set()
            for (m, s), members in groups.items():
                if m != method:
                    continue
                mat = block_matrix(members, "reward", block)
                x = (np.arange(mat.shape[1]) + 1) * block
                mean, std = np.nanmean(mat, axis=0), np.nanstd(mat, axis=0)
                color, style = TAU0_COLORS.get(s[0], "gray"), TAUK_STYLES.get(s[1], "-.")
                (line,) = ax.plot(x, mean, color=color, ls=style, lw=1.6)
                ax.fill_between(x, mean - std, mean + std, color=color, alpha=0.06, lw=0)
                legend.setdefault(s, line)
                counts.add(len(members))
            n = "/".join(str(c) for c in sorted(counts))
            ax.set_title(f"{label(method)} ({n} runs per schedule)")
            ax.set_xlabel("episode")
            episode_axis(ax)
            ax.set_ylim(-0.1, 1.1)
            ax.grid(alpha=0.3)
        for ax in grid[:, 0]:
            ax.set_ylabel(f"average reward per {block} episodes")
        keys = sorted(legend, key=schedule_key)
        fig.legend(
            [legend[k] for k in keys],
            [schedule_label(k) for k in keys],
            loc="outside lower center",
            ncol=min(len(keys), 5),
            frameon=False,
        )
        fig.suptitle("Figure 4: digit floor learning curves (mean over runs, shaded ±1 std)")
        save_figure(fig, path, DPI)
    return path


def _first_block(mean, ok, block):
    hit = np.flatnonzero(ok)
    return float((hit[0] + 1) * block) if hit.size else math.nan


def figure4_section(runs, figure_dir, block=100):
    title = "Figure 4: average reward per 100 episodes"
    grid = grid_runs(runs)
    if not grid:
        return section(title, skipped="no gridworld runs: Figure 4 not drawn")
    figure = plot_figure4(grid, Path(figure_dir) / "figure4.png", block) if figure_dir else None
    groups = group(grid, lambda r: (r.method, r.schedule))
    comp = []
    for m in ordered_methods(r.method for r in grid):
        present = [s for (mm, s) in groups if mm == m]
        final = {s: float(np.mean([r.summary["final_mean_reward"] for r in groups[(m, s)]])) for s in present}
        ours = [s for s in present if final[s] >= CONVERGED_REWARD]
        if m not in pv.CONVERGED_SCHEDULES:
            continue
        paper = [s for s in pv.CONVERGED_SCHEDULES[m].value if s in present]
        if set(ours) == set(paper):
            v = pv.MATCHES
        elif set(paper) < set(ours):
            v = "more schedules than the paper"
        elif set(ours) < set(paper):
            v = "fewer schedules than the paper"
        else:
            v = "different schedules"
        comp.append(
            comparison(
                f"{label(m)}: schedules (τ0/τk) converging close to 1, of {len(present)}",
                f"{len(paper)}: {short_schedules(paper, 3, present)}",
                f"{len(ours)}: {short_schedules(ours, 3, present)}",
                v,
                "3.1",
            )
        )
    fast = groups.get(("scaled-ferl", (0.5, 0.01)))
    if fast:
        mat = block_matrix(fast, "reward", block)
        mean = np.nanmean(mat, axis=0)
        close = _first_block(mean, mean >= CLOSE_TO_ONE, block)
        exact = np.all(mat == 1.0, axis=0)
        tail = np.flip(np.logical_and.accumulate(np.flip(exact)))  # exactly 1 from here to the end
        settled = _first_block(mean, tail, block) - block if tail.any() else math.nan
        for quantity, paper, ours in (
            (
                f"scaled FERL {schedule_label((0.5, 0.01))}: episodes to average reward ≥ {CLOSE_TO_ONE}",
                pv.CLOSE_TO_ONE_EPISODE.value,
                close,
            ),
            (
                "  … episodes until reward exactly 1 in every run to the end",
                pv.EXACTLY_ONE_EPISODE.value,
                settled,
            ),
        ):
            v = pv.verdict(paper, ours, EPISODE_TOLERANCE * paper)
            v = v.replace("higher", "later").replace("lower", "earlier")
            if not math.isfinite(ours):
                v = "not reached within the runs"
            comp.append(
                comparison(
                    quantity, f"about {paper:,}", "—" if not math.isfinite(ours) else f"{ours:,.0f}", v, "3.1"
                )
            )
    n_div = sum(bool(r.summary.get("diverged")) for r in grid)
    text = [
        "Mean over runs of the average reward in consecutive blocks of 100 episodes; the band is ±1 standard "
        "deviation across runs. Colour = τ0 (red 0.5, green 1, blue 2), line style = τk (solid 0.01, dashed "
        "0.001, dotted 0.0005), as in the paper.",
        f"Episodes per run: {lengths(grid)}; runs that diverged: {n_div} (a diverged run stops there). Each "
        "block averages the runs that reached it.",
        f"'Converging close to 1' = final-100-episode average reward, mean over runs, ≥ {CONVERGED_REWARD}; "
        f"episode counts match within {EPISODE_TOLERANCE:.0%}.",
    ]
    return section(
        title, text, figure, [comparison_table("Figure 4 against the paper", comp)] if comp else []
    )
