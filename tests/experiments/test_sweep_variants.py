"""One-factor-at-a-time sweeps: ``[[variant]]`` tables, their checks, and the sensitivity table of one."""

import json
import math

import pytest
from typer.testing import CliRunner

from ferl.analysis.sensitivity import finished_summaries, sensitivity_markdown, sensitivity_rows
from ferl.cli import app
from ferl.experiments.sweep import expand_spec, preset_path, read_sweep_spec, run_id

OFAT = """
task = "gridworld"
methods = ["ferl"]
runs = 2
episodes = 6

[grid]
tau0 = 1.0
tauk = 0.001

[[variant]]
alpha = [0.001, 0.004]

[[variant]]
traces = ["accumulating", "replacing"]

[[variant]]
episodes = [6, 9]
"""


def write(tmp_path, text, name="ofat.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def settings(config):
    return (config.alpha, config.traces, config.episodes)


def test_variants_replace_grid_keys_one_at_a_time_and_share_the_baseline(tmp_path):
    spec = read_sweep_spec(write(tmp_path, OFAT))
    configs = expand_spec(spec)
    assert spec.n_runs == 2 * (2 + 2 + 2)  # each variant's points, the shared baseline counted per variant
    baseline = (0.001, "accumulating", 6)
    expected = [baseline, (0.004, "accumulating", 6), (0.001, "replacing", 6), (0.001, "accumulating", 9)]
    assert [settings(c) for c in configs[::2]] == expected  # in file order, each setting once
    assert [c.seed for c in configs] == [0, 1] * 4
    assert {(c.tau0, c.tauk) for c in configs} == {(1.0, 0.001)}  # [grid] holds for every variant
    assert len({run_id(c) for c in configs}) == len(configs) == 8


def test_top_level_episodes_override_leaves_a_variants_episodes(tmp_path):
    spec = read_sweep_spec(write(tmp_path, OFAT)).with_overrides(episodes=4)
    assert sorted({c.episodes for c in expand_spec(spec)}) == [4, 6, 9]


@pytest.mark.parametrize(
    ("edit", "key"),
    [
        (lambda t: t.replace("alpha = [0.001, 0.004]", "alpha = [0.001, -1.0]"), "variant[0].alpha"),
        (lambda t: t.replace("alpha = [0.001, 0.004]", "alhpa = 0.002"), "variant[0].alhpa"),
        (lambda t: t.replace('"replacing"]', '"replace"]'), "variant[1].traces"),
        (lambda t: t.replace("episodes = [6, 9]", "episodes = [6, 0]"), "variant[2].episodes"),
        (lambda t: t.replace("episodes = [6, 9]", "episodes = [6, 6]"), "variant[2].episodes"),
        (lambda t: "variant = 3\n" + t.split("[[variant]]")[0], "variant"),
        (lambda t: "variant = []\n" + t.split("[[variant]]")[0], "variant"),
        (lambda t: t.replace("tauk = 0.001", "tauk = 0.001\nepisodes = 5"), "grid.episodes"),
    ],
)
def test_a_bad_variant_names_its_key(tmp_path, edit, key):
    with pytest.raises(ValueError) as info:
        expand_spec(read_sweep_spec(write(tmp_path, edit(OFAT), name="bad.toml")))
    assert str(info.value).startswith(f"bad.toml: {key}: "), str(info.value)


def test_the_sensitivity_preset_is_one_factor_at_a_time_around_the_papers_ferl():
    configs = expand_spec(read_sweep_spec(preset_path("gridworld-sensitivity")), check_envs=False)
    baseline = {"alpha": 0.001, "weight_init_std": math.sqrt(0.001), "traces": "accumulating",
                "hidden": 20, "episodes": 50000}  # fmt: skip
    points = {}
    for c in configs:
        assert (c.method, c.tau0, c.tauk, c.gamma, c.lam, c.scale) == ("ferl", 1.0, 0.001, 0.96, 0.8, 1.0)
        point = {k: getattr(c, k) for k in baseline}
        points.setdefault(json.dumps(point, sort_keys=True), []).append(c.seed)
    assert all(seeds == list(range(10)) for seeds in points.values())
    varied = {}
    for text in points:
        point = json.loads(text)
        differs = [k for k in baseline if point[k] != baseline[k]]
        assert len(differs) <= 1, point  # one factor at a time
        for k in differs:
            varied.setdefault(k, set()).add(point[k])
    assert varied == {
        "alpha": {0.002, 0.004},
        "weight_init_std": {0.001},
        "traces": {"replacing"},
        "hidden": {10, 100},
        "episodes": {100000, 200000},
    }
    assert len(points) == 9 and len(configs) == 90


def test_cli_sweep_of_variants_and_its_sensitivity_table(tmp_path):
    out = tmp_path / "out"
    path = write(tmp_path, OFAT.replace("runs = 2", "runs = 1"))
    result = CliRunner().invoke(app, ["sweep", str(path), "--out", str(out), "-j", "1", "--no-progress"])
    assert result.exit_code == 0, result.output
    assert "4 runs into" in " ".join(result.output.split())
    keys, rows = sensitivity_rows(finished_summaries(out))
    assert keys == ["alpha", "episodes", "traces"]  # the defaults a run leaves unrecorded are filled in
    by_setting = {(r["alpha"], r["traces"], r["episodes"]): r for r in rows}
    assert set(by_setting) == {(0.001, "accumulating", 6), (0.004, "accumulating", 6),
                               (0.001, "replacing", 6), (0.001, "accumulating", 9)}  # fmt: skip
    for row in rows:
        assert row["runs"] == 1 and 0.0 <= row["greedy_optimal_fraction"] <= 1.0
        assert row["final_window_steps"] > 0  # all of these short runs' episodes are in the window
    text = sensitivity_markdown(out)
    assert "| alpha | episodes | traces | runs | success | reward (last 1,000) | steps (last 1,000) |" in text
    assert "| 0.001 | 6 | replacing | 1 |" in text
