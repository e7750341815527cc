"""The report with methods beyond the paper's three and with a scale study: labels, colours and order from
ferl.methods, the extended comparison and the scale study sections, on synthetic runs and on a tiny sweep."""

from __future__ import annotations

import numpy as np
import pyarrow.parquet as pq
import pytest
from typer.testing import CliRunner

from ferl.analysis import extended, figure4, figure5, figure6, report_parts
from ferl.analysis.report import build_sections, load_runs
from ferl.cli import app
from ferl.experiments import results
from ferl.experiments.config import resolve_config
from ferl.methods import METHODS, PAPER_METHODS

EPISODES = 400


def write_grid_run(directory, method, seed, *, success, reach_at=200, **settings):
    """A synthetic digit floor run: reward 0 until ``reach_at``, then 1; run.json as train writes it."""
    config = resolve_config(
        "gridworld", method, episodes=EPISODES, seed=seed, tau0=0.5, tauk=0.01, **settings
    )
    reward = (np.arange(EPISODES) >= reach_at).astype(float)
    steps = np.where(reward > 0, 8 + seed, 1000).astype(np.int64)
    records = {
        "episode": np.arange(EPISODES),
        "reward": reward,
        "steps": steps,
        "tau": np.full(EPISODES, 0.1),
    }
    directory.mkdir(parents=True)
    results.write_episodes(directory / results.EPISODES_FILE, records)
    summary = {
        "config": config.to_dict(),
        "episodes_done": EPISODES,
        "final_mean_steps": float(steps[-100:].mean()),
        "final_mean_reward": float(reward[-100:].mean()),
        "success": success,
        "diverged": False,
        "data_source": "synthetic",
        "ferl_version": "test",
        "files": results.file_list(directory, [results.EPISODES_FILE]),
    }
    if config.scale_alpha:
        summary["final_scale"] = 30.0 + seed
    results.write_json(directory / results.RUN_FILE, summary)


@pytest.fixture(scope="module")
def synthetic(tmp_path_factory):
    """The scale study's cells at K = 20 and 100 (FERL Z = 1; scaled FERL sqrt_inputs, hidden_aware,
    learnable), 2 seeds each, and two new methods at their own settings."""
    out = tmp_path_factory.mktemp("synthetic")
    cells = [
        ("ferl", {"hidden": 20}, False, 300),
        ("ferl", {"hidden": 100}, False, 350),
        ("scaled-ferl", {"hidden": 20}, True, 100),
        ("scaled-ferl", {"hidden": 20, "scale": "learnable"}, True, 150),
        ("scaled-ferl", {"hidden": 100}, True, 250),
        ("scaled-ferl", {"hidden": 100, "scale": "hidden_aware"}, False, 390),
        ("scaled-ferl", {"hidden": 100, "scale": "learnable"}, True, 200),
        ("scaled-ferl", {"hidden": 100, "scale": "learnable", "scale_alpha": 10.0}, True, 200),
        ("eerl", {}, False, 1000),
        ("nnrl-silu", {}, True, 120),
    ]
    for i, (method, settings, success, reach_at) in enumerate(cells):
        for seed in (0, 1):
            write_grid_run(out / "runs" / f"r{i}-{seed}", method, seed, success=success and seed == 0,
                           reach_at=reach_at, **settings)  # fmt: skip
    runs, _ = load_runs(out)
    return runs


def test_methods_have_their_labels_order_and_distinct_colours():
    assert report_parts.ordered_methods(reversed(list(METHODS))) == list(METHODS)
    assert report_parts.ordered_methods(["zzz", "nnrl-dsilu", "ferl"]) == ["ferl", "nnrl-dsilu", "zzz"]
    assert [report_parts.label(m) for m in PAPER_METHODS] == ["scaled FERL", "FERL", "NNRL"]
    assert report_parts.label("nnrl-silu") == METHODS["nnrl-silu"].label
    colours = [report_parts.method_color(m) for m in METHODS]
    assert len(set(colours)) == len(colours)
    assert colours[:3] == ["tab:red", "tab:blue", "tab:green"]  # the paper's three as before


