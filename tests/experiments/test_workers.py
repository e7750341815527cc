"""The worker pool of local sweeps under signals and kills (issue 13, points 2-4).

Each test starts a real ``ferl sweep`` with two worker processes in a session of its own
(:mod:`signal_trials` beside this file) and checks what is left after a signal to it, a ``kill -9`` of the
driver, or a ``kill -9`` of one worker.
"""

from __future__ import annotations

import os
import signal
import sys
import time
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))
import signal_trials as st  # noqa: E402

from ferl.experiments import results  # noqa: E402
from ferl.experiments.sweep import finished_runs, read_sweep_spec  # noqa: E402
from ferl.experiments.sweep_spec import expand_spec  # noqa: E402

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")

# Two methods of two kernel specializations: both workers are busy from the start (compiling one each),
# so the worker killed is running a task.
SMALL_SWEEP = """
task = "gridworld"
methods = ["scaled-ferl", "nnrl"]
runs = 3
episodes = 400
"""


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT], ids=["sigterm", "ctrl-c-to-group"])
@pytest.mark.parametrize("delay", [0.0, 1.5])
def test_a_signal_stops_the_sweep_at_once_and_cleanly(tmp_path, sig, delay):
    problem, _ = st.trial(tmp_path, sig, delay)
    assert problem is None, problem


def test_a_sweep_started_with_sigint_ignored_keeps_it_ignored_and_stops_on_sigterm(tmp_path):
    # POSIX: a background job of a script starts with SIGINT ignored; ferl leaves it so (SIGTERM stops it).
    proc = st.start_sweep(tmp_path, sigint_ignored=True)
    try:
        st.wait_for_workers(proc)
        os.killpg(proc.pid, signal.SIGINT)
        time.sleep(1.0)  # five times the driver's POLL_SECONDS
        assert proc.poll() is None, "the sweep stopped on a SIGINT that it was started ignoring"
        os.kill(proc.pid, signal.SIGTERM)
        out, err = proc.communicate(timeout=st.EXIT_WITHIN)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode == 143, err
    assert "terminated: finished runs are kept" in " ".join(err.split())


def test_workers_exit_when_the_driver_is_killed(tmp_path):
    proc = st.start_sweep(tmp_path)
    try:
        workers = st.wait_for_workers(proc)
        os.kill(proc.pid, signal.SIGKILL)  # as the out-of-memory killer or a scheduler would
        proc.wait(timeout=5)
        left = st.wait_gone(proc.pid, 5.0)
        assert not left, f"left behind: {[st._cmdline(p) for p in left]} (workers were {workers})"
    finally:
        if st.session_processes(proc.pid):
            os.killpg(proc.pid, signal.SIGKILL)
    runs = tmp_path / "out" / "runs"
    half_written = [p for p in runs.iterdir() if not p.name.startswith(".") and not results.is_finished(p)]
    assert half_written == []


def test_a_killed_worker_costs_only_its_run_which_is_redone(tmp_path):
    proc = st.start_sweep(tmp_path, SMALL_SWEEP)
    try:
        workers = st.wait_for_workers(proc)
        time.sleep(0.5)
        os.kill(workers[0], signal.SIGKILL)
        out, err = proc.communicate(timeout=240)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    text = " ".join((out + err).split())
    assert proc.returncode == 0, text
    assert "a worker process died" in text and "started again" in text
    assert "failed" not in err.lower().replace("failed 0", "")
    configs = expand_spec(read_sweep_spec(tmp_path / "sweep.toml"))
    assert len(finished_runs(tmp_path / "out")) == len(configs) == 6


# --- tasks that wait for others (the compile-once plan of local sweeps) ------------------------------


def test_a_task_waits_for_the_one_it_names_and_runs_where_it_ran(tmp_path):
    from pool_tasks import pid_after  # noqa: PLC0415

    from ferl.experiments.workers import WorkerPool  # noqa: PLC0415

    tasks = [(1.0,), (0.0,), (0.0,), (0.0,)]
    after = [None, 0, 0, None]
    with WorkerPool(2) as pool:
        order = list(pool.run(pid_after, tasks, after))
    indices = [i for i, _ in order]
    pids = dict(order)
    assert sorted(indices) == [0, 1, 2, 3]
    assert indices.index(0) < indices.index(1) and indices.index(0) < indices.index(2)
    assert indices[0] == 3  # free of any wait: it ran at once in the other worker
    assert pids[1] == pids[0]  # the worker that ran task 0 took the first task that waited for it


def test_after_must_name_an_earlier_task():
    from ferl.experiments.workers import WorkerPool  # noqa: PLC0415

    with WorkerPool(2) as pool, pytest.raises(ValueError, match="earlier task"):
        list(pool.run(print, [(), ()], [1, None]))
    with WorkerPool(2) as pool, pytest.raises(ValueError, match="entries"):
        list(pool.run(print, [(), ()], [None]))


def test_an_idle_worker_that_dies_is_replaced_without_a_word(recwarn):
    import threading  # noqa: PLC0415

    from pool_tasks import pid_after  # noqa: PLC0415

    from ferl.experiments.workers import WorkerPool  # noqa: PLC0415

    killed = []

    def kill_the_idle_worker():  # while task 0 runs, the other worker idles: its tasks wait for task 0
        idle = [w for w in pool._workers if w.index is None]
        killed.append(idle[0].process.pid)
        os.kill(killed[0], signal.SIGKILL)

    with WorkerPool(2) as pool:
        timer = threading.Timer(1.0, kill_the_idle_worker)
        timer.start()
        pids = dict(pool.run(pid_after, [(3.0,), (0.0,), (0.0,)], [None, 0, 0]))
        timer.join()
    assert sorted(pids) == [0, 1, 2]
    assert killed and killed[0] not in pids.values()
    assert not [w for w in recwarn if "died" in str(w.message)]
