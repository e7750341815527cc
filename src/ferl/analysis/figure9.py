"""Figure 9 of the robot task: hidden activations along the learned paths of Figure 8 (section 3.2).

For every step of the paths S->NE and N->SW of the runs Figure 8 shows (:func:`ferl.analysis.figure8.
chosen_runs`), the K hidden activations (for the free-energy models h(s, a) with a the action taken
there), as a heatmap K x steps with the actions as a colour strip beneath, FERL left, scaled FERL right.

The paper's words become numbers over the steps of both paths of a run:

- "Each action corresponded to the activation of one or few hidden nodes" (FERL): the correlation ratio
  eta^2 of a node's activation with the action (the share of its variance over the steps that the action
  explains), averaged over the active nodes, is high; the most action-selective node of each action is
  listed (the paper: node 6 codes rotate left, node 7 curve left).
- "very sparse": silent nodes, largest activation along both paths below the Figure 6 threshold.
- "clear differentiation in the hidden activation patterns for different states" (scaled FERL), against
  FERL's "little separation between states corresponding to the same action": the within-action spread,
  the mean distance of a step's activation vector to the mean vector of the steps with the same action.
"""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib
import matplotlib.colors
import matplotlib.lines
import numpy as np
from matplotlib.figure import Figure

from ferl.analysis import paper_values as pv
from ferl.analysis.figure6 import SILENT_THRESHOLD, silent_nodes
from ferl.analysis.figure8 import (
    ACTION_COLORS,
    CASES,
    FIGURE_METHODS,
    TITLES,
    case_outcome,
    chosen_runs,
    no_trajectories,
    run_caption,
)
from ferl.analysis.report_parts import DPI, STYLE, comparison, comparison_table, label, save_figure, section
from ferl.envs.robot_world import ACTIONS

#: A node is active when it is not silent and its activation varies along the paths.
MIN_VARIANCE = 1e-12


# --- statistics --------------------------------------------------------------------------------------------
def path_activations(traj):
    """``(h, actions)``: the K x steps activations of the steps that took an action, and those actions."""
    keep = traj["action"] >= 0
    return traj["hidden"][keep].T, traj["action"][keep]


def pooled(trajectories):
    """``(h, actions)`` of several paths side by side."""
    parts = [path_activations(t) for t in trajectories]
    return np.concatenate([p[0] for p in parts], axis=1), np.concatenate([p[1] for p in parts])


def correlation_ratio(h, actions):
    """eta^2 per node: between-action variance / total variance of its activation (NaN if constant)."""
    h = np.asarray(h, dtype=float)
    total = ((h - h.mean(axis=1, keepdims=True)) ** 2).sum(axis=1)
    between = np.zeros(h.shape[0])
    for a in np.unique(actions):
        sel = h[:, actions == a]
        between += sel.shape[1] * (sel.mean(axis=1) - h.mean(axis=1)) ** 2
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(total > MIN_VARIANCE, between / np.where(total > 0, total, 1.0), np.nan)


def active_nodes(h, threshold=SILENT_THRESHOLD):
    """Mask of the nodes that are not silent and not constant along the steps."""
    return (h.max(axis=1) >= threshold) & (h.var(axis=1) > MIN_VARIANCE)


def mean_eta2(h, actions):
    """Mean eta^2 over the active nodes; NaN with fewer than two actions or no active node."""
    if np.unique(actions).size < 2:
        return math.nan
    eta = correlation_ratio(h, actions)[active_nodes(h)]
    eta = eta[np.isfinite(eta)]
    return float(eta.mean()) if eta.size else math.nan


def within_action_spread(h, actions):
    """Mean distance of each step's activation vector to the mean vector of the steps with its action."""
    dist = []
    for a in np.unique(actions):
        sel = h[:, actions == a]
        dist.append(np.linalg.norm(sel - sel.mean(axis=1, keepdims=True), axis=0))
    return float(np.concatenate(dist).mean()) if dist else math.nan


