"""``ferl reproduce TASK``: a study of the paper, the shipped sweep preset ``ferl/presets/TASK.toml`` (with
its ``TASK-quick.toml`` and ``TASK-extended.toml`` where they exist), then its report.

Every task of the table of tasks with a preset of its name gets its command (:func:`reproduce_command`),
its help and defaults read from the presets.
"""

from __future__ import annotations

import inspect
from pathlib import Path
from typing import Annotated

import typer

from ferl import methods as methods_
from ferl import tasks
from ferl.cli.app import fail, reproduce_app
from ferl.cli.options import (
    AddressOpt,
    Backend,
    BackendOpt,
    JobsOpt,
    OnlyOpt,
    ProgressOpt,
    SweepOutOpt,
    YesOpt,
    parse_methods,
)  # fmt: skip
from ferl.cli.sweep import _execute_sweep, _sweep_configs
from ferl.experiments.sweep_spec import preset_names, preset_path, read_sweep_spec

#: The forms of a preset ``NAME``: ``NAME-quick.toml`` (--quick) and ``NAME-extended.toml`` (--extended).
FORMS = ("quick", "extended")


def _reproduce(preset, given):
    """Run the preset ``preset`` (in the form that ``given``'s --quick or --extended chose) with the
    command's ``given`` options, then write its report."""
    from ferl.cli.report import write_report

    quick, extended = given.get("quick", False), given.get("extended", False)
    if quick and extended:
        fail("give --quick or --extended, not both (the extended study has no quick form)")
    name = f"{preset}-quick" if quick else f"{preset}-extended" if extended else preset
    method_list = parse_methods(given["methods"])
    overrides = dict(runs=given["runs"], episodes=given["episodes"], methods=method_list)
    try:
        configs = _sweep_configs(preset_path(name), given["only"], given["yes"], **overrides)
    except ValueError as exc:
        fail(exc)
    out = given["out"] or Path("results") / name
    run = [given[k] for k in ("jobs", "backend", "address", "progress")]
    outcome = _execute_sweep(configs, out, *run)
    if outcome.done or outcome.skipped:
        write_report(out)
    if not outcome.ok:
        raise typer.Exit(code=1)


MethodsOpt = Annotated[
    str | None,
    typer.Option(
        help=f"Comma list of methods, e.g. scaled-ferl,ferl (of {', '.join(methods_.METHODS)}).",
        show_default="the preset's: the paper's three; --extended: the four new ones",
    ),
]
QuickOpt = Annotated[bool, typer.Option("--quick", help="The reduced preset (<name>-quick.toml): minutes.")]
ExtendedOpt = Annotated[
    bool,
    typer.Option(
        "--extended",
        help="The new methods ("
        + ", ".join(m for m in methods_.METHODS if m not in methods_.PAPER_METHODS)
        + ") in the same study (<name>-extended.toml); compare with the paper's by the same --out.",
    ),
]


def _forms(preset):
    """The forms (:data:`FORMS`) that the preset ``preset`` has."""
    names = set(preset_names())
    return [form for form in FORMS if f"{preset}-{form}" in names]


def _preset_default(preset, what):
    """``"50000; quick: 6000"``: the number of runs or episodes of a shipped preset and of its quick form."""
    names = [preset, *(f"{preset}-quick" for form in _forms(preset) if form == "quick")]
    values = []
    for spec in map(read_sweep_spec, map(preset_path, names)):
        values.append(spec.episodes if what == "episodes" else len(spec.seeds))
    return "; ".join([str(values[0]), *(f"quick: {v}" for v in values[1:])])


def reproduce_help(preset):
    """The help of ``ferl reproduce PRESET``: the preset's description, and its extended form's."""
    text = f"{read_sweep_spec(preset_path(preset)).description}, then the report"
    if "extended" in _forms(preset):
        extended = read_sweep_spec(preset_path(f"{preset}-extended"))
        text += f" (--extended: the {len(extended.methods)} new methods, {extended.n_runs} runs)"
    return text + "."


def _options(preset):
    """``(name, annotation, default)`` of the options of ``ferl reproduce PRESET``."""
    runs = typer.Option(
        min=1, help="Runs (seeds 0..N-1) per setting.", show_default=_preset_default(preset, "runs")
    )
    episodes = typer.Option(
        min=1,
        help=f"Learning episodes per run (why this many: see {preset}.toml).",
        show_default=_preset_default(preset, "episodes"),
    )
    forms = _forms(preset)
    return [
        *([("quick", QuickOpt, False)] if "quick" in forms else []),
        *([("extended", ExtendedOpt, False)] if "extended" in forms else []),
        ("runs", Annotated[int | None, runs], None),
        ("episodes", Annotated[int | None, episodes], None),
        ("methods", MethodsOpt, None),
        ("out", SweepOutOpt, None),
        ("jobs", JobsOpt, None),
        ("backend", BackendOpt, Backend.local),
        ("address", AddressOpt, None),
        ("progress", ProgressOpt, True),
        ("yes", YesOpt, False),
        ("only", OnlyOpt, None),
    ]


def reproduce_command(preset):
    """The function of ``ferl reproduce PRESET``, its signature the options (typer reads them from it)."""

    def command(**given):
        _reproduce(preset, given)

    keyword = inspect.Parameter.KEYWORD_ONLY
    params = [inspect.Parameter(n, keyword, annotation=a, default=d) for n, a, d in _options(preset)]
    command.__name__ = command.__qualname__ = f"reproduce_{preset.replace('-', '_')}"
    command.__doc__ = reproduce_help(preset)
    command.__signature__ = inspect.Signature(params)
    return command


for _name in tasks.TASKS:
    if _name in preset_names():
        reproduce_app.command(_name, help=reproduce_help(_name))(reproduce_command(_name))
