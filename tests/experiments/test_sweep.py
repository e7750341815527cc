"""Sweeps: the TOML format and its checks, run ids, resuming, the summary table, backends, the CLI."""

import dataclasses
import json
import os
import shutil
import signal
import subprocess
import sys
import time
import types
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from typer.testing import CliRunner

from ferl.analysis.report import load_runs
from ferl.cli import app
from ferl.experiments import results
from ferl.experiments.backends import BackendUnavailable
from ferl.experiments.config import RunConfig, resolve_config
from ferl.experiments.sweep import (
    build_summary,
    checkpoint_path,
    expand_spec,
    finished_runs,
    load_sweep_spec,
    preset_names,
    preset_path,
    read_sweep_spec,
    run_id,
    run_name,
    run_sweep,
    scan_runs,
)

runner = CliRunner()

TINY = """
task = "gridworld"
methods = ["scaled-ferl", "ferl"]
runs = 2
episodes = 20

[grid]
tau0 = [0.5, 1.0]
"""


def write_toml(tmp_path, text=TINY, name="sweep.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def tiny_configs(episodes=20, methods=("scaled-ferl", "ferl"), seeds=(0, 1), tau0s=(0.5, 1.0)):
    return [
        resolve_config("gridworld", m, episodes=episodes, seed=s, tau0=t)
        for m in methods
        for t in tau0s
        for s in seeds
    ]


def run_files(out):
    """Every finished run of a sweep directory: run.json (minus the timings and the time and command line
    of its provenance), episodes, parameters."""
    runs = {}
    for directory in finished_runs(out):
        summary = json.loads((directory / results.RUN_FILE).read_text())
        summary.pop("wall_seconds")
        summary.pop("cpu_seconds")
        summary.pop("kernel_load_seconds")
        del summary["provenance"]["utc"], summary["provenance"]["command"]
        with np.load(directory / results.PARAMS_FILE) as params:
            arrays = {k: params[k] for k in params.files}
        runs[directory.name] = (summary, results.read_episodes(directory / results.EPISODES_FILE), arrays)
    return runs


def assert_same_sweep(a, b):
    runs_a, runs_b = run_files(a), run_files(b)
    assert sorted(runs_a) == sorted(runs_b)
    for name in runs_a:
        (sum_a, ep_a, par_a), (sum_b, ep_b, par_b) = runs_a[name], runs_b[name]
        assert json.dumps(sum_a, sort_keys=True) == json.dumps(sum_b, sort_keys=True), name
        assert sorted(ep_a) == sorted(ep_b)
        for col in ep_a:
            np.testing.assert_array_equal(ep_a[col], ep_b[col], err_msg=f"{name}: {col}")
        assert sorted(par_a) == sorted(par_b)
        for key in par_a:
            np.testing.assert_array_equal(par_a[key], par_b[key], err_msg=f"{name}: {key}")
    for out in (a, b):
        assert not list((out / "runs").glob(".tmp-*")), "temporary run directories left behind"
    timings = ["wall_seconds", "cpu_seconds", "kernel_load_seconds"]
    table_a = pq.read_table(a / "summary.parquet").drop_columns(timings)
    table_b = pq.read_table(b / "summary.parquet").drop_columns(timings)
    assert table_a.equals(table_b)


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The tiny sweep of TINY, uninterrupted, in this process."""
    out = tmp_path_factory.mktemp("reference")
    outcome = run_sweep(tiny_configs(), out, jobs=1, progress=False)
    return out, outcome


# --- the sweep file -------------------------------------------------------------------------------


def test_spec_parsing(tmp_path):
    spec = read_sweep_spec(write_toml(tmp_path))
    assert spec.task == "gridworld"
    assert spec.methods == ("scaled-ferl", "ferl")
    assert spec.seeds == (0, 1)
    assert spec.episodes == 20
    assert spec.grid == {"tau0": (0.5, 1.0)}
    seeds = read_sweep_spec(write_toml(tmp_path, TINY.replace("runs = 2", "seeds = [3, 7, 11]")))
    assert seeds.seeds == (3, 7, 11)
    configs = expand_spec(seeds)
    assert sorted({c.seed for c in configs}) == [3, 7, 11]
    assert {c.method for c in configs} == {"scaled-ferl", "ferl"}
    assert {c.tau0 for c in configs} == {0.5, 1.0}
    # keys left out take each method's Table 1 setting
    assert {(c.method, round(c.alpha, 9)) for c in configs} == {("scaled-ferl", 0.28), ("ferl", 0.001)}


@pytest.mark.parametrize(
    ("edit", "key"),
    [
        (lambda t: "foo = 1\n" + t, "foo"),
        (lambda t: t.replace("tau0 = [0.5, 1.0]", "taux = [0.5]"), "grid.taux"),
        (lambda t: t.replace("tau0 = [0.5, 1.0]", "tau0 = [0.5, -1.0]"), "grid.tau0"),
        (lambda t: t.replace("tau0 = [0.5, 1.0]", "tau0 = []"), "grid.tau0"),
        (lambda t: t.replace("tau0 = [0.5, 1.0]", "tauk = [0.01, 0.01]"), "grid.tauk"),
        (lambda t: t.replace("tau0 = [0.5, 1.0]", 'hidden = [20, "many"]'), "grid.hidden"),
        (lambda t: t.replace("tau0 = [0.5, 1.0]", 'dtype = "float16"'), "grid.dtype"),
        (lambda t: t.replace("tau0 = [0.5, 1.0]", "gamma = 1.5"), "grid.gamma"),
        (lambda t: t.replace('"ferl"]', '"nnrl"]').replace("tau0 = [0.5, 1.0]", "scale = 2.0"), "grid.scale"),
        (lambda t: t.replace('"ferl"]', '"sarsa"]'), "methods"),
        (lambda t: t.replace('methods = ["scaled-ferl", "ferl"]', "methods = []"), "methods"),
        (lambda t: t.replace('task = "gridworld"', 'task = "maze"'), "task"),
        (lambda t: t.replace("runs = 2", "runs = 0"), "runs"),
        (lambda t: t.replace("runs = 2", "runs = 2\nseeds = [1]"), "runs"),
        (lambda t: t.replace("runs = 2", "seeds = [1, -2]"), "seeds"),
        (lambda t: t.replace("episodes = 20", "episodes = 0"), "episodes"),
        (lambda t: t + "\n[env]\nimages_per_state = [20, 0]\n", "env.images_per_state"),
        (lambda t: t + "\n[env]\nwalls = 3\n", "env.walls"),
    ],
)
def test_bad_spec_names_the_key(tmp_path, edit, key):
    path = write_toml(tmp_path, edit(TINY), name="bad.toml")
    with pytest.raises(ValueError) as info:
        load_sweep_spec(path)
    assert str(info.value).startswith(f"bad.toml: {key}: "), str(info.value)


def test_invalid_toml_and_missing_file(tmp_path):
    with pytest.raises(ValueError, match="bad.toml: not valid TOML"):
        load_sweep_spec(write_toml(tmp_path, "task = [", name="bad.toml"))
    with pytest.raises(ValueError, match="no such sweep file"):
        load_sweep_spec(tmp_path / "nope.toml")


def test_grid_expansion_count(tmp_path):
    text = """
    task = "gridworld"
    methods = ["scaled-ferl", "ferl", "nnrl"]
    runs = 4
    [grid]
    tau0 = [0.5, 1.0, 2.0]
    tauk = [0.01, 0.001]
    lam = 0.7
    [env]
    images_per_state = [5, 10]
    """
    spec = read_sweep_spec(write_toml(tmp_path, text))
    configs = expand_spec(spec)
    assert len(configs) == spec.n_runs == 3 * 3 * 2 * 4 * 2
    assert len({run_id(c) for c in configs}) == len(configs)
    assert {c.lam for c in configs} == {0.7}
    assert {c.env_kwargs["images_per_state"] for c in configs} == {5, 10}
    assert {c.episodes for c in configs} == {10_000}  # the task default when episodes is left out


def test_overrides_of_a_spec(tmp_path):
    spec = read_sweep_spec(write_toml(tmp_path)).with_overrides(runs=3, episodes=7, methods=["nnrl"])
    configs = expand_spec(spec)
    assert len(configs) == 3 * 2
    assert {(c.method, c.episodes) for c in configs} == {("nnrl", 7)}


def test_presets_expand_to_the_paper_grids():
    assert {"gridworld", "gridworld-quick", "robot", "robot-quick"} <= set(preset_names())
    full = expand_spec(read_sweep_spec(preset_path("gridworld")))
    assert len(full) == 540
    assert {(c.tau0, c.tauk) for c in full} == {
        (t0, tk) for t0 in (0.5, 1.0, 2.0) for tk in (0.01, 0.001, 0.0005)
    }
    assert {c.episodes for c in full} == {50_000}
    assert {c.seed for c in full} == set(range(20))
    quick = expand_spec(read_sweep_spec(preset_path("gridworld-quick")))
    assert len(quick) == 24 and {c.episodes for c in quick} == {6000}
    # robot presets: checked as configurations only (the environment is not built here)
    robot = expand_spec(read_sweep_spec(preset_path("robot")), check_envs=False)
    assert len(robot) == 4 * 3 * 10
    assert {c.env_kwargs["n_goals"] for c in robot} == {1, 2, 3, 4}
    assert {(c.method, c.tauk) for c in robot} == {("scaled-ferl", 0.01), ("ferl", 0.002), ("nnrl", 0.002)}
    assert len(expand_spec(read_sweep_spec(preset_path("robot-quick")), check_envs=False)) == 12
    with pytest.raises(ValueError, match="no preset named"):
        preset_path("nope")


def test_run_id_is_stable_and_changes_with_every_value():
    config = resolve_config("gridworld", "ferl", episodes=20, seed=3, env_kwargs={"images_per_state": 5})
    same = resolve_config("gridworld", "ferl", episodes=20, seed=3, env_kwargs={"images_per_state": 5})
    assert run_id(config) == run_id(same)
    assert len(run_id(config)) == 12 and int(run_id(config), 16) >= 0
    assert run_name(config) == f"gridworld-ferl-{run_id(config)}"
    changes = {
        "method": "nnrl",
        "episodes": 21,
        "seed": 4,
        "tau0": 1.0,
        "tauk": 0.001,
        "alpha": 0.002,
        "gamma": 0.9,
        "lam": 0.7,
        "hidden": 10,
        "scale": 2.0,
        "dtype": "float32",
        "bias_init_std": 0.1,
        "env_kwargs": {"images_per_state": 6},
        "weight_init_std": 0.001,
        "traces": "replacing",
        "scale_alpha": 0.01,
        "task": "robot",
    }
    assert set(changes) == {f.name for f in dataclasses.fields(config)}
    ids = {run_id(dataclasses.replace(config, **{k: v})) for k, v in changes.items()}
    assert len(ids) == len(changes) and run_id(config) not in ids


# --- running, resuming, the summary -----------------------------------------------------------------


def test_sweep_writes_runs_and_skips_them_on_rerun(reference, tmp_path):
    out, outcome = reference
    assert (outcome.total, outcome.done, outcome.skipped, outcome.failed) == (8, 8, 0, 0)
    assert outcome.summary_path == out / "summary.parquet"
    dirs = finished_runs(out)
    assert [d.name for d in dirs] == sorted(run_name(c) for c in tiny_configs())
    for d in dirs:
        assert {p.name for p in d.iterdir()} == {
            "run.json",
            "episodes.parquet",
            "params.npz",
            "learning_curve.png",
        }
    stamps = {d.name: (d / "run.json").stat().st_mtime_ns for d in dirs}
    again = run_sweep(tiny_configs(), out, jobs=1, progress=False)
    assert (again.done, again.skipped, again.failed) == (0, 8, 0)
    assert stamps == {d.name: (d / "run.json").stat().st_mtime_ns for d in finished_runs(out)}


def test_stale_tmp_and_unfinished_runs_are_redone(reference, tmp_path):
    ref_out, _ = reference
    out = tmp_path / "sweep"
    configs = tiny_configs()
    run_sweep(configs[:3], out, jobs=1, progress=False)
    runs_dir = out / "runs"
    # an unfinished run: its directory without run.json (as left by an older writer)
    unfinished = runs_dir / run_name(configs[0])
    (unfinished / "run.json").unlink()
    # a stale temporary directory of a dead process, and one of a live process (another sweep)
    stale = runs_dir / f".tmp-{run_name(configs[3])}-999999999"
    stale.mkdir()
    (stale / "episodes.parquet").write_bytes(b"half written")
    sleeper = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        live = runs_dir / f".tmp-{run_name(configs[4])}-{sleeper.pid}"
        live.mkdir()
        outcome = run_sweep(configs, out, jobs=1, progress=False)
        assert live.is_dir(), "the temporary directory of a running process was deleted"
    finally:
        sleeper.kill()
        sleeper.wait()
    live.rmdir()
    assert (outcome.done, outcome.skipped) == (6, 2)
    assert not stale.exists()
    assert_same_sweep(out, ref_out)


def test_checkpoints_of_finished_runs_are_deleted_and_others_kept(reference, tmp_path):
    configs = tiny_configs()
    out = tmp_path / "sweep"
    run_sweep(configs[:2], out, jobs=1, progress=False)
    runs_dir = out / "runs"
    # left by a sweep that was killed after another sweep (or ferl train) had finished the same run
    stale = checkpoint_path(runs_dir, configs[0])
    stale.write_bytes(b"a checkpoint")
    # the checkpoint of a run that no sweep has finished, which a later sweep of it resumes from
    pending = checkpoint_path(runs_dir, configs[5])
    pending.write_bytes(b"a checkpoint")
    outcome = run_sweep(configs[:3], out, jobs=1, progress=False)
    assert (outcome.done, outcome.skipped) == (1, 2)
    assert not stale.exists()
    assert pending.read_bytes() == b"a checkpoint"


def test_summary_matches_run_directories(reference, tmp_path):
    out, _ = reference
    table = pq.read_table(out / "summary.parquet")
    assert table.equals(build_summary(out))
    rows = table.to_pylist()
    assert len(rows) == 8
    for row in rows:
        summary = json.loads((out / "runs" / row["run_dir"] / "run.json").read_text())
        assert row["run_id"] == row["run_dir"].rsplit("-", 1)[1] == run_id(RunConfig(**summary["config"]))
        for key, value in summary["config"].items():
            if key == "env_kwargs":
                assert json.loads(row["env_kwargs"]) == value
            else:
                assert row[key] == value, key
        for key in (
            "success",
            "greedy_optimal_fraction",
            "final_mean_reward",
            "final_mean_steps",
            "total_steps",
            "diverged",
            "diverged_episode",
            "wall_seconds",
            "cpu_seconds",
            "kernel_load_seconds",
            "ferl_source_sha256",
        ):
            assert row[key] == summary[key], key
    assert {"run_id", "task", "method", "seed", "tau0", "tauk", "alpha", "scale"} <= set(table.column_names)


def test_summary_is_rebuilt_from_the_directories(tmp_path):
    out = tmp_path / "s"
    configs = tiny_configs(seeds=(0,), tau0s=(0.5,))
    run_sweep(configs, out, jobs=1, progress=False)
    assert pq.read_table(out / "summary.parquet").num_rows == 2
    shutil.rmtree(finished_runs(out)[0])
    run_sweep([], out, jobs=1, progress=False)
    assert pq.read_table(out / "summary.parquet").num_rows == 1


def test_diverged_and_failing_runs_do_not_stop_the_sweep(tmp_path):
    good = resolve_config("gridworld", "ferl", episodes=20, seed=0)
    diverging = resolve_config("gridworld", "nnrl", episodes=20, seed=0, alpha=100.0)
    broken = resolve_config("gridworld", "ferl", episodes=20, seed=1, env_kwargs={"mnist_path": "/no/mnist"})
    outcome = run_sweep([broken, diverging, good], tmp_path, jobs=1, progress=False)
    assert (outcome.done, outcome.diverged, outcome.failed) == (2, 1, 1)
    assert outcome.failures[0].name == run_name(broken)
    assert "/no/mnist" in outcome.failures[0].error
    assert run_name(broken) in (tmp_path / "failures.log").read_text()
    table = pq.read_table(tmp_path / "summary.parquet").to_pylist()
    assert sorted((r["method"], r["diverged"]) for r in table) == [("ferl", False), ("nnrl", True)]
    # the failed run is retried on the next call; fixed here by dropping it, which clears the log
    assert run_sweep([diverging, good], tmp_path, jobs=1, progress=False).ok
    assert not (tmp_path / "failures.log").exists()


def test_pool_gives_the_same_results_as_one_process(reference, tmp_path):
    ref_out, _ = reference
    outcome = run_sweep(tiny_configs(), tmp_path, jobs=2, progress=False)
    assert (outcome.done, outcome.failed) == (8, 0)
    assert_same_sweep(tmp_path, ref_out)


def _wait_for_runs(out, n, proc, limit=60):
    deadline = time.monotonic() + limit
    while time.monotonic() < deadline:
        if len(finished_runs(out)) >= n:
            return
        if proc.poll() is not None:
            pytest.fail(f"sweep ended before {n} runs finished: {proc.stdout.read()}")
        time.sleep(0.005)
    pytest.fail(f"{n} runs did not finish in {limit} s")


def test_sigkill_and_resume_gives_the_uninterrupted_results(tmp_path):
    text = TINY.replace("episodes = 20", "episodes = 150").replace("runs = 2", "runs = 3")
    toml = write_toml(tmp_path, text)
    total = 2 * 2 * 3
    reference = tmp_path / "reference"
    run_sweep(load_sweep_spec(toml), reference, jobs=1, progress=False)
    out = tmp_path / "killed"
    cmd = [sys.executable, "-c", "from ferl.cli import main; main()", "sweep", str(toml), "--out", str(out)]
    # kill -9 (the whole process group: driver and pool workers) twice at different points, then finish
    for kill_after, jobs in ((2, "1"), (6, "2")):
        proc = subprocess.Popen(
            [*cmd, "--jobs", jobs, "--no-progress"],
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            start_new_session=True,
        )
        try:
            _wait_for_runs(out, kill_after, proc)
        finally:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
        finished = len(finished_runs(out))
        assert kill_after <= finished < total, "the sweep was not interrupted"
    done = subprocess.run([*cmd, "--jobs", "1", "--no-progress"], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stdout + done.stderr
    assert_same_sweep(out, reference)


def _state_and_parent(pid):
    """(state letter, parent pid) of a process from /proc/PID/stat, or None when it is gone."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return None
    return fields[0], int(fields[1])


def _running(pid):
    stat = _state_and_parent(pid)
    return stat is not None and stat[0] != "Z"


def _descendants(pid):
    """PIDs of the live descendants of ``pid`` (from /proc: the pool's workers and their server)."""
    parents = {}
    for entry in Path("/proc").glob("[0-9]*"):
        stat = _state_and_parent(entry.name)
        if stat is not None and stat[0] != "Z":
            parents[int(entry.name)] = stat[1]
    found, frontier = set(), {pid}
    while frontier:
        frontier = {child for child, parent in parents.items() if parent in frontier} - found
        found |= frontier
    return found


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads the process tree from /proc")
def test_sigterm_to_the_driver_stops_the_workers_and_keeps_finished_runs(tmp_path):
    """What ``kill PID`` or a batch scheduler's time limit does: one line, exit 143, no worker left over."""
    text = TINY.replace("episodes = 20", "episodes = 400").replace("runs = 2", "runs = 4")
    toml = write_toml(tmp_path, text)
    out = tmp_path / "out"
    cmd = [sys.executable, "-c", "from ferl.cli import main; main()", "sweep", str(toml), "--out", str(out)]
    proc = subprocess.Popen([*cmd, "--jobs", "2", "--no-progress"], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, start_new_session=True)  # fmt: skip
    try:
        _wait_for_runs(out, 1, proc)
        workers = _descendants(proc.pid)
        assert workers, "no worker processes found"
        proc.send_signal(signal.SIGTERM)  # to the driver only
        output, _ = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 143, output
    assert "terminated: finished runs are kept" in " ".join(output.split())
    assert "Traceback" not in output
    deadline = time.monotonic() + 10  # a worker told to stop may take a moment to go
    while (alive := {pid for pid in workers if _running(pid)}) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not alive, f"worker processes {alive} outlived the driver"
    assert 1 <= len(finished_runs(out)) < 2 * 2 * 4


def _interrupted_checkpoint(config, path, after):
    """Leave the checkpoint of ``config`` at episode ``after`` in ``path``, as an interrupted run does."""
    from ferl.experiments.train import train  # noqa: PLC0415

    class Stop(Exception):
        pass

    def stop(records):
        raise Stop

    path.parent.mkdir(parents=True, exist_ok=True)
    with pytest.raises(Stop):
        train(config, checkpoint=path, checkpoint_every=0.0, on_progress=stop, chunk=after)
    assert path.is_file()


def test_ray_backend_gives_the_same_results_and_resumes_from_checkpoints(reference, tmp_path):
    ray = pytest.importorskip("ray")
    ref_out, _ = reference
    configs = tiny_configs()[:2]  # 2 runs of 20 episodes
    _interrupted_checkpoint(configs[0], checkpoint_path(tmp_path / "runs", configs[0]), after=10)
    assert not ray.is_initialized()  # run_ray starts a local Ray of its own: its tasks see the checkpoints
    outcome = run_sweep(configs, tmp_path, backend="ray", jobs=2, progress=False)
    assert not ray.is_initialized()
    assert (outcome.done, outcome.failed) == (2, 0)
    ref = run_files(ref_out)
    got = run_files(tmp_path)
    assert sorted(got) == sorted(run_name(c) for c in configs)
    assert got[run_name(configs[0])][0].pop("resumed_at_episode") == 10
    assert "resumed_at_episode" not in got[run_name(configs[1])][0]
    assert not list((tmp_path / "runs").glob(".*npz"))  # the checkpoint went with its finished run
    for name, (summary, episodes, params) in got.items():
        assert json.dumps(summary, sort_keys=True) == json.dumps(ref[name][0], sort_keys=True)
        for col in episodes:
            np.testing.assert_array_equal(episodes[col], ref[name][1][col])
        for key in params:
            np.testing.assert_array_equal(params[key], ref[name][2][key])


class FakeRay:
    """Just enough of Ray for :func:`run_ray`: tasks never finish on their own, ``wait`` hands back the
    first one submitted, and cancellations are recorded."""

    def __init__(self):
        self.submitted, self.checkpoints, self.cancelled, self.shut_down = [], [], [], False

    def is_initialized(self):
        return True  # a cluster the caller connected to: run_ray must not shut it down

    def remote(self, **options):
        def wrap(fn):
            def submit(config, checkpoint=None):
                self.submitted.append(config)
                self.checkpoints.append(checkpoint)
                return len(self.submitted)  # refs 1, 2, ...

            return types.SimpleNamespace(remote=submit)

        return wrap

    def wait(self, refs, num_returns):
        return [min(refs)], [r for r in refs if r != min(refs)]

    def get(self, ref):
        return {"ref": ref}

    def cancel(self, ref, force):
        self.cancelled.append((ref, force))

    def shutdown(self):
        self.shut_down = True


def test_interrupted_ray_sweep_cancels_the_runs_in_flight(monkeypatch):
    from ferl.experiments import backends  # noqa: PLC0415

    fake = FakeRay()
    monkeypatch.setattr(backends, "import_ray", lambda: fake)
    configs = tiny_configs()
    paths = [Path(f"/driver-only/{i}.npz") for i in range(len(configs))]
    runs = backends.run_ray(configs, jobs=3, address="auto", checkpoints=paths)
    assert next(runs) == (0, {"ref": 1})  # three went out, the first is done: two left in flight
    assert fake.checkpoints == [None] * 3  # a cluster's tasks may not see the driver's paths
    with pytest.raises(KeyboardInterrupt):
        runs.throw(KeyboardInterrupt)  # Ctrl-C (or SIGTERM, via the CLI) while waiting for the next one
    assert sorted(fake.cancelled) == [(2, True), (3, True)]
    assert not fake.shut_down


def test_ray_missing_is_one_clear_error(monkeypatch, tmp_path):
    monkeypatch.setitem(sys.modules, "ray", None)
    with pytest.raises(BackendUnavailable, match=r'pip install "ferl\[ray\]"'):
        run_sweep(tiny_configs()[:1], tmp_path, backend="ray", progress=False)
    result = runner.invoke(
        app, ["sweep", str(write_toml(tmp_path)), "--out", str(tmp_path), "--backend", "ray"]
    )
    assert result.exit_code == 2
    assert 'pip install "ferl[ray]"' in result.output
    assert "Traceback" not in result.output


def test_bad_api_arguments(tmp_path):
    with pytest.raises(ValueError, match="backend"):
        run_sweep([], tmp_path, backend="slurm")
    with pytest.raises(ValueError, match="jobs"):
        run_sweep([], tmp_path, jobs=0)
    with pytest.raises(ValueError, match="address"):
        run_sweep([], tmp_path, address="auto")


# --- the command line -------------------------------------------------------------------------------


def test_cli_sweep(reference, tmp_path):
    ref_out, _ = reference
    out = tmp_path / "out"
    result = runner.invoke(
        app, ["sweep", str(write_toml(tmp_path)), "--out", str(out), "-j", "1", "--no-progress"]
    )
    assert result.exit_code == 0, result.output
    assert "8 runs" in result.output
    assert_same_sweep(out, ref_out)
    again = runner.invoke(app, ["sweep", str(write_toml(tmp_path)), "--out", str(out), "--no-progress"])
    assert again.exit_code == 0, again.output
    assert "8 finished already, 0 to do" in " ".join(again.output.split())


def test_cli_sweep_bad_key_exits_2(tmp_path):
    path = write_toml(tmp_path, TINY.replace("tau0 = [0.5, 1.0]", "tua0 = [0.5]"), name="oops.toml")
    result = runner.invoke(app, ["sweep", str(path), "--out", str(tmp_path / "out")])
    assert result.exit_code == 2
    assert "oops.toml: grid.tua0" in result.output
    assert "Traceback" not in result.output
    assert not (tmp_path / "out").exists()


def test_cli_sweep_failing_run_exits_1(tmp_path, monkeypatch):
    import ferl.experiments.train as train_module

    real_train = train_module.train

    def flaky(config, *args, **kwargs):
        if config.seed == 1:
            raise RuntimeError("boom")
        return real_train(config, *args, **kwargs)

    monkeypatch.setattr(train_module, "train", flaky)
    text = TINY.replace('"scaled-ferl", ', "").replace("tau0 = [0.5, 1.0]", "")
    result = runner.invoke(app, ["sweep", str(write_toml(tmp_path, text)), "--out", str(tmp_path), "-j", "1"])
    assert result.exit_code == 1
    broken = resolve_config("gridworld", "ferl", episodes=20, seed=1)
    assert f"{run_name(broken)}: RuntimeError: boom" in result.output
    assert len(finished_runs(tmp_path)) == 1


@pytest.fixture
def fake_report(monkeypatch):
    calls = []
    module = types.ModuleType("ferl.analysis.report")
    module.write_report = lambda out_dir: calls.append(out_dir) or (out_dir / "report.md")
    monkeypatch.setitem(sys.modules, "ferl.analysis.report", module)
    return calls


def test_cli_reproduce_gridworld_quick_smoke(tmp_path, fake_report):
    out = tmp_path / "repro"
    args = ["reproduce", "gridworld", "--quick", "--runs", "1", "--episodes", "20", "--methods", "ferl"]
    result = runner.invoke(app, [*args, "--out", str(out), "--jobs", "1", "--no-progress"])
    assert result.exit_code == 0, result.output
    configs = [json.loads((d / "run.json").read_text())["config"] for d in finished_runs(out)]
    assert sorted((c["method"], c["tau0"], c["tauk"], c["episodes"], c["seed"]) for c in configs) == [
        ("ferl", 0.5, 0.01, 20, 0),
        ("ferl", 1.0, 0.01, 20, 0),
    ]
    assert fake_report == [out]
    assert "report written" in result.output


def test_cli_reproduce_runs_the_part_that_only_selects(tmp_path, fake_report):
    out = tmp_path / "repro"
    args = ["reproduce", "gridworld", "--quick", "--runs", "1", "--episodes", "20", "--methods", "ferl"]
    result = runner.invoke(
        app, [*args, "--only", "tau0=1.0", "--out", str(out), "--jobs", "1", "--no-progress"]
    )
    assert result.exit_code == 0, result.output
    configs = [json.loads((d / "run.json").read_text())["config"] for d in finished_runs(out)]
    assert [(c["method"], c["tau0"], c["seed"]) for c in configs] == [("ferl", 1.0, 0)]
    assert fake_report == [out]
    bad = runner.invoke(app, [*args, "--only", "tau0=7.0", "--out", str(out), "--no-progress"])
    assert bad.exit_code == 2 and "tau0" in bad.output


def test_cli_sweep_counts_the_runs_for_yes_after_only(tmp_path, monkeypatch):
    import ferl.experiments.sweep_spec as sweep_spec

    monkeypatch.setattr(sweep_spec, "CONFIRM_ABOVE", 3)
    spec = write_toml(
        tmp_path, 'task = "gridworld"\nmethods = ["nnrl"]\nruns = 2\nepisodes = 5\n[grid]\nhidden = [3, 4]\n'
    )
    args = ["sweep", str(spec), "--out", str(tmp_path / "out"), "-j", "1", "--no-progress"]
    refused = runner.invoke(app, args)
    assert refused.exit_code == 2 and "4 runs, more than 3" in " ".join(refused.output.split())
    part = runner.invoke(app, [*args, "--only", "hidden=3"])
    assert part.exit_code == 0, part.output
    assert len(finished_runs(tmp_path / "out")) == 2


def test_cli_reproduce_bad_methods(tmp_path, fake_report):
    result = runner.invoke(app, ["reproduce", "gridworld", "--methods", "ferl,sarsa", "--out", str(tmp_path)])
    assert result.exit_code == 2
    assert "sarsa" in result.output
    assert fake_report == []


def test_cli_report(reference, tmp_path, fake_report, monkeypatch):
    out, _ = reference
    empty = runner.invoke(app, ["report", str(tmp_path)])
    assert empty.exit_code == 2
    assert "no finished runs" in empty.output
    result = runner.invoke(app, ["report", str(out)])
    assert result.exit_code == 0, result.output
    assert fake_report == [out]
    monkeypatch.setitem(sys.modules, "ferl.analysis.report", None)  # the module not installed
    missing = runner.invoke(app, ["report", str(out)])
    assert missing.exit_code == 0
    assert "report skipped" in missing.output


def test_progress_display_is_one_bar_for_the_sweep(tmp_path):
    import io

    from rich.console import Console

    buffer = io.StringIO()
    console = Console(file=buffer, width=120, force_terminal=False)
    outcome = run_sweep(tiny_configs(seeds=(0,), tau0s=(0.5,)), tmp_path, jobs=1, console=console)
    assert outcome.done == 2
    text = buffer.getvalue()
    assert "2/2" in text and "diverged 0" in text and "failed 0" in text


def test_robot_runs_keep_their_trajectories(tmp_path):
    """A robot run written by the sweep driver has the same files as one written by `ferl train`."""
    config = resolve_config("robot", "scaled-ferl", episodes=2, seed=0, env_kwargs={"n_goals": 1})
    outcome = run_sweep([config], tmp_path, jobs=1, progress=False)
    assert outcome.done == 1
    (run_dir,) = finished_runs(tmp_path)
    table = results.read_episodes(run_dir / results.TRAJECTORIES_FILE)
    assert set(table["case"]) == {"N->SW"}
    summary = results.read_run(run_dir)
    assert summary["evaluation"]["N->SW"]["steps"] == int(np.sum(table["case"] == "N->SW")) - 1


def test_one_scan_checks_each_run_directory_once(reference, tmp_path, monkeypatch):
    ref_out, _ = reference
    out = tmp_path / "copy"
    shutil.copytree(ref_out, out)
    runs_dir = out / "runs"
    broken = sorted(p for p in runs_dir.iterdir() if not p.name.startswith("."))[0]
    (broken / results.EPISODES_FILE).unlink()  # run.json left: unfinished, with its reason
    (runs_dir / "no-run-json").mkdir()  # not a run: in neither list
    checked = []
    original = results.check_finished
    monkeypatch.setattr(results, "check_finished", lambda d: checked.append(Path(d).name) or original(d))
    runs, problems = load_runs(out)
    assert sorted(checked) == sorted(p.name for p in runs_dir.iterdir() if not p.name.startswith("."))
    assert len(runs) == 7 and broken.name not in {r.name for r in runs}
    assert len(problems) == 1 and str(broken) in problems[0] and results.EPISODES_FILE in problems[0]
    finished, unfinished = scan_runs(out)
    assert [p for p, _ in finished] == finished_runs(out) == sorted(r.path for r in runs)
    assert [p for p, _ in unfinished] == [broken]
