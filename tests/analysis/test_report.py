"""The report layer: files, tables computed from the stored runs, Figure 5's action types, Welch tests."""

from __future__ import annotations

import html
import json
import math
import re
import shutil
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from ferl.analysis import figure4, figure5, figure6, report_parts
from ferl.analysis import figure7 as rf
from ferl.analysis import paper_values as pv
from ferl.analysis.report import Run, differences_section, load_runs, write_report
from ferl.compiled import package_stamp
from ferl.envs.digit_floor import EAST, NORTH, SOUTH, STEPS_TO_GOAL, WEST, build_floor_tables
from ferl.experiments import results
from ferl.experiments.config import resolve_config
from ferl.experiments.train import train

GRID_SCHEDULES = ((0.5, 0.01), (1.0, 0.001))
N_GOALS = (1, 2, 3, 4)
ROBOT_EPISODES = 300


def robot_steps(method, n_goals, seed, episodes=ROBOT_EPISODES):
    """Synthetic steps per episode: a decay from 2000 to a floor that grows with the goals, plus noise."""
    rng = np.random.default_rng([seed, n_goals, len(method)])
    floor = {"scaled-ferl": 60.0, "ferl": 150.0, "nnrl": 90.0}[method] * (1 + 0.2 * n_goals)
    if method == "nnrl" and n_goals == 4 and seed == 0:
        floor = 1500.0  # one failed run
    t = np.arange(episodes)
    steps = floor + (2000 - floor) * np.exp(-t / 40) + rng.normal(0, 0.1 * floor, episodes)
    return np.clip(np.round(steps), 1, 2000).astype(np.int64)


def write_robot_run(directory, method, n_goals, seed, episodes=ROBOT_EPISODES):
    config = resolve_config("robot", method, episodes=episodes, seed=seed, env_kwargs={"n_goals": n_goals})
    steps = robot_steps(method, n_goals, seed, episodes)
    records = {
        "episode": np.arange(episodes),
        "reward": (steps < 2000).astype(float),
        "steps": steps,
        "tau": config.tau0 / (1 + config.tauk * np.arange(episodes)),
    }
    directory.mkdir(parents=True)
    results.write_episodes(directory / results.EPISODES_FILE, records)
    summary = {
        "config": config.to_dict(),
        "final_mean_steps": float(steps[-100:].mean()),
        "final_mean_reward": float(records["reward"][-100:].mean()),
        "diverged": False,
        "data_source": "synthetic",
        "ferl_version": "test",
        "files": results.file_list(directory, [results.EPISODES_FILE]),
    }
    results.write_json(directory / results.RUN_FILE, summary)


def write_robot_sweep(out):
    for method in pv.METHODS:
        for g in N_GOALS:
            for seed in range(3):
                write_robot_run(out / "runs" / f"robot-{method}-{g}-{seed}", method, g, seed)


@pytest.fixture(scope="module")
def sweep(tmp_path_factory):
    """Small real gridworld runs, synthetic robot runs, an unfinished run and a dot-directory."""
    out = tmp_path_factory.mktemp("sweep")
    for method in pv.METHODS:
        for tau0, tauk in GRID_SCHEDULES:
            for seed in (0, 1):
                fast = method == "scaled-ferl" and tau0 == 0.5
                config = resolve_config(
                    "gridworld", method, episodes=3000 if fast else 400, seed=seed, tau0=tau0, tauk=tauk
                )
                train(config, out / "runs" / f"{method}-{tau0}-{tauk}-{seed}")
    # Pretend one FERL run succeeded, so that Figure 6 has both panels (success is read from run.json).
    path = out / "runs" / "ferl-1.0-0.001-0" / results.RUN_FILE
    summary = json.loads(path.read_text())
    summary["success"] = True
    results.write_json(path, summary)
    write_robot_sweep(out)
    shutil.copytree(out / "runs" / "nnrl-0.5-0.01-0", out / "runs" / "unfinished")
    (out / "runs" / "unfinished" / results.RUN_FILE).unlink()
    shutil.copytree(out / "runs" / "nnrl-0.5-0.01-1", out / "runs" / ".hidden")
    files = write_report(out)
    return out, files


