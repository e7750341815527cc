"""Figures 4, 5 and 6 of the digit floor task and the tables beside them (section 3.1 of the paper).

Every builder takes the finished runs (objects with ``task``, ``method``, ``schedule``, ``seed``, ``name``,
``summary``, ``n_episodes``, ``column(name)`` and ``load()``: :class:`ferl.analysis.report.Run`) and a
folder for the PNG (``None``: numbers only), and returns a section dict: ``title``, ``text``, ``figure``,
``tables``, ``skipped``. Tables are dicts ``caption``, ``headers``, ``rows``; comparison tables carry
``comparison``.
"""

from __future__ import annotations

import math
from collections import defaultdict
from pathlib import Path

import matplotlib
import matplotlib.lines
import matplotlib.ticker
import numpy as np
from matplotlib.figure import Figure

from ferl.analysis import paper_values as pv
from ferl.analysis.curves import block_means
from ferl.envs.digit_floor import GOAL_DIGIT, N_ACTIONS, OPTIMAL_ACTION, STEPS_TO_GOAL, neighbour

DPI = 110
STYLE = {"font.size": 11, "axes.titlesize": 12, "axes.labelsize": 11, "legend.fontsize": 9}
TAU0_COLORS = {0.5: "tab:red", 1.0: "tab:green", 2.0: "tab:blue"}
TAUK_STYLES = {0.01: "-", 0.001: "--", 0.0005: ":"}
COMPARISON_HEADERS = ["quantity", "paper", "ferl", "verdict", "paper §"]
#: "close to the maximum reward of 1" (Figure 4): final-100 average reward, mean over runs, at least this.
CONVERGED_REWARD = 0.9
#: "reached close to 1" in the fastest schedule's curve: a 100-episode block mean at least this.
CLOSE_TO_ONE = 0.95
#: Episode counts (2500, 5250) match when within this fraction of the paper's.
EPISODE_TOLERANCE = 0.2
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
#: A hidden node is silent when its largest activation over all 160 images is below this.
SILENT_THRESHOLD = 0.05
COLUMN_ORDER = tuple(d for _, digits in pv.FIG6_GROUPS.value for d in digits)  # 1, 2, 4, 3, 6, 8, 9, 7


# --- shared helpers ---------------------------------------------------------------------------------------
def schedule_label(schedule):
    return f"τ0 = {schedule[0]:g}, τk = {schedule[1]:g}"


def episode_axis(ax):
    """At most 6 ticks on the episode axis, thousands written as 10k."""
    ax.xaxis.set_major_locator(matplotlib.ticker.MaxNLocator(6, integer=True))
    ax.xaxis.set_major_formatter(
        matplotlib.ticker.FuncFormatter(lambda x, _: f"{x / 1000:g}k" if abs(x) >= 1000 else f"{x:g}")
    )


def schedule_key(schedule):
    """The paper's order: tau0 ascending, then tauk descending (0.01, 0.001, 0.0005)."""
    return (schedule[0], -schedule[1])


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


def pct(x):
    return "—" if x is None or not math.isfinite(x) else f"{100 * x:.0f}%"


def comparison(quantity, paper, ours, verdict, section):
    return [quantity, paper, ours, verdict, section]


def comparison_table(caption, rows):
    return {"caption": caption, "headers": COMPARISON_HEADERS, "rows": rows, "comparison": True}


def section(title, text=(), figure=None, tables=(), skipped=None):
    return {"title": title, "text": list(text), "figure": figure, "tables": list(tables), "skipped": skipped}


def group(runs, key):
    """Runs grouped by ``key(run)``, keys sorted, runs in each group sorted by seed then name."""
    out = defaultdict(list)
    for run in runs:
        out[key(run)].append(run)
    return {k: sorted(out[k], key=lambda r: (r.seed, r.name)) for k in sorted(out, key=str)}


def block_matrix(runs, column, block=100):
    """(n_runs, n_blocks) means of ``column`` over consecutive ``block`` episodes, one row per run.

    A run shorter than the longest (one that diverged and stopped) is padded with NaN, so each block's mean
    is over the runs that reached it.
    """
    curves = [block_means(run.column(column), block) for run in runs]
    n = max((c.size for c in curves), default=0)
    out = np.full((len(curves), n), np.nan)
    for i, curve in enumerate(curves):
        out[i, : curve.size] = curve
    return out


