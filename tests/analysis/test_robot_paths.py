"""Figures 8 and 9: which runs are shown, the path and activation statistics, the report sections.

Synthetic robot runs carry hand-made trajectories whose properties are known: FERL takes different actions
on the two paths and codes each action with one hidden node (the rest silent); scaled FERL takes the same
actions at corresponding positions and its activations vary with the position. Every verdict must match.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy.spatial.distance import jensenshannon

from ferl.analysis import figure8, figure9
from ferl.analysis.report import load_runs, write_report
from ferl.experiments import results
from ferl.experiments.config import resolve_config

K = 20
N_STEPS = 60


def _path(case):
    """A straight path from the start area centre into the goal area; N->SW is S->NE turned by 180°."""
    t = np.linspace(0.0, 1.0, N_STEPS + 1)
    x, y = 0.9 * t, -0.85 + 1.75 * t
    heading = np.full_like(t, math.atan2(1.75, 0.9))
    if case == "N->SW":
        x, y, heading = -x, -y, heading - math.pi
    return x, y, heading


def _actions(method, case):
    i = np.arange(N_STEPS)
    if method == "scaled-ferl":
        return np.array([2, 2, 1, 3])[i % 4]
    if case == "S->NE":  # straight at first, then only curve right and rotate left
        return np.where(i < N_STEPS // 10, 2, np.where(i % 2, 1, 4))
    return np.array([3, 2, 0])[i % 3]


def _hidden(method, actions, x, y):
    h = np.zeros((len(x), K))
    if method == "ferl":
        h[np.arange(len(actions)), actions] = 0.9  # node a codes action a
        return h
    w = np.random.default_rng(1).normal(0, 3, (K, 3))
    return 1 / (1 + np.exp(-(w[:, 0] * x[:, None] + w[:, 1] * y[:, None] + w[:, 2])))


def trajectory_table(method, cases=figure8.CASES):
    table = {k: [] for k in ("case", "step", "x", "y", "heading", "action")}
    hidden = []
    for case in cases:
        x, y, heading = _path(case)
        actions = np.append(_actions(method, case), -1)
        table["case"] += [case] * len(x)
        table["step"] += list(range(len(x)))
        for key, values in (("x", x), ("y", y), ("heading", heading), ("action", actions)):
            table[key] += list(values)
        hidden.append(_hidden(method, actions[:-1], x, y))
    out = {k: np.array(v) for k, v in table.items()}
    h = np.concatenate(hidden)
    out.update({f"h{k}": h[:, k] for k in range(K)})
    return out


def write_run(root, method, n_goals, seed, cases=figure8.CASES, trajectories=True):
    directory = root / "runs" / f"robot-{method}-{n_goals}-{seed}"
    config = resolve_config("robot", method, episodes=200, seed=seed, env_kwargs={"n_goals": n_goals})
    steps = 100 + np.random.default_rng([seed, n_goals]).integers(-20, 20, 200)
    records = {"episode": np.arange(200), "reward": np.ones(200), "steps": steps, "tau": np.ones(200)}
    directory.mkdir(parents=True)
    results.write_episodes(directory / results.EPISODES_FILE, records)
    if trajectories:
        results.write_episodes(directory / results.TRAJECTORIES_FILE, trajectory_table(method, cases))
    summary = {
        "config": config.to_dict(),
        "final_mean_steps": 100.0,
        "final_mean_reward": 1.0,
        "diverged": False,
        "success": True,
        "failed_pairs": [],
        "evaluation": {c: {"reached": True, "steps": N_STEPS} for c in cases} if trajectories else {},
        "ferl_version": "test",
        "files": results.file_list(
            directory, [results.EPISODES_FILE] + ([results.TRAJECTORIES_FILE] if trajectories else [])
        ),
    }
    results.write_json(directory / results.RUN_FILE, summary)
    return directory


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    out = tmp_path_factory.mktemp("paths")
    for method in figure8.FIGURE_METHODS:
        write_run(out, method, 2, 0)
        write_run(out, method, 2, 1)
        write_run(out, method, 3, 0)
    return out, write_report(out)


def comparison_rows(md, figure):
    part = md.split(f"**Figure {figure} against the paper**")[1].split("\n## ")[0]
    return [line for line in part.splitlines() if line.startswith("| ") and not line.startswith("| quantity")]


def test_report_draws_figures_8_and_9(report):
    out, files = report
    for name in ("figure8", "figure9"):
        assert files[name] == out / "report" / f"{name}.png" and files[name].stat().st_size > 0
    md = files["markdown"].read_text()
    assert md.index("## Figure 7") < md.index("## Figure 8") < md.index("## Figure 9")
    assert "(figure8.png)" in md and "(figure9.png)" in md
    for figure in (8, 9):
        rows = comparison_rows(md, figure)
        assert len(rows) >= 4
        assert all("| matches |" in row for row in rows), rows
    runs, _ = load_runs(out)
    ferl = figure8.read_trajectories(next(r for r in runs if r.name == "robot-ferl-2-0"))
    counts = [np.bincount(_actions("ferl", c), minlength=5) for c in figure8.CASES]
    js = jensenshannon(counts[0] / counts[0].sum(), counts[1] / counts[1].sum(), base=2)
    assert figure8.js_distance(*(figure8.action_counts(ferl[c]) for c in figure8.CASES)) == pytest.approx(js)
    assert f"FERL {js:.2f} vs scaled FERL 0.00" in md
    assert "scaled FERL 100% of" in md  # same actions at corresponding positions


def test_chosen_runs_prefer_two_goals_then_seed(report, tmp_path):
    out, _ = report
    runs, _ = load_runs(out)
    chosen = figure8.chosen_runs(runs)
    assert {m: r.name for m, (r, _) in chosen.items()} == {
        "ferl": "robot-ferl-2-0",
        "scaled-ferl": "robot-scaled-ferl-2-0",
    }
    # No 2-goal runs: the 3-goal run with both paths, before a 1-goal run that has only N->SW.
    write_run(tmp_path, "ferl", 1, 0, cases=("N->SW",))
    write_run(tmp_path, "ferl", 4, 0)
    write_run(tmp_path, "ferl", 3, 5)
    write_run(tmp_path, "ferl", 2, 0, trajectories=False)
    runs, _ = load_runs(tmp_path)
    run, traj = figure8.chosen_runs(runs)["ferl"]
    assert run.name == "robot-ferl-3-5" and set(traj) == set(figure8.CASES)
    assert "no 2-goal run" in figure8.run_caption(run, traj)
    one = [r for r in runs if r.name == "robot-ferl-1-0"]
    run, traj = figure8.chosen_runs(one)["ferl"]
    assert list(traj) == ["N->SW"] and "only N->SW" in figure8.run_caption(run, traj)
    section = figure8.figure8_section(one, None)
    assert section["figure"] is None and any(
        "scaled FERL: its panel is left out" in t for t in section["text"]
    )


def test_no_trajectories_says_so(tmp_path):
    write_run(tmp_path, "ferl", 2, 0, trajectories=False)
    runs, _ = load_runs(tmp_path)
    for section in (figure8.figure8_section(runs, tmp_path), figure9.figure9_section(runs, tmp_path)):
        assert section["figure"] is None and not section["tables"] and section["skipped"] is None
        assert "not drawn" in section["text"][0] and results.TRAJECTORIES_FILE in section["text"][0]
    assert "no robot runs" in figure8.figure8_section([], None)["skipped"]
    assert "no robot runs" in figure9.figure9_section([], None)["skipped"]


def test_path_statistics():
    x, y, heading = _path("S->NE")
    actions = np.append(_actions("scaled-ferl", "S->NE"), -1)
    a = {"x": x, "y": y, "heading": heading, "action": actions}
    b = figure8.rotate_half_turn(a)
    assert figure8.corresponding_agreement(a, b) == (1.0, 2 * N_STEPS)
    other = dict(b, action=np.append((actions[:-1] + 1) % 5, -1))
    assert figure8.corresponding_agreement(a, other)[0] == 0.0
    far = dict(a, x=a["x"] + 5)  # no corresponding positions
    share, matched = figure8.corresponding_agreement(a, figure8.rotate_half_turn(far))
    assert math.isnan(share) and matched == 0
    assert figure8.js_distance([1, 0, 0, 0, 0], [0, 1, 0, 0, 0]) == pytest.approx(1.0)
    assert figure8.js_distance([2, 1, 0, 0, 0], [4, 2, 0, 0, 0]) == pytest.approx(0.0, abs=1e-7)
    assert math.isnan(figure8.js_distance([0] * 5, [1, 0, 0, 0, 0]))
    acts = np.array([2, 2, 1, 4, 1, 4, 0, 1, -1])
    assert figure8.later_share({"action": acts}, (1, 4)) == pytest.approx(5 / 6)


def test_activation_statistics():
    rng = np.random.default_rng(0)
    actions = rng.integers(0, 5, 400)
    coded = np.zeros((K, actions.size))
    coded[actions, np.arange(actions.size)] = 0.9  # node a = action a
    eta = figure9.correlation_ratio(coded, actions)
    np.testing.assert_allclose(eta[:5], 1.0)
    assert np.all(np.isnan(eta[5:]))  # constant nodes
    assert figure9.mean_eta2(coded, actions) == pytest.approx(1.0)
    assert figure9.within_action_spread(coded, actions) == pytest.approx(0.0)
    assert figure9.action_nodes(coded, actions)[3][0] == 3
    noise = rng.uniform(0, 1, (K, actions.size))  # unrelated to the action
    assert figure9.mean_eta2(noise, actions) < 0.05
    # eta^2 against its definition for one node
    node = noise[0]
    means = {a: node[actions == a].mean() for a in range(5)}
    between = sum((actions == a).sum() * (m - node.mean()) ** 2 for a, m in means.items())
    assert figure9.correlation_ratio(noise, actions)[0] == pytest.approx(
        between / ((node - node.mean()) ** 2).sum()
    )
    assert math.isnan(figure9.mean_eta2(noise, np.zeros(actions.size, dtype=int)))


def test_a_real_run(tiny_robot_run, tmp_path):
    runs, _ = load_runs(tiny_robot_run)
    (run,) = runs
    traj = figure8.read_trajectories(run)
    assert list(traj) == list(figure8.CASES)
    evaluation = json.loads((run.path / results.RUN_FILE).read_text())["evaluation"]
    for case, path in traj.items():
        assert path["hidden"].shape == (evaluation[case]["steps"] + 1, K)
        assert path["action"][-1] == -1 and np.all(path["action"][:-1] >= 0)
        assert (path["x"][0], path["heading"][0]) == pytest.approx(
            (0.0, -math.pi / 2 if case == "S->NE" else math.pi / 2)
        )
    s8 = figure8.figure8_section(runs, tmp_path)
    s9 = figure9.figure9_section(runs, tmp_path)
    assert s8["figure"].is_file() and s9["figure"].is_file()
    assert [row[3] for row in s8["tables"][0]["rows"]] == list(figure8.CASES)
    assert any("FERL: its panel is left out" in t for t in s8["text"])
