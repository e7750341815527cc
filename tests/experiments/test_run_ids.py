"""Run ids stay what they were when RunConfig gains fields (issue 12): long studies resume into run
directories named by those ids. The ids below were computed on commit 562bbb0, before ``weight_init_std``
and ``traces`` existed."""

import hashlib
import json
import math

import pytest

from ferl.experiments.config import RECORDED_UNLESS_DEFAULT, RunConfig, resolve_config
from ferl.experiments.sweep_spec import expand_spec, preset_path, read_sweep_spec, run_id

#: Per shipped preset (unchanged since 562bbb0): number of runs, the first 16 hex digits of the sha256 of
#: the sorted run ids joined by commas, and the ids of its first two runs.
PRESET_IDS_562BBB0 = {
    "gridworld": (540, "b0f24bbb6410bcc6", ["2ccb5d91ae7b", "880d65f5ab67"]),
    "gridworld-quick": (24, "efb4b404fd9adbfe", ["b883bd1e5755", "aa7ca21e4e7f"]),
    "robot": (120, "9383daf162f56907", ["f13dc762b1f4", "0e12633dc0dc"]),
    "robot-quick": (12, "a8ef5fd6199d2b4f", ["eae97d75abd9", "90c73d6d1767"]),
}

#: Single configurations and their ids on 562bbb0 (the second is a run of the old sensitivity preset).
CONFIG_IDS_562BBB0 = [
    (("gridworld", "ferl"), {"tau0": 1.0, "tauk": 0.001, "episodes": 50000, "seed": 3}, "0b1cca6f6aab"),
    (
        ("gridworld", "ferl"),
        {"tau0": 1.0, "tauk": 0.001, "alpha": 0.002, "episodes": 50000, "bias_init_std": 0.1,
         "env_kwargs": {"images_per_state": 5}},
        "0aa2da40c317",
    ),
    (("robot", "nnrl"), {"seed": 7, "dtype": "float32", "env_kwargs": {"n_goals": 2}}, "d9f601f2d4d1"),
    (("gridworld", "scaled-ferl"), {}, "842253346236"),
]  # fmt: skip


@pytest.mark.parametrize("name", list(PRESET_IDS_562BBB0))
def test_the_shipped_presets_keep_their_run_ids(name):
    n, digest, first = PRESET_IDS_562BBB0[name]
    configs = expand_spec(read_sweep_spec(preset_path(name)), check_envs=False)
    ids = [run_id(c) for c in configs]
    assert len(ids) == n
    assert ids[:2] == first
    assert hashlib.sha256(",".join(sorted(ids)).encode()).hexdigest()[:16] == digest


@pytest.mark.parametrize(("args", "kwargs", "expected"), CONFIG_IDS_562BBB0)
def test_configurations_keep_their_run_ids(args, kwargs, expected):
    config = resolve_config(*args, **kwargs)
    assert run_id(config) == expected
    assert set(RECORDED_UNLESS_DEFAULT).isdisjoint(config.to_dict())  # at their defaults: not recorded


def test_the_sensitivity_baseline_is_the_run_of_the_same_settings_made_before():
    configs = expand_spec(read_sweep_spec(preset_path("gridworld-sensitivity")), check_envs=False)
    assert "0b1cca6f6aab" in {run_id(c) for c in configs}  # ferl, tau0 1, tauk 0.001, 50,000, seed 3


def test_an_old_run_json_config_loads_and_keeps_its_id():
    old = resolve_config("gridworld", "ferl", tau0=1.0, tauk=0.001, episodes=50000, seed=3).to_dict()
    old = json.loads(json.dumps(old))  # as read back from a run.json written before the new fields
    config = RunConfig(**old)
    assert config.weight_init_std == math.sqrt(0.001) and config.traces == "accumulating"
    assert run_id(config) == "0b1cca6f6aab"
    assert config.to_dict() == old


@pytest.mark.parametrize(("key", "value"), [("weight_init_std", 0.001), ("traces", "replacing")])
def test_a_non_default_value_is_recorded_and_gives_another_id(key, value):
    base = resolve_config("gridworld", "ferl", seed=3)
    other = resolve_config("gridworld", "ferl", seed=3, **{key: value})
    assert other.to_dict()[key] == value
    assert run_id(other) != run_id(base)
    assert RunConfig(**json.loads(json.dumps(other.to_dict()))) == other


@pytest.mark.parametrize(
    ("key", "value", "needle"),
    [
        ("weight_init_std", -0.1, "weight_init_std must be a number >= 0.0"),
        ("weight_init_std", math.nan, "weight_init_std must be finite"),
        ("weight_init_std", "0.001", "weight_init_std must be a number"),
        ("traces", "replace", "traces must be one of accumulating, replacing"),
    ],
)
def test_new_settings_are_validated(key, value, needle):
    with pytest.raises(ValueError, match=needle):
        resolve_config("gridworld", "ferl", **{key: value})