def test_report_files(sweep):
    out, files = sweep
    for name in ("figure4", "figure5", "figure6", "figure7", "markdown", "html"):
        assert files[name].is_file() and files[name].stat().st_size > 0, name
        assert files[name].parent == out / "report"
    md, page = files["markdown"].read_text(), files["html"].read_text()
    for n in (4, 5, 6, 7):
        assert f"Figure {n}" in md and f"Figure {n}" in page
        assert f"(figure{n}.png)" in md and f"<img src='figure{n}.png'" in page
    assert "Where ferl differs from the paper" in md and "Where ferl differs from the paper" in page
    assert "Skipped" not in md
    # the real gridworld runs record their code; the synthetic robot runs do not
    assert f"source (ferl_source_sha256, first 12 digits): {package_stamp()[:12]}, not recorded." in md
    runs, _ = load_runs(out)
    assert {r.name for r in runs}.isdisjoint({"unfinished", ".hidden"})
    assert len(runs) == 12 + 36


def test_success_table_equals_run_json(sweep):
    out, files = sweep
    direct = {}
    for path in (out / "runs").glob("*/run.json"):
        if path.parent.name.startswith("."):
            continue
        summary = json.loads(path.read_text())
        cfg = summary["config"]
        if cfg["task"] != "gridworld":
            continue
        key = (cfg["method"], (cfg["tau0"], cfg["tauk"]))
        k, n = direct.get(key, (0, 0))
        direct[key] = (k + bool(summary["success"]), n + 1)
    runs, _ = load_runs(out)
    assert figure4.success_rates(runs) == direct
    md = files["markdown"].read_text()
    for tau0, tauk in GRID_SCHEDULES:
        row = next(line for line in md.splitlines() if line.startswith(f"| {tau0:g} | {tauk:g} | "))
        cells = [c.strip() for c in row.strip("|").split("|")]
        for i, method in enumerate(pv.METHODS):
            k, n = direct[(method, (tau0, tauk))]
            assert cells[2 + i] == f"{k}/{n} ({100 * k / n:.0f}%)"
    # the paper's FERL average is over its 9 schedules: not compared with the average over 2
    assert "FERL average success over" not in md.replace("scaled FERL average success over", "")
    mean_scaled = np.mean(
        [direct[("scaled-ferl", s)][0] / direct[("scaled-ferl", s)][1] for s in GRID_SCHEDULES]
    )
    assert f"| scaled FERL average success over 2 of 9 schedules | 100% | {100 * mean_scaled:.0f}% |" in md


def _success_run(method, schedule, success):
    config = {"task": "gridworld", "method": method, "tau0": schedule[0], "tauk": schedule[1], "hidden": 20,
              "scale": 1.0, "seed": 0}  # fmt: skip
    return Run(Path(f"{method}-{schedule}-{success}"), {"config": config, "success": success})


def test_ferl_average_compared_with_the_paper_over_all_nine_schedules():
    # 3 of 9 schedules succeed in 1 of 2 runs: average 1/6, against the paper's 30% (two binomial SEs over
    # 18 runs: 22%, so it matches); the best, 50% at (0.5, 0.01), is at another schedule than the paper's
    runs = [_success_run("ferl", s, i == 0 and s in pv.SCHEDULES[:3]) for s in pv.SCHEDULES for i in range(2)]
    rows = {row[0]: row for row in figure4.success_section(runs)["tables"][1]["rows"]}
    assert rows["FERL average success over 9 of 9 schedules"][1:4] == ["30%", "17%", pv.MATCHES]
    assert rows["FERL best success (at τ0/τk)"][3].endswith("(best at another schedule)")
    fewer = [r for r in runs if r.schedule != pv.SCHEDULES[-1]]
    rows = {row[0] for row in figure4.success_section(fewer)["tables"][1]["rows"]}
    assert "FERL best success (at τ0/τk)" in rows
    assert not any(name.startswith("FERL average") for name in rows)


#: Figure 5's action types, written from the paper's text and Figure 2 (layout 1 4 7 / 2 5 8 / 3 6 9, a wall
#: between 1 and 4; premature entries into 5 from 2, 6 and 8).
PAPER_ACTION_TYPES = {
    1: {NORTH: "wall", EAST: "wall", SOUTH: "optimal", WEST: "wall"},
    2: {NORTH: "away", EAST: "negative", SOUTH: "optimal", WEST: "wall"},
    3: {NORTH: "away", EAST: "optimal", SOUTH: "wall", WEST: "wall"},
    6: {NORTH: "negative", EAST: "optimal", SOUTH: "wall", WEST: "away"},
    9: {NORTH: "optimal", EAST: "wall", SOUTH: "wall", WEST: "away"},
    8: {NORTH: "optimal", EAST: "wall", SOUTH: "away", WEST: "negative"},
    7: {NORTH: "wall", EAST: "wall", SOUTH: "away", WEST: "optimal"},
    4: {NORTH: "wall", EAST: "away", SOUTH: "optimal", WEST: "wall"},
}


