"""Figure 6 of the digit floor task: hidden-node activations after successful learning, FERL against
scaled FERL, with silent nodes, state separation and FERL's action-coding node (section 3.1).
"""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib
import numpy as np
from matplotlib.figure import Figure

from ferl.analysis import paper_values as pv
from ferl.analysis.report_parts import (
    DPI,
    STYLE,
    comparison,
    comparison_table,
    grid_runs,
    label,
    save_figure,
    section,
)
from ferl.envs.digit_floor import OPTIMAL_ACTION

#: A hidden node is silent when its largest activation over all 160 images is below this.
SILENT_THRESHOLD = 0.05
COLUMN_ORDER = tuple(d for _, digits in pv.FIG6_GROUPS.value for d in digits)  # 1, 2, 4, 3, 6, 8, 9, 7


# --- hidden activations -------------------------------------------------------------------------------------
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
        save_figure(fig, path, DPI)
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
            text.append(f"No successful {label(method)} run: its panel is left out.")
            continue
        matrices = [hidden_matrix(r.load()) for r in members if r.summary.get("success")]
        shown = matrices[[r.name for r in members if r.summary.get("success")].index(chosen.name)]
        panels.append(
            (
                f"{label(method)}: τ0/τk = {chosen.schedule[0]:g}/{chosen.schedule[1]:g}, seed {chosen.seed}",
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
                f"{label(method)}: silent hidden nodes (mean over {st['n']} successful runs)",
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
