"""The sensitivity table groups runs by exactly the settings that vary between them."""

import pytest

from ferl.analysis.sensitivity import sensitivity_markdown, sensitivity_rows, varied_keys
from ferl.experiments import results
from ferl.experiments.config import resolve_config


def summary(alpha, seed, success, reward, images=20):
    env_kwargs = {"images_per_state": images}
    config = resolve_config("gridworld", "ferl", alpha=alpha, seed=seed, env_kwargs=env_kwargs)
    return {
        "config": config.to_dict(),
        "success": success,
        "final_mean_reward": reward,
        "final_mean_steps": 10.0 if success else 500.0,
        "files": {},  # a finished run that lists no data files (the table reads run.json only)
    }


def test_varied_keys_ignore_seeds_and_constant_settings():
    runs = [summary(0.001, 0, True, 1.0), summary(0.002, 1, False, 0.2), summary(0.002, 2, True, 0.9)]
    assert varied_keys(runs) == ["alpha"]
    runs.append(summary(0.001, 3, False, 0.1, images=5))
    assert varied_keys(runs) == ["alpha", "env.images_per_state"]


def test_rows_aggregate_each_group():
    runs = [summary(0.001, 0, True, 1.0), summary(0.002, 1, False, 0.2), summary(0.002, 2, True, 0.8)]
    keys, rows = sensitivity_rows(runs)
    assert keys == ["alpha"]
    by_alpha = {row["alpha"]: row for row in rows}
    assert by_alpha[0.001]["runs"] == 1 and by_alpha[0.001]["success_rate"] == 1.0
    assert by_alpha[0.002]["runs"] == 2
    assert by_alpha[0.002]["success_rate"] == pytest.approx(0.5)
    assert by_alpha[0.002]["final_mean_reward"] == pytest.approx(0.5)


def test_markdown_from_run_directories(tmp_path):
    for i, (alpha, ok) in enumerate([(0.001, True), (0.002, False)]):
        run_dir = tmp_path / "runs" / f"run{i}"
        run_dir.mkdir(parents=True)
        results.write_json(run_dir / "run.json", summary(alpha, i, ok, 1.0 if ok else 0.0))
    (tmp_path / "runs" / "unfinished").mkdir()  # no run.json: not counted
    text = sensitivity_markdown(tmp_path)
    assert "| alpha | runs | success |" in text
    assert "| 0.001 | 1 | 100% |" in text and "| 0.002 | 1 | 0% |" in text
    empty = tmp_path / "empty"
    (empty / "runs" / "unfinished").mkdir(parents=True)
    with pytest.raises(ValueError, match="no finished runs"):
        sensitivity_markdown(empty)