def test_action_types_match_the_paper():
    for digit, types in PAPER_ACTION_TYPES.items():
        for action, kind in types.items():
            assert figure5.action_type(digit, action) == kind, (digit, action)


def test_optimal_q_values():
    gamma = 0.96
    assert figure5.optimal_q(1, "optimal", gamma) == pytest.approx(gamma**7)  # 8 steps from state 1
    assert figure5.optimal_q(1, "wall", gamma) == pytest.approx(gamma**8)
    assert figure5.optimal_q(2, "away", gamma) == pytest.approx(gamma**8)  # back to 1
    assert figure5.optimal_q(4, "optimal", gamma) == pytest.approx(1.0)
    assert figure5.optimal_q(8, "negative", gamma) == -0.01
    # The paper's formulas agree with value iteration on the floor's own tables.
    nxt, rew, term = build_floor_tables()
    v = np.zeros(9)
    for _ in range(200):
        q = rew + gamma * np.where(term, 0.0, v[nxt])
        v = q.max(axis=1)
        v[4] = 0.0
    for digit in pv.PATH.value:
        assert v[digit - 1] == pytest.approx(gamma ** (STEPS_TO_GOAL[digit] - 1))
        for action in range(4):
            kind = figure5.action_type(digit, action)
            assert figure5.optimal_q(digit, kind, gamma) == pytest.approx(q[digit - 1, action]), (
                digit,
                action,
            )


def test_welch_equals_scipy(sweep):
    rng = np.random.default_rng(3)
    a, b = rng.normal(50, 5, 10), rng.normal(70, 20, 10)
    expected = stats.ttest_ind(a, b, equal_var=False)
    assert rf.welch(a, b) == (pytest.approx(expected.statistic), pytest.approx(expected.pvalue))
    assert all(math.isnan(x) for x in rf.welch([1.0], [2.0, 3.0]))
    out, files = sweep
    md = files["markdown"].read_text()
    for g in N_GOALS:
        finals = {
            m: [float(robot_steps(m, g, s)[-100:].mean()) for s in range(3)] for m in ("scaled-ferl", "nnrl")
        }
        res = stats.ttest_ind(finals["scaled-ferl"], finals["nnrl"], equal_var=False)
        row = next(
            line
            for line in md.splitlines()
            if f"| {g} goal{'s' if g > 1 else ''}: scaled FERL vs NNRL |" in line
        )
        t = float(re.search(r"t = (-?[\d.]+)", row).group(1))
        assert t == pytest.approx(res.statistic, abs=0.006)
        assert rf._p_text(res.pvalue) in row


def test_failed_runs_and_threshold(sweep):
    _, files = sweep
    md = files["markdown"].read_text()
    assert "| 4 goals, NNRL: failed runs | 7/10 | 1/3 |" in md
    assert "| 2 goals, FERL: failed runs | 1/10 | 0/3 |" in md
    assert rf.failure_threshold([]) == 1000
    assert rf.failure_threshold([50.0, 60.0, 400.0]) == pytest.approx(180.0)
    assert rf.failure_threshold([900.0]) == 1000


class FakeRun:
    def __init__(self, rewards):
        self.rewards = np.asarray(rewards, dtype=float)

    def column(self, name):
        assert name == "reward"
        return self.rewards


def test_block_matrix():
    a, b = np.arange(300.0), np.arange(250.0) * 2
    mat = report_parts.block_matrix([FakeRun(a), FakeRun(b)], "reward", block=100)
    assert mat.shape == (2, 3)
    np.testing.assert_allclose(mat[0], [a[:100].mean(), a[100:200].mean(), a[200:].mean()])
    np.testing.assert_allclose(mat[1, :2], [b[:100].mean(), b[100:200].mean()])
    assert np.isnan(mat[1, 2])