def test_scale_rules_and_paper_settings_are_read_off_the_config(synthetic):
    by = {(r.method, r.config["hidden"], report_parts.scale_rule(r)) for r in synthetic}
    assert ("scaled-ferl", 100, "hidden_aware") in by and ("scaled-ferl", 20, "learnable") in by
    assert ("ferl", 20, "1") in by and ("nnrl-silu", 20, "none") in by
    assert ("scaled-ferl", 100, "learnable, step 10") in by  # another step size than the default
    paper = {(r.method, r.config["hidden"], report_parts.scale_rule(r)) for r in synthetic
             if report_parts.is_paper_setting(r)}  # fmt: skip
    assert paper == {("ferl", 20, "1"), ("scaled-ferl", 20, "sqrt_inputs"), ("eerl", 20, "1"),
                     ("nnrl-silu", 20, "none")}  # fmt: skip


def test_scale_study_section_has_a_row_per_k_and_z_rule(synthetic, tmp_path):
    assert extended.has_scale_study(synthetic)
    sec = extended.scale_section(synthetic, tmp_path)
    assert sec["skipped"] is None and (tmp_path / "scale_study.png").stat().st_size > 0
    (table,) = sec["tables"]
    rows = {(r[2], r[3], r[4]): r for r in table["rows"]}
    assert len(rows) == len(table["rows"]) == 10  # the 8 cells above + the two new methods at K = 20
    at_100 = [r[3] for r in table["rows"] if r[2] == "100"]
    assert at_100 == ["1", "sqrt_inputs", "hidden_aware", "learnable", "learnable, step 10"]  # their order
    row = rows[("100", "learnable", "scaled FERL")]
    headers = table["headers"]
    assert row[headers.index("runs")] == "2" and row[headers.index("success")] == "1/2 (50%)"
    assert row[headers.index(f"episodes to reward {extended.CLOSE_TO_ONE}")] == "300"  # blocks 200..299 hit
    assert row[headers.index("learned Z")].startswith("30.50 ± 0.50")
    assert row[headers.index("final steps")].startswith("8.5 ± 0.5")
    assert rows[("100", "hidden_aware", "scaled FERL")][headers.index("success")] == "0/2 (0%)"
    assert rows[("20", "1", "FERL")][headers.index("learned Z")] == "—"


def test_scale_figure_starts_the_hidden_aware_line_at_sqrt_inputs_k20(synthetic, tmp_path, monkeypatch):
    # hidden_aware equals sqrt_inputs at K = 20 (the sweep deduplicates those runs), so its line starts there
    cells = extended.scale_cells(synthetic)
    setting = ("gridworld", (0.5, 0.01))
    assert (*setting, 20, "hidden_aware", "scaled-ferl") not in cells
    assert extended._plotted_cell(cells, *setting, 20, "hidden_aware", "scaled-ferl") == (
        *setting, 20, "sqrt_inputs", "scaled-ferl")  # fmt: skip
    assert extended._plotted_cell(cells, *setting, 20, "learnable, step 10", "scaled-ferl") is None
    drawn = []
    original = extended._success
    monkeypatch.setattr(extended, "_success", lambda members: drawn.append(members) or original(members))
    extended.plot_scale_study(cells, extended._episodes_to_reward_per_cell(cells), tmp_path / "s.png")
    sqrt_20 = cells[(*setting, 20, "sqrt_inputs", "scaled-ferl")]
    assert sum(m is sqrt_20 for m in drawn) == 2  # its own line's point and the hidden-aware line's


def test_paper_figures_use_only_each_methods_own_settings(synthetic, monkeypatch):
    given = {}
    for module in (figure5, figure6):  # they load the learned weights, which synthetic runs do not have
        name = module.__name__.rsplit(".", 1)[1]
        monkeypatch.setattr(module, f"{name}_section", lambda runs, _, n=name: given.setdefault(n, runs) and {
            "title": n, "text": [], "figure": None, "tables": [], "skipped": None})  # fmt: skip
    titles = [s["title"] for s in build_sections(synthetic)]
    assert all(report_parts.is_paper_setting(r) for r in given["figure5"])
    assert len(given["figure5"]) == 8  # 4 methods at their own settings x 2 seeds
    rates = figure4.success_rates(given["figure5"])
    assert rates[("scaled-ferl", (0.5, 0.01))] == (1, 2)  # K = 100 and learnable runs are not pooled in
    assert any(t.startswith("Scale study") for t in titles)
    assert any(t.startswith("Extended comparison, digit floor") for t in titles)


