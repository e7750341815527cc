"""Two report sections beyond the paper: the scale study and the extended comparison of methods.

* The **scale study** (``ferl/presets/gridworld-scale.toml``; the paper's section 4 leaves it for future
  work): runs at other hidden nodes K than 20, with a learned Z, or with several values of Z for one method.
  One row per task setting (schedule or goals), K, Z rule and method: success rate, the first episode at
  which the 100-episode average reward, averaged over the runs, reaches :data:`CLOSE_TO_ONE` (digit floor),
  final steps and reward with their run-to-run spread, the learned Z at the end. Its figure: success rate and
  final steps against K, a line per Z rule, a panel per setting.
* The **extended comparison** (``gridworld-extended.toml``, ``robot-extended.toml``): the methods that
  followed the paper (``ferl.methods``: EERL, scaled EERL, the SiLU and dSiLU networks) beside the paper's,
  at each method's own settings (K = 20, its default Z), with the same measures; a figure of learning curves
  per setting, a line per method. The paper has numbers for its own three methods only, so these tables
  carry no verdict.

Both take the finished runs (:class:`ferl.analysis.report.Run`) and a folder for the PNGs and return section
dicts (:mod:`ferl.analysis.report_parts`).
"""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib
import matplotlib.ticker
import numpy as np
from matplotlib.figure import Figure

from ferl import tasks
from ferl.analysis.report_parts import (
    DPI,
    STYLE,
    block_matrix,
    episode_axis,
    group,
    is_paper_method,
    is_paper_setting,
    label,
    lengths,
    method_color,
    method_key,
    ordered_methods,
    pct,
    save_figure,
    scale_rule,
    section,
)
from ferl.approximators.rbm import HIDDEN_AWARE_REFERENCE_K

#: "Episodes to average reward 0.95": the first 100-episode block whose mean over the runs is at least this.
CLOSE_TO_ONE = 0.95
BLOCK = 100
RULE_ORDER = ("1", "sqrt_inputs", "hidden_aware", "learnable", "none")
RULE_MARKERS = {"1": "s", "sqrt_inputs": "o", "hidden_aware": "^", "learnable": "D", "none": "x"}
OTHER_MARKERS = ("P", "X", "*", "v", "<", ">")  # the other rules' (other step sizes of a learned Z, ...)


# --- shared measures ----------------------------------------------------------------------------------------
def setting(run):
    """The task setting a run belongs to (``ferl.tasks.Task.setting``): ``(tau0, tauk)`` on the digit
    floor, ``(n_goals,)`` on the robot task."""
    return tasks.task(run.task).setting(run.config)


def setting_label(task, value):
    return tasks.task(task).setting_label(value)


def _title(task):
    return tasks.task(task).title


def _setting_cells(value):
    return [f"{v:g}" for v in value]


def _setting_headers(task):
    return list(tasks.task(task).setting_headers)


def _setting_key(task, value):
    return tasks.task(task).setting_order(value)


def _spread(values, digits=1):
    """'12.3 ± 4.5 (8.0–20.1)': mean ± std over runs and the range; '—' for none."""
    values = np.asarray([v for v in values if v is not None and math.isfinite(v)], dtype=float)
    if not values.size:
        return "—"
    f = f"{{:.{digits}f}}"
    text = f"{f.format(values.mean())} ± {f.format(values.std())}"
    return text + (f" ({f.format(values.min())}–{f.format(values.max())})" if values.size > 1 else "")


def _success(members):
    """'k/n (p%)' of run.json ``success``; '—' when no run records it."""
    recorded = [r.summary["success"] for r in members if "success" in r.summary]
    if not recorded:
        return "—", math.nan
    k, n = sum(bool(s) for s in recorded), len(recorded)
    return f"{k}/{n} ({pct(k / n)})", k / n