def action_nodes(h, actions):
    """Per action taken: ``(node, mean during the action, mean during the other steps, steps)`` of the
    node whose activation rises most during that action (``node`` 0-based)."""
    out = {}
    for a in np.unique(actions):
        during, other = h[:, actions == a], h[:, actions != a]
        m_in = during.mean(axis=1)
        m_out = other.mean(axis=1) if other.shape[1] else np.zeros(h.shape[0])
        node = int(np.argmax(m_in - m_out))
        out[int(a)] = (node, float(m_in[node]), float(m_out[node]), int(during.shape[1]))
    return out


# --- drawing -----------------------------------------------------------------------------------------------
def plot_figure9(panels, path):
    """``panels``: list of (title, [(case, traj, reached, steps)])."""
    n_cases = max(len(p[1]) for p in panels)
    colors = np.array([matplotlib.colors.to_rgb(c) for c in ACTION_COLORS])
    with matplotlib.rc_context(STYLE):
        fig = Figure(figsize=(6.4 * len(panels) + 1, 3.4 * n_cases + 0.8), layout="constrained")
        grid = fig.add_gridspec(2 * n_cases, len(panels), height_ratios=[1, 0.09] * n_cases)
        all_axes, im = [], None
        for col, (title, paths) in enumerate(panels):
            for row, (case, traj, reached, steps) in enumerate(paths):
                h, actions = path_activations(traj)
                if not h.shape[1]:  # a path without a step: one blank column
                    h = np.zeros((h.shape[0], 1))
                ax = fig.add_subplot(grid[2 * row, col])
                strip = fig.add_subplot(grid[2 * row + 1, col], sharex=ax)
                n = max(h.shape[1], 1)
                im = ax.imshow(
                    h,
                    aspect="auto",
                    cmap="viridis",
                    vmin=0,
                    vmax=1,
                    interpolation="antialiased",
                    extent=(0, n, h.shape[0] + 0.5, 0.5),
                )
                ax.set_yticks(np.arange(1, h.shape[0] + 1, 1 if h.shape[0] <= 25 else 5))
                ax.tick_params(axis="y", labelsize=7)
                ax.tick_params(axis="x", labelbottom=False)
                ax.set_ylabel("hidden node")
                outcome = "reached" if reached else "not reached"
                ax.set_title(
                    f"{title}\n{case}: {outcome}, {steps} steps"
                    if row == 0
                    else f"{case}: {outcome}, {steps} steps",
                    fontsize=10,
                )
                strip.imshow(
                    colors[actions][None, :, :] if actions.size else np.ones((1, 1, 3)),
                    aspect="auto",
                    interpolation="nearest",
                    extent=(0, n, 1, 0),
                )
                strip.set_yticks([])
                strip.set_ylabel("action", rotation=0, ha="right", va="center", fontsize=9)
                strip.set_xlabel("step")
                all_axes += [ax, strip]
        fig.colorbar(im, ax=all_axes, label="activation h_k(s, a)", shrink=0.7, pad=0.01, aspect=30)
        handles = [matplotlib.lines.Line2D([], [], color=c, lw=6) for c in ACTION_COLORS]
        fig.legend(handles, ACTIONS, loc="outside lower center", ncol=5, frameon=False)
        fig.suptitle("Figure 9: hidden activations along the learned paths, actions beneath")
        save_figure(fig, path, DPI)
    return path