def grid_runs(runs):
    return [r for r in runs if r.task == "gridworld"]


def _methods(runs):
    present = {r.method for r in runs}
    return [m for m in pv.METHODS if m in present] + sorted(present - set(pv.METHODS))


def _label(method):
    return pv.METHOD_LABELS.get(method, method)


def _lengths(runs):
    counts = sorted({r.n_episodes for r in runs})
    return ", ".join(f"{c:,}" for c in counts)


# --- success rates (section 3.1) ---------------------------------------------------------------------------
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


def success_section(runs):
    title = "Success rates (section 3.1)"
    rates = success_rates(runs)
    if not rates:
        return section(title, skipped="no gridworld runs: no success rates")
    methods = _methods(grid_runs(runs))
    schedules = sorted({s for _, s in rates}, key=schedule_key)
    headers = ["τ0", "τk"] + [f"{_label(m)} ferl" for m in methods] + ["scaled FERL paper"]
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
                f"{_label(m)} best success (at τ0/τk)",
                f"{pct(p_best)} ({p_where})",
                f"{pct(best)} ({where})",
                v,
                "3.1",
            )
        )
        v = pv.verdict(p_mean, mean, pv.rate_tolerance(p_mean, n_runs))
        comp.append(
            comparison(
                f"{_label(m)} average success over {len(per)} of 9 schedules",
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
        "schedules present.",
        "A rate matches when it is within two binomial standard errors of the paper's (at least one run).",
    ]
    return section(title, text, tables=[info, comparison_table("Success rates against the paper", comp)])


# --- Figure 4 ----------------------------------------------------------------------------------------------
def plot_figure4(runs, path, block=100):
    groups = group(grid_runs(runs), lambda r: (r.method, r.schedule))
    methods = _methods(grid_runs(runs))
    with matplotlib.rc_context(STYLE):
        fig = Figure(figsize=(4.6 * len(methods), 4.6), layout="constrained")
        axes = fig.subplots(1, len(methods), sharex=True, sharey=True, squeeze=False)[0]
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
            ax.set_title(f"{_label(method)} ({n} runs per schedule)")
            ax.set_xlabel("episode")
            episode_axis(ax)
            ax.set_ylim(-0.1, 1.1)
            ax.grid(alpha=0.3)
        axes[0].set_ylabel(f"average reward per {block} episodes")
        keys = sorted(legend, key=schedule_key)
        fig.legend(
            [legend[k] for k in keys],
            [schedule_label(k) for k in keys],
            loc="outside lower center",
            ncol=min(len(keys), 5),
            frameon=False,
        )
        fig.suptitle("Figure 4: digit floor learning curves (mean over runs, shaded ±1 std)")
        fig.savefig(path, dpi=DPI)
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
    for m in _methods(grid):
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
                f"{_label(m)}: schedules (τ0/τk) converging close to 1, of {len(present)}",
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
        f"Episodes per run: {_lengths(grid)}; runs that diverged: {n_div} (a diverged run stops there). Each "
        "block averages the runs that reached it.",
        f"'Converging close to 1' = final-100-episode average reward, mean over runs, ≥ {CONVERGED_REWARD}; "
        f"episode counts match within {EPISODE_TOLERANCE:.0%}.",
    ]
    return section(
        title, text, figure, [comparison_table("Figure 4 against the paper", comp)] if comp else []
    )


# --- Figure 5 ----------------------------------------------------------------------------------------------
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
        fig = Figure(figsize=(4.8 * len(panels), 4.4), layout="constrained")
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
        fig.legend(handles, labels, loc="outside lower center", ncol=5, frameon=False)
        fig.suptitle("Figure 5: learned Q-values, mean ± std over images and runs; dashed: optimal values")
        fig.savefig(path, dpi=DPI)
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