def episodes_to_reward(members, threshold=CLOSE_TO_ONE, block=BLOCK):
    """First episode (end of a ``block``) at which the mean over the runs of the block-average reward
    reaches ``threshold``; NaN when it never does."""
    members = [r for r in members if r.n_episodes]
    if not members:
        return math.nan
    mat = block_matrix(members, "reward", block)
    with np.errstate(all="ignore"):
        mean = np.nanmean(mat, axis=0) if mat.size else np.array([])
    hit = np.flatnonzero(mean >= threshold)
    return float((hit[0] + 1) * block) if hit.size else math.nan


def _episodes_cell(value):
    return "not reached" if not math.isfinite(value) else f"{value:,.0f}"


def _final(members, key):
    """``key`` of each run's summary, of the runs that did not diverge (a diverged run's last-100-episode
    figures are those of the few episodes before it stopped; the diverged column counts them)."""
    kept = [r for r in members if not r.summary.get("diverged")]
    return [float(r.summary[key]) for r in kept if r.summary.get(key) is not None]


def _diverged(members):
    return str(sum(bool(r.summary.get("diverged")) for r in members))


# --- the scale study ----------------------------------------------------------------------------------------
def is_scale_run(run):
    """A run at another K than 20 or with a learned Z (or any Z other than its method's own)."""
    return not is_paper_setting(run)


def has_scale_study(runs):
    """Whether the runs hold a scale study: a run with K != 20, a learned Z, or several Z for one method."""
    if any(is_scale_run(r) for r in runs):
        return True
    rules = {}  # by rule, not by value: sqrt(N_s) differs between the robot's goal settings
    for r in runs:
        rules.setdefault((r.task, r.method), set()).add(scale_rule(r))
    return any(len(v) > 1 for v in rules.values())


def _rule_key(rule):
    """The table's order of Z rules: RULE_ORDER, a learned Z's other step sizes after it by size, the rest."""
    name, _, step = rule.partition(", step ")
    if name in RULE_ORDER:
        return (RULE_ORDER.index(name), float(step) if step else 0.0, "")
    return (len(RULE_ORDER), 0.0, rule)


def scale_cells(runs):
    """``{(task, setting, K, Z rule, method): runs}`` of the scale study, in the order of its table."""
    cells = group(runs, lambda r: (r.task, setting(r), int(r.config["hidden"]), scale_rule(r), r.method))
    return {
        k: cells[k]
        for k in sorted(
            cells, key=lambda k: (k[0], _setting_key(k[0], k[1]), k[2], _rule_key(k[3]), method_key(k[4]))
        )
    }


def _line_name(method, rule):
    return (
        f"{label(method)}, Z {'= ' + rule if rule in ('1',) else rule}" if rule != "none" else label(method)
    )


def _mean_final_steps(members):
    return float(np.mean(_final(members, "final_mean_steps") or [math.nan]))


def _episodes_to_reward_per_cell(cells):
    """:func:`episodes_to_reward` of each scale-study cell (NaN where the task's reward does not reach 1):
    read once for the table and the figure (it reads every run's episodes)."""
    by_reward = {task: tasks.task(task).reward_reaches_one for task, *_ in cells}
    return {k: episodes_to_reward(v) if by_reward[k[0]] else math.nan for k, v in cells.items()}


def _plotted_cell(cells, task, value, hidden, rule, method):
    """The cell a line of the scale figure shows at ``hidden``, or None: the hidden-aware rule's point at
    the paper's K is the sqrt_inputs cell (the same Z there; the sweep deduplicates those runs)."""
    key = (task, value, hidden, rule, method)
    if key not in cells and rule == "hidden_aware" and hidden == HIDDEN_AWARE_REFERENCE_K:
        key = (task, value, hidden, "sqrt_inputs", method)
    return key if key in cells else None