# --- the section -------------------------------------------------------------------------------------------
def figure9_section(runs, figure_dir):
    if (empty := no_trajectories(runs, 9)) is not None:
        return empty
    title = TITLES[9]
    chosen = chosen_runs(runs)
    panels, stats, node_rows = [], {}, []
    for method in FIGURE_METHODS:
        if method not in chosen:
            continue
        run, traj = chosen[method]
        cases = [c for c in CASES if c in traj] + [c for c in traj if c not in CASES]
        paths = [(c, traj[c], *case_outcome(run, c, traj[c])) for c in cases]
        panels.append((f"{label(method)}: {run_caption(run, traj)}", paths))
        h, actions = pooled(traj[c] for c in cases)
        k = h.shape[0]
        stats[method] = {
            "K": k,
            "silent": silent_nodes(h) if h.size else k,
            "eta2": mean_eta2(h, actions) if h.size else math.nan,
            "active": int(active_nodes(h).sum()) if h.size else 0,
            "spread": within_action_spread(h, actions) if h.size else math.nan,
        }
        if h.size:
            for a, (node, m_in, m_out, n) in action_nodes(h, actions).items():
                node_rows.append(
                    [label(method), ACTIONS[a], str(n), str(node + 1), f"{m_in:.2f}", f"{m_out:.2f}"]
                )
    figure = plot_figure9(panels, Path(figure_dir) / "figure9.png") if figure_dir else None
    info = {
        "caption": "Most action-selective hidden node per action (both paths of the shown run)",
        "headers": ["method", "action", "steps", "node", "mean activation during it", "otherwise"],
        "rows": node_rows,
    }
    # The paper's activations are those along paths that reach their goals; say when ours do not.
    reached = all(p[2] for _, paths in panels for p in paths)
    caveat = "" if reached else " (not every path reaches)"
    comp = []
    for method, st in stats.items():
        k, silent = st["K"], st["silent"]
        if method == "ferl":
            paper, ok = f"majority of {k} ('very sparse', as in the gridworld)", silent > k / 2
        else:
            paper, ok = f"{pv.NO_SILENT_NODES.value} ('no silent hidden nodes', section 4)", silent == 0
        comp.append(
            comparison(
                f"{label(method)}: silent hidden nodes along both paths",
                paper,
                f"{silent} of {k}",
                pv.MATCHES + caveat if ok else "differs",
                "3.2",
            )
        )
    if len(stats) == 2:
        f, s = stats["ferl"], stats["scaled-ferl"]
        if math.isfinite(f["eta2"]) and math.isfinite(s["eta2"]):
            comp.append(
                comparison(
                    "mean η² of activation vs action over active nodes",
                    "FERL > scaled FERL ('each action ... one or few hidden nodes')",
                    f"FERL {f['eta2']:.2f} ({f['active']} nodes) vs scaled FERL {s['eta2']:.2f} "
                    f"({s['active']} nodes)",
                    pv.MATCHES + caveat
                    if f["eta2"] > s["eta2"]
                    else "differs: FERL is not more action-coded",
                    "3.2",
                )
            )
        if math.isfinite(f["spread"]) and math.isfinite(s["spread"]):
            comp.append(
                comparison(
                    "within-action spread of the activation vectors",
                    "scaled FERL > FERL ('clear differentiation ... for different states')",
                    f"scaled FERL {s['spread']:.2f} vs FERL {f['spread']:.2f}",
                    pv.MATCHES + caveat if s["spread"] > f["spread"] else "differs",
                    "3.2",
                )
            )
    text = [
        "Rows: hidden nodes 1..K; columns: the steps of the learned paths of Figure 8 (the same runs); the "
        "strip beneath each heatmap is the action taken at each step, in Figure 8's colours. For the "
        "free-energy models the activation depends on the action: shown is h(s, a) with a the "
        "action taken at s.",
        f"Silent node: largest activation along both paths < {SILENT_THRESHOLD}. η² (correlation ratio) of a "
        "node: the share of its activation's variance over the steps of both paths explained by the action "
        "taken (1: the activation is a function of the action alone); averaged over the active nodes (not "
        "silent, not constant). Within-action spread: mean Euclidean distance of a step's K-vector to the "
        "mean vector of the steps with the same action, in activation units (what the heatmaps show). The "
        "paper's example: FERL "
        + ", ".join(f"node {n} codes {a}" for a, n in pv.FERL_ROBOT_CODING_NODES.value.items())
        + ".",
    ]
    missing = [label(m) for m in FIGURE_METHODS if m not in chosen]
    if missing:
        text.append(f"No robot trajectories of {', '.join(missing)}: its panel is left out.")
    return section(title, text, figure, [info, comparison_table("Figure 9 against the paper", comp)])
