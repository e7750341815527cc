"""The benchmark suite (``benchmarks/bench.py``) runs end to end on tiny sizes; no timing is asserted."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

BENCHMARKS = Path(__file__).resolve().parents[2] / "benchmarks"


@pytest.fixture(scope="module")
def bench():
    sys.path.insert(0, str(BENCHMARKS))
    try:
        import bench as module  # noqa: PLC0415

        yield module
    finally:
        sys.path.remove(str(BENCHMARKS))


@pytest.mark.parametrize(
    ("label", "method"), [("gridworld", "scaled-ferl"), ("robot-1goal", "nnrl"), ("robot-4goals", "ferl")]
)
def test_numpy_baseline_gives_the_engine_episodes(bench, label, method):
    check = bench.check_same_episodes(label, method, n_steps=60)
    assert check["same_episodes"]
    assert check["steps"] >= 60
    assert check["max_param_diff"] < 1e-9


def test_suite_runs_on_tiny_sizes(bench):
    methods = ("ferl", "nnrl")
    quiet = lambda msg: None  # noqa: E731
    result = bench.run_suite(
        "tiny", labels=("gridworld",), methods=methods, workers=2, progress=quiet, startup=False
    )
    assert [(r["task"], r["method"]) for r in result["rows"]] == [("gridworld", m) for m in methods]
    for row in result["rows"]:
        for key in ("engine", "engine_float32", "numpy", "aggregate"):
            assert row[key]["steps"] > 0 and row[key]["steps_per_second"] > 0, key
        assert row["equivalence"]["same_episodes"]
    json.dumps(result)  # the --json output
    bench.print_table(result)


def test_startup_measures_a_fresh_process(bench):
    """The warm start (this process's Numba cache); the cold one only differs by an empty cache directory."""
    seconds, peak_mb = bench.startup("gridworld", "nnrl", None, 1)
    assert seconds > 0 and peak_mb > 10


def test_ab_commits_exports_a_renamed_reference_package(tmp_path):
    """``ab_commits.py`` loads an earlier commit as ``ferl_ref``; nothing in it may point back at ferl."""
    sys.path.insert(0, str(BENCHMARKS))
    try:
        import ab_commits  # noqa: PLC0415
    finally:
        sys.path.remove(str(BENCHMARKS))
    ab_commits.export_reference("HEAD", tmp_path)
    sources = {p: p.read_text() for p in (tmp_path / "ferl_ref").rglob("*.py")}
    assert len(sources) > 20
    for path, text in sources.items():
        assert "from ferl." not in text and "from ferl import" not in text, path
        assert '"ferl/DigitFloor-v0"' not in text, path
    assert any("ferlref/DigitFloor-v0" in text for text in sources.values())