# --- Figure 6 ----------------------------------------------------------------------------------------------
def hidden_matrix(stored):
    """K x (8 * images) activations h(s, a*) with the optimal (= greedy) action, columns in Figure 6 order."""
    images = stored.env.unwrapped.images
    cols = [stored.approximator.hidden(img, OPTIMAL_ACTION[d]) for d in COLUMN_ORDER for img in images[d - 1]]
    return np.array(cols).T


def silent_nodes(h, threshold=SILENT_THRESHOLD):
    return int(np.sum(h.max(axis=1) < threshold))


def separation(h):
    """(between, within, index) for states sharing an optimal action.

    between: mean distance between the mean activation vectors of two states with the same optimal action;
    within: mean distance of an image's activation vector to its state's mean; index = between / within.
    """
    per_state = h.shape[1] // len(COLUMN_ORDER)
    blocks = {d: h[:, i * per_state : (i + 1) * per_state].T for i, d in enumerate(COLUMN_ORDER)}
    means = {d: b.mean(axis=0) for d, b in blocks.items()}
    between, within = [], []
    for _, digits in pv.FIG6_GROUPS.value:
        if len(digits) < 2:
            continue
        for i, a in enumerate(digits):
            within.append(np.linalg.norm(blocks[a] - means[a], axis=1).mean())
            between.extend(np.linalg.norm(means[a] - means[b]) for b in digits[i + 1 :])
    b, w = float(np.mean(between)), float(np.mean(within))
    return b, w, (b / w if w > 0 else math.inf)


def coding_node(h):
    """The node whose mean activation differs most between the four action groups: (node, {group: (m, s)})."""
    per_state = h.shape[1] // len(COLUMN_ORDER)
    groups, start = {}, 0
    for name, digits in pv.FIG6_GROUPS.value:
        groups[name] = h[:, start : start + per_state * len(digits)]
        start += per_state * len(digits)
    means = np.array([g.mean(axis=1) for g in groups.values()])
    node = int(np.argmax(means.std(axis=0)))
    return node, {n: (float(g[node].mean()), float(g[node].std())) for n, g in groups.items()}


def pick_run(runs):
    """First successful run at τ0 = 1, τk = 0.001, else the first successful run of any schedule."""
    ok = sorted((r for r in runs if r.summary.get("success")), key=lambda r: (r.schedule, r.seed, r.name))
    preferred = [r for r in ok if r.schedule == (1.0, 0.001)]
    return (preferred or ok or [None])[0]


def plot_figure6(panels, path):
    """``panels``: list of (title, matrix)."""
    with matplotlib.rc_context(STYLE):
        fig = Figure(figsize=(6.2 * len(panels) + 1, 5.0), layout="constrained")
        axes = fig.subplots(1, len(panels), squeeze=False)[0]
        for ax, (title, h) in zip(axes, panels, strict=True):
            per = h.shape[1] // len(COLUMN_ORDER)
            im = ax.imshow(
                h,
                aspect="auto",
                cmap="viridis",
                vmin=0,
                vmax=1,
                interpolation="nearest",
                extent=(0, h.shape[1], h.shape[0] + 0.5, 0.5),
            )
            start = 0
            for name, digits in pv.FIG6_GROUPS.value:
                width = per * len(digits)
                ax.text(start + width / 2, 0.2, name, ha="center", va="bottom", fontsize=10)
                start += width
                ax.axvline(start, color="white", lw=2.5)
            for i in range(1, len(COLUMN_ORDER)):
                ax.axvline(i * per, color="white", lw=0.6)
            ax.set_xticks((np.arange(len(COLUMN_ORDER)) + 0.5) * per, [str(d) for d in COLUMN_ORDER])
            ax.set_yticks(np.arange(1, h.shape[0] + 1, 1 if h.shape[0] <= 25 else 5))
            ax.tick_params(axis="y", labelsize=8)
            ax.set_xlabel(f"state ({per} images each), grouped by optimal action")
            ax.set_ylabel("hidden node")
            ax.set_title(title, pad=18)
        fig.colorbar(im, ax=list(axes), label="activation h_k(s, a*)", shrink=0.9)
        fig.suptitle("Figure 6: hidden activations after successful learning")
        fig.savefig(path, dpi=DPI)
    return path