def plot_scale_study(cells, reach, path):
    """Against K, a line per (method, Z rule) and a column per setting: the success rate, the episodes to
    average reward :data:`CLOSE_TO_ONE` (``reach``, per cell; drawn for tasks whose reward reaches 1: what
    tells the Z rules apart when they all succeed) and the mean final steps (log axis: an unscaled RBM's
    are in the hundreds)."""
    settings = sorted({(k[0], k[1]) for k in cells}, key=lambda s: (s[0], _setting_key(*s)))
    lines = sorted({(k[4], k[3]) for k in cells}, key=lambda x: (_rule_key(x[1]), method_key(x[0])))
    hiddens = sorted({k[2] for k in cells})
    others = sorted({rule for _, rule in lines if rule not in RULE_MARKERS}, key=_rule_key)
    markers = {**RULE_MARKERS, **{r: OTHER_MARKERS[i % len(OTHER_MARKERS)] for i, r in enumerate(others)}}
    by_reward = any(tasks.task(task).reward_reaches_one for task, _ in settings)
    measures = [("success rate", lambda k: _success(cells[k])[1])]
    if by_reward:
        measures.append((f"episodes to average reward {CLOSE_TO_ONE}", reach.get))
    measures.append(("final steps (mean over runs)", lambda k: _mean_final_steps(cells[k])))
    with matplotlib.rc_context(STYLE):
        fig = Figure(figsize=(max(4.4 * len(settings), 9.0), 3.3 * len(measures) + 1.0), layout="constrained")
        axes = fig.subplots(len(measures), len(settings), sharex=True, squeeze=False)
        handles = {}
        for col, (task, value) in enumerate(settings):
            for method, rule in lines:
                at = {h: _plotted_cell(cells, task, value, h, rule, method) for h in hiddens}
                at = {h: key for h, key in at.items() if key is not None}
                if not any(key[3] == rule for key in at.values()):
                    continue
                keys = list(at.values())
                xs = [hiddens.index(h) for h in at]
                style = {"color": method_color(method), "marker": markers[rule], "lw": 1.4}
                for row, (_, measure) in enumerate(measures):  # NaN (a task without it): not drawn
                    (line,) = axes[row, col].plot(xs, [measure(k) for k in keys], **style)
                handles.setdefault(_line_name(method, rule), line)
            axes[0, col].set_title(f"{_title(task)}: {setting_label(task, value)}")
            axes[0, col].set_ylim(-0.05, 1.05)
            axes[-1, col].set_yscale("log")
            axes[-1, col].yaxis.set_major_formatter(matplotlib.ticker.LogFormatter())  # 10, 14: no 1.4x10^1
            axes[-1, col].yaxis.set_minor_formatter(matplotlib.ticker.LogFormatter(labelOnlyBase=False))
            axes[-1, col].set_xticks(range(len(hiddens)), [str(h) for h in hiddens])
            axes[-1, col].set_xlabel("hidden nodes K")
            for ax in axes[:, col]:
                ax.grid(alpha=0.3)
        for row, (name, _) in enumerate(measures):
            axes[row, 0].set_ylabel(name)
        fig.legend(list(handles.values()), list(handles), loc="outside lower center",
                   ncol=min(len(handles), 3), frameon=False)  # fmt: skip
        fig.suptitle("Scale study against K, per Z rule (episodes to reward: not drawn where not reached)")
        save_figure(fig, path, DPI)
    return path


