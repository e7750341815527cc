"""The options that several ``ferl`` commands share, their choices, and the help texts drawn from the
tables of methods and tasks.

Help texts: every option shows its default as "[default: X]" (typer's own line, which rich markup cannot
eat); a default that the paper's settings decide, or that depends on other options, is shown in words as
show_default (typer writes it in parentheses). No square brackets in help texts: rich reads them as markup.
"""

from __future__ import annotations

import enum
from pathlib import Path
from typing import Annotated

import typer

from ferl import methods as methods_
from ferl.approximators.rbm import DEFAULT_SCALE_ALPHA, SCALE_RULES
from ferl.cli.app import fail
from ferl.experiments.config import DEFAULT_TAU0, HIDDEN, LAMBDA

#: The --method choices: every method of the table of methods (ferl.methods), in its order.
Method = enum.StrEnum("Method", {name.replace("-", "_"): name for name in methods_.METHODS})


class Dtype(enum.StrEnum):
    float64 = "float64"
    float32 = "float32"


class TraceType(enum.StrEnum):
    accumulating = "accumulating"
    replacing = "replacing"


class Backend(enum.StrEnum):
    local = "local"
    ray = "ray"


def method_list():
    """'scaled-ferl: negative free energy / sqrt(N_s) ...; ferl: ...' from the table of methods."""
    return "; ".join(f"{name}: {m.summary}" for name, m in methods_.METHODS.items())


def names_in_words(names):
    """'a', 'a and b', 'a, b and c'."""
    return names[0] if len(names) == 1 else ", ".join(names[:-1]) + " and " + names[-1]


def either_of(values):
    """'1', '1 or 2', '1, 2, 3 or 4'."""
    words = [str(v) for v in values]
    return words[0] if len(words) == 1 else ", ".join(words[:-1]) + " or " + words[-1]


def per_method(values):
    """'0.01 scaled-ferl, 0.002 ferl, ...' from a dict by method name, equal values grouped:
    '0.01 scaled-ferl and scaled-eerl, 0.002 the others'; '0.01' when all are equal."""
    by_value = {}
    for name, value in values.items():
        by_value.setdefault(value, []).append(name)
    if len(by_value) == 1:
        return f"{next(iter(by_value)):g}"
    (common, _), *_ = sorted(by_value.items(), key=lambda kv: -len(kv[1]))
    parts = [f"{v:g} {names_in_words(names)}" for v, names in by_value.items() if v != common]
    return ", ".join([*parts, f"{common:g} the others"])


def _scale_defaults():
    """'sqrt_inputs scaled-ferl and scaled-eerl, 1 ferl and eerl, none for the networks (nnrl...)'."""
    by_rule = {}
    for name, m in methods_.METHODS.items():
        rule = "none" if m.default_scale is None else f"{m.default_scale:g}" if isinstance(
            m.default_scale, float) else m.default_scale  # fmt: skip
        by_rule.setdefault(rule, []).append(name)
    return ", ".join(f"{rule} {names_in_words(names)}" for rule, names in by_rule.items())


def _alpha_defaults():
    scaled = [name for name, m in methods_.METHODS.items() if m.scaled_alpha]
    return f"Table 1: 0.01*Z {names_in_words(scaled)}, 0.001 the others"


MethodOpt = Annotated[
    Method,
    typer.Option("--method", "-m", help="Learning method (ferl.methods; the methods are listed above)."),
]


