"""A part of a sweep: ``ferl sweep --runs/--methods/--only`` (``sweep_spec.parse_only``, ``select_runs``),
whose runs keep the ids of the whole sweep, so that the whole sweep later skips them."""

import pytest
from typer.testing import CliRunner

from ferl.cli import app
from ferl.experiments.sweep import (
    expand_spec,
    parse_only,
    preset_path,
    read_sweep_spec,
    run_id,
    select_runs,
)

SMALL = """
task = "gridworld"
methods = ["scaled-ferl", "ferl"]
runs = 2
episodes = 4

[grid]
tau0 = [0.5, 1.0]
tauk = 0.01
"""


def test_parse_only_reads_values_as_toml_and_strings():
    assert parse_only(["hidden=100,200", "tau0=0.5", "dtype=float32", "hidden=20"]) == {
        "hidden": (100, 200, 20),
        "tau0": (0.5,),
        "dtype": ("float32",),
    }
    for bad in ("hidden", "=100", "hidden=", "hidden=,"):
        with pytest.raises(ValueError, match="expected KEY=VALUE"):
            parse_only([bad])


def test_the_selected_runs_are_the_whole_sweeps_own():
    spec = read_sweep_spec(preset_path("gridworld-scale"))
    whole = expand_spec(spec)
    part = select_runs(
        expand_spec(spec.with_overrides(runs=4, methods=["ferl"])), parse_only(["hidden=100,200"])
    )
    assert len(part) == 2 * 2 * 4  # K x schedules x seeds 0-3, plain FERL only
    assert {(c.method, c.hidden, c.seed) for c in part} == {
        ("ferl", k, s) for k in (100, 200) for s in range(4)
    }
    assert {run_id(c) for c in part} <= {run_id(c) for c in whole}
    assert len(select_runs(whole, parse_only(["scale=1", "tau0=1"]))) == 3 * 20  # 1 == 1.0, by value
    assert select_runs(whole, {}) == whole


def test_env_options_select_at_their_default_when_not_recorded():
    configs = expand_spec(read_sweep_spec(preset_path("robot-extended")))
    one = select_runs(configs, parse_only(["n_goals=1"]))
    assert one and {c.env_kwargs["n_goals"] for c in one} == {1}
    configs = expand_spec(read_sweep_spec(preset_path("gridworld-scale")))
    assert select_runs(configs, parse_only(["images_per_state=20"])) == configs  # the default, not recorded


def test_a_bad_selection_names_the_key_or_value():
    configs = expand_spec(read_sweep_spec(preset_path("gridworld-scale")))
    with pytest.raises(ValueError, match=r"scale\.toml: --only hidden: no run of the sweep has hidden = 300 "
                                         r"\(its values: 20, 100, 200\)"):  # fmt: skip
        select_runs(configs, parse_only(["hidden=300"]), "scale.toml")
    with pytest.raises(ValueError, match=r"--only n_goals: unknown key \(known: alpha, .*tau0"):
        select_runs(configs, parse_only(["n_goals=1"]))


def test_cli_runs_a_part_first_and_the_whole_sweep_skips_it(tmp_path):
    path = tmp_path / "small.toml"
    path.write_text(SMALL)
    out = tmp_path / "out"
    runner = CliRunner()
    args = ["sweep", str(path), "--out", str(out), "-j", "1", "--no-progress"]
    part = runner.invoke(app, [*args, "--runs", "1", "--methods", "ferl", "--only", "tau0=1.0"])
    assert part.exit_code == 0, part.output
    assert "1 runs into" in " ".join(part.output.split())
    (done,) = [p for p in (out / "runs").iterdir() if not p.name.startswith(".")]
    whole = runner.invoke(app, args)
    assert whole.exit_code == 0, whole.output
    assert "8 runs into" in " ".join(whole.output.split()) and "1 finished already" in whole.output
    assert done.name in {p.name for p in (out / "runs").iterdir()}
    bad = runner.invoke(app, [*args, "--only", "hidden=30"])
    assert bad.exit_code == 2 and "no run of the sweep has hidden = 30" in bad.output
    bad = runner.invoke(app, [*args, "--methods", "sarsa"])
    assert bad.exit_code == 2 and "unknown method" in bad.output