def scale_section(runs, figure_dir):
    title = "Scale study: hidden nodes K and the scale Z"
    if not has_scale_study(runs):
        return section(title, skipped="no runs at other K or Z than their method's own")
    cells = scale_cells(runs)
    reach = _episodes_to_reward_per_cell(cells)
    figure = plot_scale_study(cells, reach, Path(figure_dir) / "scale_study.png") if figure_dir else None
    tables = []
    for task in sorted({k[0] for k in cells}):
        rows = []
        by_reward = tasks.task(task).reward_reaches_one
        for key, members in cells.items():
            t, value, hidden, rule, method = key
            if t != task:
                continue
            learned = _final(members, "final_scale")
            rows.append([
                *_setting_cells(value), str(hidden), rule, label(method), str(len(members)),
                _success(members)[0],
                _episodes_cell(reach[key]) if by_reward else "—",
                _spread(_final(members, "final_mean_steps")),
                _spread(_final(members, "final_mean_reward"), 3),
                _spread(learned, 2) if learned else "—",
                _diverged(members),
            ])  # fmt: skip
        tables.append({
            "caption": f"Scale study, {_title(task)}: per setting, K and Z rule",
            "headers": [*_setting_headers(task), "K", "Z rule", "method", "runs", "success",
                        f"episodes to reward {CLOSE_TO_ONE}", "final steps", "final reward", "learned Z",
                        "diverged"],
            "rows": rows,
        })  # fmt: skip
    text = [
        "The scale study (`ferl sweep gridworld-scale`; the paper's section 4 leaves the choice of Z "
        "for K other than 20 to future work). Z rules: 1 (plain FERL, Q = -F), sqrt_inputs (Z = sqrt(N_s), "
        "the paper's scaled FERL), hidden_aware (Z = sqrt(N_s) K / 20, equal to sqrt_inputs at K = 20), "
        "learnable (Z learned from sqrt(N_s); 'learned Z' is its value at the end, run.json final_scale).",
        f"Success: run.json `success`. Episodes to reward {CLOSE_TO_ONE}: the first {BLOCK}-episode block "
        "at which the block-average reward, averaged over the cell's runs, reaches it. Final steps and "
        "reward: the last 100 episodes of each run, mean ± std over the runs that did not diverge (range in "
        "brackets).",
        f"Episodes per run: {lengths(runs)}. Runs that differ in other settings (alpha, traces, ...) but "
        "share the task setting, K, Z rule and method are pooled in one row.",
    ]
    if any(is_scale_run(r) for r in runs):
        text.append(
            "Runs at other K or Z than their method's own appear here only: the paper's figures above use "
            "the runs at K = 20 and the method's own Z."
        )
    return section(title, text, figure, tables)


# --- the extended comparison --------------------------------------------------------------------------------
def has_new_methods(runs):
    return any(not is_paper_method(r.method) for r in runs)


def plot_extended(task, groups, path, block=BLOCK):
    """Learning curves per setting (a panel each), a line per method: reward (digit floor), steps (robot)."""
    settings = sorted({s for _, s in groups}, key=lambda s: _setting_key(task, s))
    methods = ordered_methods(m for m, _ in groups)
    spec = tasks.task(task)
    column = spec.curve_column
    columns = min(len(settings), 3)
    rows = math.ceil(len(settings) / columns)
    with matplotlib.rc_context(STYLE):
        fig = Figure(figsize=(4.6 * columns, 3.6 * rows + 0.8), layout="constrained")
        grid = fig.subplots(rows, columns, sharex=True, sharey=True, squeeze=False)
        for ax in grid.ravel()[len(settings) :]:
            ax.remove()
        handles = {}
        for ax, value in zip(grid.ravel(), settings, strict=False):
            for m in methods:
                members = [r for r in groups.get((m, value), []) if r.n_episodes]
                if not members:
                    continue
                mat = block_matrix(members, column, block)
                x = (np.arange(mat.shape[1]) + 1) * block
                with np.errstate(all="ignore"):
                    mean, std = np.nanmean(mat, axis=0), np.nanstd(mat, axis=0)
                marker = "o" if mat.shape[1] < 3 else None  # one or two blocks: points
                ls = "-" if is_paper_method(m) else "--"
                (line,) = ax.plot(x, mean, color=method_color(m), lw=1.5, marker=marker, ls=ls)
                ax.fill_between(x, mean - std, mean + std, color=method_color(m), alpha=0.08, lw=0)
                handles.setdefault(label(m), line)
            ax.set_title(setting_label(task, value))
            ax.grid(alpha=0.3)
            episode_axis(ax)
            if spec.curve_log_scale:
                ax.set_yscale("log")
        for ax in grid[-1, :]:
            ax.set_xlabel("episode")
        for ax in grid[:, 0]:
            ax.set_ylabel(f"{spec.curve_label} per {block} episodes")
        fig.legend(list(handles.values()), list(handles), loc="outside lower center",
                   ncol=min(len(handles), 7), frameon=False)  # fmt: skip
        fig.suptitle(
            f"Extended comparison, {_title(task)}: mean over runs "
            "(shaded ±1 std; dashed: methods after the paper)"
        )
        save_figure(fig, path, DPI)
    return path


