"""Sweeps in a worker pool and on Ray: the same results as in one process, kill -9 and resume, SIGTERM."""

import json
import os
import signal
import subprocess
import sys
import time
import types
from pathlib import Path

import numpy as np
import pytest
from sweep_helpers import TINY, assert_same_sweep, run_files, tiny_configs, write_toml
from typer.testing import CliRunner

from ferl.cli import app
from ferl.experiments.backends import BackendUnavailable
from ferl.experiments.sweep import (
    checkpoint_path,
    finished_runs,
    load_sweep_spec,
    run_name,
    run_sweep,
)

runner = CliRunner()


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
