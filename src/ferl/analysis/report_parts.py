"""The pieces every figure module of the report shares: sections, tables, run selection, plot style.

Every figure builder takes the finished runs (objects with ``task``, ``method``, ``schedule``, ``seed``,
``name``, ``summary``, ``config``, ``path``, ``n_episodes``, ``column(name)`` and ``load()``:
:class:`ferl.analysis.report.Run`) and a folder for the PNG (``None``: numbers only), and returns a section
dict made by :func:`section`: ``title``, ``text``, ``figure``, ``tables``, ``skipped``. Tables are dicts
``caption``, ``headers``, ``rows``; comparison tables (:func:`comparison_table`) carry ``comparison`` and
rows of :data:`COMPARISON_HEADERS`.
"""

from __future__ import annotations

import math
from collections import defaultdict

import matplotlib
import matplotlib.ticker
import numpy as np

from ferl import methods as methods_
from ferl import tasks
from ferl.approximators.rbm import DEFAULT_SCALE_ALPHA
from ferl.experiments.curves import block_means

DPI = 110
STYLE = {"font.size": 11, "axes.titlesize": 12, "axes.labelsize": 11, "legend.fontsize": 9}
COMPARISON_HEADERS = ["quantity", "paper", "ferl", "verdict", "paper §"]


# --- sections and tables ------------------------------------------------------------------------------------
def section(title, text=(), figure=None, tables=(), skipped=None):
    return {"title": title, "text": list(text), "figure": figure, "tables": list(tables), "skipped": skipped}


def comparison(quantity, paper, ours, verdict, section):
    return [quantity, paper, ours, verdict, section]


def comparison_table(caption, rows):
    return {"caption": caption, "headers": COMPARISON_HEADERS, "rows": rows, "comparison": True}


def pct(x):
    return "—" if x is None or not math.isfinite(x) else f"{100 * x:.0f}%"


# --- methods ------------------------------------------------------------------------------------------------
#: Matplotlib's tab10 colours in the order of the table of methods: the paper's three keep the red, blue and
#: green of Figure 7, the methods after them the next colours.
_TAB10 = ("tab:red", "tab:blue", "tab:green", "tab:purple", "tab:orange", "tab:brown", "tab:pink",
          "tab:olive", "tab:cyan")  # fmt: skip
METHOD_COLORS = {name: _TAB10[i % len(_TAB10)] for i, name in enumerate(methods_.METHODS)}


def ordered_methods(present):
    """The methods in ``present`` in the order of ferl.methods (the paper's three first: scaled FERL, FERL,
    NNRL; then EERL, scaled EERL, the SiLU and dSiLU networks), unknown ones after."""
    present = set(present)
    return [m for m in methods_.METHODS if m in present] + sorted(present - set(methods_.METHODS))


def method_key(method):
    """Sort key of a method name: its place in ferl.methods, unknown names after."""
    names = list(methods_.METHODS)
    return (names.index(method), "") if method in names else (len(names), str(method))


def label(method):
    """The display name of a method ('scaled FERL', 'FERL', 'NNRL', 'EERL', ...: ferl.methods.label)."""
    return methods_.label(method)


def method_color(method):
    """The colour of a method in every figure; gray for a name not in ferl.methods."""
    return METHOD_COLORS.get(method, "gray")


def is_paper_method(method):
    return method in methods_.PAPER_METHODS


# --- scale settings -----------------------------------------------------------------------------------------
def _n_inputs(run):
    from ferl.experiments.config import n_inputs_for

    return n_inputs_for(run.config["task"], run.config.get("env_kwargs", {}))


def scale_rule(run):
    """The Z rule of a run, as the scale study names it: 'none' (a network), '1', 'sqrt_inputs',
    'hidden_aware' (sqrt(N_s) K / 20, K != 20), 'learnable' (from sqrt(N_s)), 'learnable from Z0' or Z; a
    learned Z with another step size than the default adds it: 'learnable, step 10'."""
    config = run.config
    scale, step = config.get("scale"), float(config.get("scale_alpha") or 0.0)
    if scale is None:
        return "none"
    root = math.sqrt(_n_inputs(run))
    hidden = int(config.get("hidden", 20))
    if step > 0:
        rule = "learnable" if math.isclose(scale, root) else f"learnable from {scale:g}"
        return rule if math.isclose(step, DEFAULT_SCALE_ALPHA) else f"{rule}, step {step:g}"
    if math.isclose(scale, 1.0):
        return "1"
    if math.isclose(scale, root):
        return "sqrt_inputs"
    if math.isclose(scale, root * hidden / 20):
        return "hidden_aware"
    return f"{scale:g}"


def is_paper_setting(run):
    """Whether a run has its method's own K (20) and Z (the method's default, fixed): the runs the paper's
    figures and the extended comparison are about; the others belong to the scale study."""
    config = run.config
    spec = methods_.METHODS.get(config["method"])
    if int(config.get("hidden", 20)) != 20 or float(config.get("scale_alpha") or 0.0) > 0:
        return False
    if spec is None or not spec.has_scale:
        return True
    default = spec.default_scale
    rule = scale_rule(run)
    return rule == default if isinstance(default, str) else math.isclose(config["scale"], default)


# --- runs ---------------------------------------------------------------------------------------------------
def grid_runs(runs):
    return [r for r in runs if r.task == "gridworld"]


def robot_runs(runs):
    return [r for r in runs if r.task == "robot"]


def n_goals(run):
    """A robot run's goal setting: ``config.env_kwargs["n_goals"]``, 4 when absent (``ferl.tasks``)."""
    (goals,) = tasks.task("robot").setting(run.config)
    return goals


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


def lengths(runs):
    """The distinct episode counts of ``runs``, as '400, 3,000'."""
    counts = sorted({r.n_episodes for r in runs})
    return ", ".join(f"{c:,}" for c in counts)


# --- plotting -----------------------------------------------------------------------------------------------
def episode_axis(ax):
    """At most 6 ticks on the episode axis, thousands written as 10k."""
    ax.xaxis.set_major_locator(matplotlib.ticker.MaxNLocator(6, integer=True))
    ax.xaxis.set_major_formatter(
        matplotlib.ticker.FuncFormatter(lambda x, _: f"{x / 1000:g}k" if abs(x) >= 1000 else f"{x:g}")
    )


def save_figure(fig, path, dpi):
    """``fig.savefig`` through :func:`ferl.atomic.atomic_path`: a report never shows half a PNG."""
    from ferl.atomic import atomic_path

    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=dpi)