def extended_section(runs, figure_dir, task):
    """The extended comparison on ``task``: every method at its own settings, the paper's and the new."""
    title = f"Extended comparison, {_title(task)}: the methods after the paper"
    members = [r for r in runs if r.task == task and is_paper_setting(r)]
    if not has_new_methods(members):
        return section(title, skipped=f"no {_title(task)} runs of a method beyond the paper's three")
    groups = group(members, lambda r: (r.method, setting(r)))
    by_reward = tasks.task(task).reward_reaches_one
    path = Path(figure_dir) / f"extended_{task}.png" if figure_dir else None
    figure = plot_extended(task, groups, path) if figure_dir else None
    rows = []
    for m, value in sorted(groups, key=lambda k: (_setting_key(task, k[1]), method_key(k[0]))):
        cell = groups[(m, value)]
        rows.append([
            *_setting_cells(value), label(m), "paper" if is_paper_method(m) else "after the paper",
            str(len(cell)), _success(cell)[0],
            *([_episodes_cell(episodes_to_reward(cell))] if by_reward else []),
            _spread(_final(cell, "final_mean_reward"), 3), _spread(_final(cell, "final_mean_steps")),
            _diverged(cell),
        ])  # fmt: skip
    per_setting = {
        "caption": "Per setting and method: success, final reward and steps (mean ± std over runs, range)",
        "headers": [*_setting_headers(task), "method", "", "runs", "success",
                    *([f"episodes to reward {CLOSE_TO_ONE}"] if by_reward else []),
                    "final reward", "final steps", "diverged"],
        "rows": rows,
    }  # fmt: skip
    overall = []
    for m in ordered_methods(r.method for r in members):
        cells = {v: groups[(mm, v)] for mm, v in groups if mm == m}
        rates = {v: _success(c)[1] for v, c in cells.items()}
        known = {v: x for v, x in rates.items() if math.isfinite(x)}
        best = max(known.values()) if known else math.nan
        at = [
            setting_label(task, v)
            for v in sorted(known, key=lambda v: _setting_key(task, v))
            if known[v] == best
        ]
        per_run = [r for c in cells.values() for r in c]
        overall.append([
            label(m), str(len(cells)), str(len(per_run)),
            pct(float(np.mean(list(known.values())))) if known else "—",
            f"{pct(best)} ({'; '.join(at[:3])}{'; …' if len(at) > 3 else ''})" if known else "—",
            _spread(_final(per_run, "final_mean_steps")),
        ])  # fmt: skip
    summary = {
        "caption": "Per method over its settings: mean and best success rate, final steps of every run",
        "headers": ["method", "settings", "runs", "mean success", "best success (at)", "final steps"],
        "rows": overall,
    }
    new = [label(m) for m in ordered_methods(r.method for r in members) if not is_paper_method(m)]
    text = [
        f"Methods after the paper here: {', '.join(new)} (ferl.methods; docs/methods.md), beside the "
        "paper's methods present, each at its own settings (K = 20 and the method's own Z; other runs are in "
        "the scale study). The paper reports numbers for its own three methods only, so there is no verdict "
        "here.",
        "Run-to-run spread: mean ± std over the runs that did not diverge, with the range in brackets, of "
        "each run's last-100-episode mean; success: run.json `success`"
        + (f"; episodes to reward {CLOSE_TO_ONE} as in the scale study." if by_reward else "."),
        f"Episodes per run: {lengths(members)}.",
    ]
    return section(title, text, figure, [per_setting, summary])