Tau0Opt = Annotated[
    float | None,
    typer.Option(help="Initial softmax temperature tau0 (eq. 14).", show_default=f"{DEFAULT_TAU0:g}"),
]
SeedOpt = Annotated[
    int, typer.Option(min=0, help="Run seed (environment, initialisation and policy streams).")
]
OutOpt = Annotated[
    Path | None,
    typer.Option(
        "--out", "-o", help="Directory for the run's files.", show_default="runs/TASK-METHOD-seedSEED"
    ),
]
AlphaOpt = Annotated[float | None, typer.Option(help="Learning rate alpha.", show_default=_alpha_defaults())]
LamOpt = Annotated[float | None, typer.Option(help="Trace-decay rate lambda.", show_default=f"{LAMBDA:g}")]
HiddenOpt = Annotated[int | None, typer.Option(help="Hidden nodes K.", show_default=str(HIDDEN))]
ScaleOpt = Annotated[
    str | None,
    typer.Option(
        help="Scale Z of Q = -F/Z (or -<E>/Z): a number, or sqrt_inputs (sqrt(N_s)), hidden_aware "
        "(sqrt(N_s)*K/20) or learnable (Z learned from sqrt(N_s), step size --scale-alpha).",
        show_default=_scale_defaults(),
    ),
]
ScaleAlphaOpt = Annotated[
    float | None,
    typer.Option(
        min=0.0,
        help="Step size of a learned Z; with a number as --scale, > 0 learns Z from that number.",
        show_default=f"{DEFAULT_SCALE_ALPHA:g} with --scale learnable, else 0: Z fixed",
    ),
]
DtypeOpt = Annotated[Dtype, typer.Option(help="Floating-point type of the weights.")]
BiasOpt = Annotated[float, typer.Option(help="Std of the initial RBM biases (the paper is silent).")]
WeightInitOpt = Annotated[
    float,
    typer.Option(
        help="Std of the initial input weights W; 0.001 reads the paper's 'variance 0.001' as the std.",
        show_default="sqrt(0.001) = 0.0316, the paper's 0.001 read as a variance",
    ),
]
TracesOpt = Annotated[
    TraceType,
    typer.Option(help="Eligibility traces: the paper's accumulating, or replacing (Singh & Sutton 1996)."),
]
ProgressOpt = Annotated[bool, typer.Option("--progress/--no-progress", help="Show a progress bar.")]
OverwriteOpt = Annotated[
    bool, typer.Option("--overwrite", help="Replace a finished (or checkpointed) run in the --out directory.")
]
ResumeOpt = Annotated[
    bool,
    typer.Option(
        "--resume",
        help="Go on from the checkpoint of an interrupted run in --out (same options as the first time).",
    ),
]


def scale_value(scale):
    if scale is None or scale in SCALE_RULES:
        return scale
    try:
        value = float(scale)
    except ValueError:
        value = None
    if value is None or not value > 0 or value == float("inf"):
        fail(f"--scale must be a positive number or one of {', '.join(SCALE_RULES)}, got {scale!r}")
    return value


JobsOpt = Annotated[
    int | None,
    typer.Option(
        "--jobs", "-j", min=1, help="Parallel runs; 1 runs in this process.", show_default="all cores"
    ),
]
BackendOpt = Annotated[
    Backend,
    typer.Option(
        help="Where runs execute: a local process pool, or Ray tasks (needs the ray extra of ferl)."
    ),
]
AddressOpt = Annotated[
    str | None,
    typer.Option(help="Ray cluster address ('auto', 'ray://host:10001').", show_default="a local Ray"),
]
YesOpt = Annotated[
    bool, typer.Option("--yes", help="Run a sweep of more than 10,000 runs without refusing it.")
]
OnlyOpt = Annotated[
    list[str] | None,
    typer.Option(
        metavar="KEY=V[,V]",
        help="Only the runs whose recorded KEY (hidden, tau0, scale, n_goals, ...) is one of these "
        "values (repeat for more keys). With --runs and --methods: a part of a study first, into the "
        "same directory; the whole study later skips the runs it finished.",
        show_default="every run",
    ),
]
SweepOutOpt = Annotated[
    Path | None,
    typer.Option("--out", "-o", help="Sweep directory.", show_default="results/NAME of the sweep or preset"),
]


def parse_methods(methods):
    """The methods of a ``--methods a,b`` list (each of ferl.methods, repeats dropped); None for None."""
    if methods is None:
        return None
    names = tuple(methods_.METHODS)
    chosen = [m.strip() for m in methods.split(",") if m.strip()]
    bad = [m for m in chosen if m not in names]
    if bad or not chosen:
        fail(f"--methods: unknown method {bad[0] if bad else methods!r} (choose from {', '.join(names)})")
    return list(dict.fromkeys(chosen))