def _order(levels):
    return tuple(sorted(levels, key=lambda k: levels[k][0]))


def figure6_section(runs, figure_dir):
    title = "Figure 6: hidden-node activations after successful learning"
    grid = grid_runs(runs)
    panels, stats, text = [], {}, []
    for method in ("ferl", "scaled-ferl"):
        members = [r for r in grid if r.method == method]
        chosen = pick_run(members)
        if chosen is None:
            text.append(f"No successful {_label(method)} run: its panel is left out.")
            continue
        matrices = [hidden_matrix(r.load()) for r in members if r.summary.get("success")]
        shown = matrices[[r.name for r in members if r.summary.get("success")].index(chosen.name)]
        panels.append(
            (
                f"{_label(method)}: τ0/τk = {chosen.schedule[0]:g}/{chosen.schedule[1]:g}, seed "
                f"{chosen.seed}",
                shown,
            )
        )
        sep = np.array([separation(h) for h in matrices])
        stats[method] = {
            "silent": np.mean([silent_nodes(h) for h in matrices]),
            "n": len(matrices),
            "K": shown.shape[0],
            "sep": sep.mean(axis=0),
            "coding": coding_node(shown),
        }
    if not panels:
        return section(title, skipped="no successful FERL or scaled FERL gridworld run: Figure 6 not drawn")
    figure = plot_figure6(panels, Path(figure_dir) / "figure6.png") if figure_dir else None
    comp = []
    for method, st in stats.items():
        k, silent = st["K"], st["silent"]
        if method == "ferl":
            paper, ok = f"majority of {k} ('most nodes silent')", silent > k / 2
        else:
            paper, ok = "0 ('no silent hidden nodes')", silent == 0
        comp.append(
            comparison(
                f"{_label(method)}: silent hidden nodes (mean over {st['n']} successful runs)",
                paper,
                f"{silent:.1f} of {k}",
                pv.MATCHES if ok else "differs",
                "3.1",
            )
        )
    if len(stats) == 2:
        for i, what in ((2, "separation index (between / within)"), (1, "within-state spread of images")):
            f, s = stats["ferl"]["sep"][i], stats["scaled-ferl"]["sep"][i]
            comp.append(
                comparison(
                    f"{what}: scaled FERL vs FERL",
                    "scaled FERL > FERL",
                    f"{s:.2f} vs {f:.2f}",
                    pv.MATCHES if s > f else "differs",
                    "3.1",
                )
            )
    if "ferl" in stats:
        node, levels = stats["ferl"]["coding"]
        paper_levels = pv.FERL_CODING_NODE.value
        want, got = _order(paper_levels), _order(levels)
        v = (
            pv.MATCHES + " (same order)"
            if got == want
            else ("reversed order" if got == want[::-1] else "different order")
        )
        comp.append(
            comparison(
                "FERL most action-coding node: level per action (shown run)",
                "node 17: " + ", ".join(f"{n} {m:.2f}±{s:.2f}" for n, (m, s) in paper_levels.items()),
                f"node {node + 1}: "
                + ", ".join(f"{n} {levels[n][0]:.2f}±{levels[n][1]:.2f}" for n in paper_levels),
                v,
                "3.1",
            )
        )
    text = [
        "Rows: hidden nodes; columns: the 20 images of each state, grouped by optimal action (South 1, 2, 4; "
        "East 3, 6; North 8, 9; West 7). For the free-energy models h depends on the action; shown is "
        "h(s, a*) with a* the greedy action, which after successful learning is the optimal one. Shown: the "
        "first successful run at τ0 = 1, τk = 0.001 (else at any schedule); numbers: mean over all "
        "successful runs of the method.",
        f"Silent node: largest activation over all 160 images < {SILENT_THRESHOLD}. Separation index: mean "
        "distance between the mean activation vectors of states sharing an optimal action (1, 2, 4; 3, 6; "
        "8, 9) divided by the mean distance of an image's vector to its state's mean.",
        *text,
    ]
    return section(title, text, figure, [comparison_table("Figure 6 against the paper", comp)])