def test_extended_section_lists_the_new_methods_beside_the_papers(synthetic, tmp_path):
    sec = extended.extended_section(synthetic, tmp_path, "gridworld")
    assert (tmp_path / "extended_gridworld.png").stat().st_size > 0
    per_setting, overall = sec["tables"]
    methods = [r[2] for r in per_setting["rows"]]
    assert methods == ["scaled FERL", "FERL", "EERL", "NNRL SiLU"]  # K = 20, own Z only; table order
    eerl = next(r for r in per_setting["rows"] if r[2] == "EERL")
    assert eerl[3] == "after the paper" and eerl[5] == "0/2 (0%)" and eerl[6] == "not reached"
    assert [r[0] for r in overall["rows"]] == methods
    assert extended.extended_section(synthetic, None, "robot")["skipped"]


def test_no_extra_sections_for_the_papers_methods_at_their_settings(synthetic):
    paper = [r for r in synthetic if r.method in PAPER_METHODS and report_parts.is_paper_setting(r)]
    assert not extended.has_scale_study(paper) and not extended.has_new_methods(paper)


TINY_SWEEP = """
task = "gridworld"
methods = ["eerl", "nnrl-dsilu"]
runs = 2
episodes = 20

[grid]
tau0 = 0.5
tauk = 0.01

[[variant]]

[[variant]]
methods = ["eerl"]
scale = "learnable"
"""


def test_ferl_report_on_a_tiny_sweep_of_new_methods(tmp_path):
    spec = tmp_path / "tiny.toml"
    spec.write_text(TINY_SWEEP)
    out = tmp_path / "out"
    runner = CliRunner()
    result = runner.invoke(app, ["sweep", str(spec), "--out", str(out), "--jobs", "1", "--no-progress"])
    assert result.exit_code == 0, result.output
    assert len(list((out / "runs").iterdir())) == 6
    result = runner.invoke(app, ["report", str(out)])
    assert result.exit_code == 0, result.output
    md = (out / "report" / "report.md").read_text()
    for name in ("EERL", "NNRL dSiLU"):
        assert f"| gridworld | {name} |" in md  # the overview lists the new methods
    assert "## Extended comparison, digit floor" in md and "## Scale study" in md
    for figure in ("figure4", "extended_gridworld", "scale_study"):
        assert (out / "report" / f"{figure}.png").stat().st_size > 0, figure
    assert "learnable" in md
    runs, _ = load_runs(out)
    assert sum(r.config.get("scale_alpha", 0) > 0 for r in runs) == 2  # the learnable variant, 2 seeds
    table = pq.read_table(out / "summary.parquet").to_pylist()
    learned = [row for row in table if row["scale_alpha"] > 0]
    assert len(learned) == 2 and all(row["final_scale"] >= 1.0 for row in learned)
    assert {row["scale_alpha"] for row in table if row not in learned} == {0.0}


def test_the_robot_study_is_no_scale_study():
    """sqrt(N_s) differs between the robot's goal settings: one rule for the method, not several Z."""
    from types import SimpleNamespace

    runs = [
        SimpleNamespace(
            task="robot", method=m, config=resolve_config("robot", m, env_kwargs={"n_goals": g}).to_dict()
        )
        for m in PAPER_METHODS
        for g in (1, 2, 3, 4)
    ]
    assert len({r.config["scale"] for r in runs if r.method == "scaled-ferl"}) == 4
    assert not extended.has_scale_study(runs)


def test_final_figures_leave_out_diverged_runs():
    from types import SimpleNamespace

    runs = [
        SimpleNamespace(summary={"final_mean_steps": 100.0, "diverged": False}),
        SimpleNamespace(summary={"final_mean_steps": 36.0, "diverged": True}),  # its one episode before NaN
        SimpleNamespace(summary={"final_mean_steps": 120.0}),  # older runs without the key: not diverged
    ]
    assert extended._final(runs, "final_mean_steps") == [100.0, 120.0]
    assert extended._diverged(runs) == "1"