def test_hidden_statistics():
    per = 20
    rng = np.random.default_rng(0)
    # Three active nodes coding states; seventeen silent ones.
    h = np.zeros((20, 8 * per))
    for i in range(8):
        h[:3, i * per : (i + 1) * per] = rng.uniform(0.2 * i / 8, 0.2 * i / 8 + 0.1, (3, per))
    assert figure6.silent_nodes(h) == 17
    between, within, index = figure6.separation(h)
    assert index == pytest.approx(between / within) and between > 0 and within > 0
    same = np.tile(h[:, :per], (1, 8))  # every state the same: no separation between states
    assert figure6.separation(same)[0] == pytest.approx(0.0)


def test_empty_or_unfinished_dir_raises(tmp_path):
    with pytest.raises(ValueError, match="no finished runs"):
        write_report(tmp_path)
    (tmp_path / "runs" / "half").mkdir(parents=True)
    (tmp_path / "runs" / "half" / results.EPISODES_FILE).write_bytes(b"")
    with pytest.raises(ValueError, match="no finished runs"):
        write_report(tmp_path)


def test_robot_only_report_leaves_out_the_digit_floor_sections(tmp_path):
    write_robot_sweep(tmp_path)
    files = write_report(tmp_path)
    assert "figure7" in files and "figure4" not in files and "figure5" not in files
    md, page = files["markdown"].read_text(), files["html"].read_text()
    assert "no gridworld runs" not in md + page
    assert section_titles(md) == section_titles(page)
    assert [t for t in section_titles(md) if t.startswith(("Figure", "Success"))] == [
        "Figure 7: robot navigation, steps to goal",
        "Figure 8: learned robot trajectories",
        "Figure 9: hidden activations along the paths",
    ]
    assert "Only the robot navigation (Figures 7-9) sections" in md


def test_gridworld_only_report_leaves_out_the_robot_sections(tmp_path):
    config = resolve_config("gridworld", "scaled-ferl", episodes=20, seed=0)
    train(config, tmp_path / "runs" / "grid")
    files = write_report(tmp_path)
    md, page = files["markdown"].read_text(), files["html"].read_text()
    assert "no robot runs" not in md + page
    assert section_titles(md) == section_titles(page)
    assert [t.split(":")[0] for t in section_titles(md) if t.startswith(("Figure", "Success"))] == [
        "Figure 4",
        "Success rates (section 3.1)",
        "Figure 5",
        "Figure 6",
    ]
    assert "Only the digit floor (Figures 4-6) sections" in md


def section_titles(text):
    """The section titles of report.md (``## ...``) or report.html (``<h2>...</h2>``)."""
    return re.findall(r"^## (.+)$", text, re.M) or [
        html.unescape(t) for t in re.findall(r"<h2>(.+?)</h2>", text)
    ]


@pytest.mark.parametrize("goals", [(1,), (1, 2), (1, 2, 4), (1, 2, 3, 4)])
def test_figure7_lays_out_one_labelled_panel_per_goal_setting(tmp_path, goals):
    """robot-quick has two goal settings: no empty panels, and every panel's x axis labelled."""
    for g in goals:
        for method in ("scaled-ferl", "ferl"):
            write_robot_run(tmp_path / "runs" / f"robot-{method}-{g}", method, g, 0)
    runs, _ = load_runs(tmp_path)
    groups = report_parts.group(runs, lambda r: (r.method, report_parts.n_goals(r)))
    finals = {k: [rf.final_steps(r) for r in v] for k, v in groups.items()}
    fig = rf.draw_figure7(groups, finals)
    fig.canvas.draw()
    panels = [ax for ax in fig.get_axes() if ax.get_title().endswith(("goal", "goals"))]
    assert sorted(ax.get_title() for ax in panels) == sorted(rf._goals_label(g) for g in goals)
    assert all(ax.get_visible() for ax in fig.get_axes())
    assert len(fig.get_axes()) == len(goals) + 1  # the panels and the bar chart, nothing hidden
    for ax in panels:
        assert ax.get_xlabel() == "episode"
        assert [t.get_text() for t in ax.get_xticklabels() if t.get_visible() and t.get_text()], (
            ax.get_title()
        )
    rows, columns = rf.panel_grid(len(goals))
    assert rows * columns == len(goals)


