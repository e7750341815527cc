"""The presets of the scale study and of the extended comparison, and a variant's ``methods``."""

from collections import Counter

import pytest

from ferl.experiments.sweep import expand_spec, preset_path, read_sweep_spec, run_id
from ferl.experiments.sweep_spec import parse_sweep_spec
from ferl.methods import PAPER_METHODS

NEW_METHODS = ("eerl", "scaled-eerl", "nnrl-silu", "nnrl-dsilu")
PAPER_SCHEDULES = {(t0, tk) for t0 in (0.5, 1.0, 2.0) for tk in (0.01, 0.001, 0.0005)}


def _expand(name):
    configs = expand_spec(read_sweep_spec(preset_path(name)))
    assert len({run_id(c) for c in configs}) == len(configs)  # distinct run ids
    return configs


@pytest.mark.parametrize(("name", "n_runs"), [("gridworld-scale", 680), ("gridworld-extended", 720),
                                              ("robot-extended", 80)])  # fmt: skip
def test_new_presets_parse_with_the_run_counts_their_comments_state(name, n_runs):
    configs = _expand(name)
    assert len(configs) == n_runs
    assert f"= {n_runs} runs" in preset_path(name).read_text().replace("\n#", "")


def test_scale_preset_is_k_by_z_rule_at_two_schedules_twenty_runs_each():
    configs = _expand("gridworld-scale")
    cells = Counter((c.method, c.hidden, c.scale, c.scale_alpha, c.tau0, c.tauk) for c in configs)
    assert set(cells.values()) == {20}
    assert {(c.tau0, c.tauk) for c in configs} == {(0.5, 0.01), (1.0, 0.001)}
    ferl = {k for k in cells if k[0] == "ferl"}
    assert {(k[1], k[2], k[3]) for k in ferl} == {(h, 1.0, 0.0) for h in (20, 100, 200)}
    scaled = {(k[1], k[2], k[3]) for k in cells if k[0] == "scaled-ferl"}
    fixed = {(h, 28.0, 0.0) for h in (20, 100, 200)} | {(100, 140.0, 0.0), (200, 280.0, 0.0)}
    learned = {(h, 28.0, step) for h in (20, 100, 200) for step in (0.01, 10.0, 100.0)}
    assert scaled == fixed | learned  # hidden_aware at K = 20 is sqrt_inputs: one run, not two
    assert all(c.alpha == 0.001 for c in configs if c.method == "ferl")


def test_extended_presets_hold_the_new_methods_at_the_papers_settings():
    grid = _expand("gridworld-extended")
    assert {c.method for c in grid} == set(NEW_METHODS)
    assert {(c.tau0, c.tauk) for c in grid} == PAPER_SCHEDULES
    assert set(Counter((c.method, c.tau0, c.tauk) for c in grid).values()) == {20}
    robot = _expand("robot-extended")
    assert set(Counter((c.method, c.env_kwargs["n_goals"]) for c in robot)) == {
        (m, g) for m in NEW_METHODS for g in (1, 4)
    }
    assert {c.seed for c in robot} == set(range(10)) and {c.episodes for c in robot} == {8000}
    assert not set(PAPER_METHODS) & {c.method for c in grid + robot}
    paper = read_sweep_spec(preset_path("gridworld"))
    assert {(c.seed, c.episodes) for c in grid} == {(s, paper.episodes) for s in paper.seeds}


SPEC = {
    "task": "gridworld",
    "methods": ["ferl", "scaled-ferl"],
    "runs": 2,
    "episodes": 5,
    "grid": {"hidden": [4, 8]},
    "variant": [{"methods": ["ferl"]}, {"methods": "scaled-ferl", "scale": ["sqrt_inputs", "learnable"]}],
}


def test_a_variant_runs_for_the_methods_it_names_and_overrides_keep_them():
    spec = parse_sweep_spec(SPEC)
    configs = expand_spec(spec, check_envs=False)
    assert spec.n_runs == len(configs) == 2 * 2 * (1 + 2)
    assert {c.scale for c in configs if c.method == "ferl"} == {1.0}
    assert Counter(c.scale_alpha > 0 for c in configs if c.method == "scaled-ferl") == {True: 4, False: 4}
    only = spec.with_overrides(methods=["scaled-ferl"])
    assert {c.method for c in expand_spec(only, check_envs=False)} == {"scaled-ferl"}
    assert only.n_runs == 8


def test_a_variant_naming_another_method_is_rejected():
    with pytest.raises(ValueError, match=r"variant\[0\]\.methods.*nnrl"):
        parse_sweep_spec(dict(SPEC, variant=[{"methods": ["nnrl"]}]))
