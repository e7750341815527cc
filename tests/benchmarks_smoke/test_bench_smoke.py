"""The benchmark suite (``benchmarks/bench.py``) runs end to end on tiny sizes; no timing is asserted."""

from __future__ import annotations

import json
import shutil
import subprocess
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
        assert len(row["aggregate"]["scaling_per_round"]) == 1 and row["machine_scaling_l1"] > 0
    assert {kind: len(v) for kind, v in result["machine"]["scaling_ceiling"].items()} == {
        "alu": 1,
        "l1": 1,
        "l2": 1,
    }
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


def test_bench_records_the_source_commit(bench):
    commit = bench.machine_info()["commit"]
    assert commit is None or len(commit.split("+")[0]) == 40


def test_profile_engine_restarts_the_disassembly_at_each_function_entry():
    """Bytes before a function (a constant pool, padding) can put objdump's linear sweep out of step with the
    instructions; the sweep must start again at every known entry, or the entry is not an address at all."""
    if shutil.which("objdump") is None:
        pytest.skip("objdump (binutils) is not installed")
    sys.path.insert(0, str(BENCHMARKS))
    try:
        import profile_engine  # noqa: PLC0415
    finally:
        sys.path.remove(str(BENCHMARKS))
    import numpy as np  # noqa: PLC0415

    # 48 b8 starts a 10-byte movabs, which swallows the function that begins 2 bytes later: ret; nop x 8
    code = np.array([0x48, 0xB8] + [0xC3] + [0x90] * 8 + [0xC3], dtype=np.uint8)
    start, entry = 0x1000, 0x1002
    linear = [address for address, _ in profile_engine.disassemble(start, code)]
    assert entry not in linear  # the failure this guards against
    rows = dict(profile_engine.disassemble(start, code, [entry, 0x5000]))  # 0x5000 lies outside: ignored
    assert rows[entry].startswith("ret")  # "ret" or "retq", by binutils version
    assert [rows[start + 3 + k] for k in range(8)] == ["nop"] * 8


def test_profile_engine_copies_the_compiled_engine_and_disassembles_it(tmp_path, capsys, monkeypatch):
    """``profile_engine.py``'s recording half: the code it saves holds the engine loop's machine code."""
    sys.path.insert(0, str(BENCHMARKS))
    try:
        import profile_engine  # noqa: PLC0415
    finally:
        sys.path.remove(str(BENCHMARKS))
    import numpy as np  # noqa: PLC0415

    from ferl.engine.loops.digit_floor import run_digit_floor  # noqa: PLC0415

    code_path = tmp_path / "code.npz"
    profile_engine.record("gridworld", "nnrl", "both", episodes=3, repeats=2, code_path=code_path)
    cres = next(iter(run_digit_floor.overloads.values()))
    entry = cres.library.get_pointer_to_function(cres.fndesc.llvm_func_name)
    code = np.load(code_path)
    regions = [(int(k[5:], 16), code[k]) for k in code.files if k.startswith("code_")]
    holding = [(start, blob) for start, blob in regions if start <= entry < start + len(blob)]
    assert len(holding) == 1
    if shutil.which("objdump") is None:
        pytest.skip("objdump (binutils) is not installed")
    start, blob = holding[0]
    instructions = profile_engine.disassemble(start, blob, code["entry_addresses"].tolist())
    assert len(instructions) > 100
    assert any(address == entry for address, _ in instructions)
    assert any(text.startswith(("vadd", "addp")) for _, text in instructions)  # vector adds, AVX or SSE
    names = set(code["entry_names"].tolist())
    assert {"run_digit_floor (float64)", "run_digit_floor (float32)"} <= names  # "both" ran both dtypes

    # The report half, on made-up samples: 30 at one instruction of the engine, 10 outside compiled code.
    hot = entry  # the engine loop's first instruction, so the range is named after it
    real_run = profile_engine.subprocess.run

    def fake_run(args, **kwargs):
        if args[0] == "perf":
            ips = [f"{hot:x}"] * 30 + ["ffffffff81000000"] * 10
            return subprocess.CompletedProcess(args, 0, stdout="\n".join(ips), stderr="")
        return real_run(args, **kwargs)

    monkeypatch.setattr(profile_engine.subprocess, "run", fake_run)
    profile_engine.report("perf.data", code_path, top=3, gap=24)
    out = capsys.readouterr().out
    assert "40 samples, 30 (75.0 %) in compiled code" in out
    assert f"100.0 %  {hot:#x}-{hot:#x}  in run_digit_floor (float" in out


def test_the_user_env_benchmark_splits_the_time_between_environment_and_ferl(tmp_path):
    sys.path.insert(0, str(BENCHMARKS))
    try:
        import bench_user_env  # noqa: PLC0415
    finally:
        sys.path.remove(str(BENCHMARKS))
    out = tmp_path / "user.json"
    bench_user_env.main(["--rounds", "2", "--episodes", "20", "--json", str(out)])
    rows = json.loads(out.read_text())["rows"]
    assert [r["method"] for r in rows] == ["scaled-ferl", "ferl", "nnrl"]
    for row in rows:
        assert row["ferl_us_per_step_best"] <= row["ferl_us_per_step_median"]
        for r in row["rounds"]:
            assert r["steps"] >= 20 and 0 < r["env_seconds"] < r["seconds"]
            assert r["env_seconds"] + r["agent_seconds"] == pytest.approx(r["seconds"])


def test_ferl_bench_frozenlake():
    from typer.testing import CliRunner  # noqa: PLC0415

    from ferl.cli import app  # noqa: PLC0415

    result = CliRunner().invoke(app, ["bench", "--task", "frozenlake", "--episodes", "10"])
    assert result.exit_code == 0, result.output
    assert "FrozenLake" in result.output and "nnrl" in result.output  # the last row