def test_differences_section(sweep):
    out, _ = sweep
    runs, _ = load_runs(out)
    section = differences_section(runs)
    assert section["title"] == "Where ferl differs from the paper"
    rows = section["tables"][0]["rows"]
    assert rows and all(not row[4].startswith(pv.MATCHES) for row in rows)
    # 400-episode FERL runs are far from the paper's 30% average success.
    assert any("FERL average success" in row[1] for row in rows)


def test_run_properties(sweep):
    out, _ = sweep
    run = Run(out / "runs" / "robot-nnrl-3-1", results.read_run(out / "runs" / "robot-nnrl-3-1"))
    assert (run.task, run.method, run.seed, rf.n_goals(run)) == ("robot", "nnrl", 1, 3)
    assert run.schedule == pv.ROBOT_SCHEDULES.value["nnrl"]
    assert len(run.episodes["steps"]) == ROBOT_EPISODES == run.n_episodes
    np.testing.assert_array_equal(run.column("steps"), robot_steps("nnrl", 3, 1))


def test_report_has_a_compute_table_and_optional_notes(sweep, tmp_path):
    out, files = sweep
    md = files["markdown"].read_text()
    assert "Compute: learning time summed over runs" in md
    notes = tmp_path / "notes.md"
    notes.write_text("Run on a 2-core test machine.\n\nTook 3 hours.\n")
    with_notes = write_report(out, notes=notes)["markdown"].read_text()
    assert "## Notes on this study" in with_notes and "Took 3 hours." in with_notes
    assert with_notes.index("Notes on this study") < with_notes.index("Figure 4")
    with pytest.raises(ValueError, match="notes file"):
        write_report(out, notes=tmp_path / "missing.md")
    write_report(out)  # the module's other tests read the report without notes


def test_compute_table_adds_cpu_time_only_where_runs_record_it():
    from types import SimpleNamespace

    from ferl.analysis.report import compute_table

    def run(method, wall, cpu=None):
        summary = {"wall_seconds": wall, "total_steps": 1000, "provenance": {"cpu": "AMD EPYC"}}
        if cpu is not None:
            summary["cpu_seconds"] = cpu
        return SimpleNamespace(task="gridworld", method=method, summary=summary)

    old = compute_table([run("ferl", 3600.0), run("nnrl", 1800.0)])
    assert "CPU time" not in old["headers"]  # reports of runs before cpu_seconds are drawn as they were
    assert old["rows"][0][2:4] == ["1.00 h", "1,000"]
    new = compute_table([run("ferl", 7200.0, 1800.0), run("ferl", 3600.0, 1800.0), run("nnrl", 1800.0)])
    column = new["headers"].index("CPU time")
    assert new["headers"][column - 1] == "learning time"
    by_method = {row[1]: row for row in new["rows"]}
    assert by_method["FERL"][2] == "3.00 h" and by_method["FERL"][column] == "1.00 h"
    assert by_method["NNRL"][column] == "not recorded"
    partial = compute_table([run("ferl", 3600.0, 900.0), run("ferl", 3600.0)])
    assert partial["rows"][0][partial["headers"].index("CPU time")] == "0.25 h (1 of 2 runs)"


def test_figure7_table_leaves_diverged_runs_out_of_the_steps_and_counts_them_as_failed(tmp_path):
    for seed in range(3):
        write_robot_run(tmp_path / "runs" / f"robot-scaled-ferl-{seed}", "scaled-ferl", 1, seed)
        write_robot_run(tmp_path / "runs" / f"robot-nnrl-{seed}", "nnrl", 1, seed)
    broken = tmp_path / "runs" / "robot-nnrl-0"  # stopped after its first episode, 36 steps
    summary = results.read_run(broken)
    summary.update(diverged=True, diverged_episode=1, final_mean_steps=36.0, failed_pairs=["diverged"])
    results.write_json(broken / results.RUN_FILE, summary)
    runs, _ = load_runs(tmp_path)
    table = rf.figure7_section(runs, None)["tables"][0]
    row = next(r for r in table["rows"] if r[1] == "NNRL")
    headers = table["headers"]
    kept = [rf.final_steps(r) for r in runs if r.method == "nnrl" and not r.summary["diverged"]]
    assert row[headers.index("runs")] == "3" and row[headers.index("diverged")] == "1"
    assert row[headers.index("mean steps")] == f"{np.mean(kept):.1f}"  # the two that learned
    failed, total = row[headers.index("failed")].split("/")
    assert total == "3" and int(failed) >= 1  # the diverged run is one of the failed
