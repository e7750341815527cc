"""Stop a sweep of many short runs with a signal, again and again, and check that it stops cleanly.

Each trial starts ``ferl sweep`` with two worker processes in a session of its own, waits until the
workers run, sends SIGTERM to the driver or SIGINT (Ctrl-C) to its whole process group at a random moment,
and checks: the sweep exits within ``EXIT_WITHIN`` seconds with the documented line and status (143 or
130), prints no traceback, and leaves no process of its session behind.

The test suite runs a few trials (tests/experiments/test_workers.py); the full check is

    python tests/experiments/signal_trials.py --trials 20
"""

from __future__ import annotations

import argparse
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

EXIT_WITHIN = 5.0
SWEEP = """
task = "gridworld"
methods = ["scaled-ferl", "nnrl"]
runs = 500
episodes = 20
[grid]
tau0 = [0.5, 1.0]
"""
EXPECTED = {signal.SIGTERM: ("terminated:", 143), signal.SIGINT: ("interrupted:", 130)}


def session_processes(sid: int) -> list[int]:
    """The live processes of session ``sid`` (Linux /proc)."""
    pids = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[3]) == sid and fields[0] != "Z":  # field 6 of stat: the session; skip zombies
            pids.append(int(entry.name))
    return pids


def children_of(pid: int) -> list[int]:
    out = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == pid and fields[0] != "Z":
                out.append(int(entry.name))
    return out


def start_sweep(
    workdir: Path, toml: str = SWEEP, jobs: int = 2, sigint_ignored: bool = False
) -> subprocess.Popen:
    """``ferl sweep`` in a session of its own (so that its whole process group can be signalled).

    SIGINT starts at its default, as from a terminal, or ignored (``sigint_ignored``), as for a background
    job of a script.
    """
    workdir.mkdir(parents=True, exist_ok=True)
    spec = workdir / "sweep.toml"
    spec.write_text(toml)
    cmd = [sys.executable, "-m", "ferl", "sweep", str(spec), "--out", str(workdir / "out")]
    cmd += ["--jobs", str(jobs), "--no-progress"]
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    return subprocess.Popen(
        cmd,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
        env=env,
        preexec_fn=_sigint_as_in_a_background_job if sigint_ignored else _sigint_as_in_a_terminal,
    )


def _sigint_as_in_a_background_job():
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _sigint_as_in_a_terminal():
    """SIGINT back to its default in the sweep, as for a command started from a terminal.

    A test run started in the background by a shell without job control (``cmd &`` in a script) inherits
    SIGINT ignored, the sweep inherits that from it, and ferl keeps an ignored SIGINT ignored (POSIX): the
    Ctrl-C trials then failed with "no exit 5.0 s after SIGINT" although the sweep did what it should.
    """
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def wait_for_workers(proc: subprocess.Popen, n: int = 2, timeout: float = 60.0) -> list[int]:
    """The driver's worker processes, once ``n`` of them run; ``RuntimeError`` if the sweep ended first."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise RuntimeError(f"the sweep ended before its workers started:\n{proc.stderr.read()}")
        workers = [p for p in children_of(proc.pid) if "ferl-worker" in _cmdline(p) or _is_spawned(p)]
        if len(workers) >= n:
            return workers
        time.sleep(0.1)
    raise RuntimeError("no workers after {timeout} s")


def _cmdline(pid):
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
    except OSError:
        return ""


def _wchan(pid):
    try:
        return f"{_cmdline(pid)[:60]}: {Path(f'/proc/{pid}/wchan').read_text()}"
    except OSError:
        return "?"


def _is_spawned(pid):
    return "multiprocessing.spawn" in _cmdline(pid) and "resource_tracker" not in _cmdline(pid)


def wait_gone(sid: int, timeout: float) -> list[int]:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        left = session_processes(sid)
        if not left:
            return []
        time.sleep(0.05)
    return session_processes(sid)


def trial(workdir: Path, sig: int, delay: float) -> tuple[str | None, float]:
    """One trial: (None when it passed, else what went wrong; seconds from the signal to the exit)."""
    proc = start_sweep(workdir)
    sid = proc.pid  # start_new_session: the driver leads its session and process group
    try:
        wait_for_workers(proc)
        time.sleep(delay)
        sent = time.monotonic()
        if sig == signal.SIGINT:
            os.killpg(proc.pid, sig)  # Ctrl-C reaches the whole foreground process group
        else:
            os.kill(proc.pid, sig)
        try:
            out, err = proc.communicate(timeout=EXIT_WITHIN)
        except subprocess.TimeoutExpired:
            where = {p: _wchan(p) for p in session_processes(sid)}
            os.killpg(proc.pid, signal.SIGKILL)
            _, err = proc.communicate()
            problem = (
                f"no exit {EXIT_WITHIN} s after {signal.Signals(sig).name} (waiting in: {where}); stderr:"
            )
            return f"{problem}\n{err[-2000:]}", EXIT_WITHIN
        took = time.monotonic() - sent
        return _verdict(proc, sig, out, err, sid, took), took
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()


def _verdict(proc, sig, out, err, sid, took):
    """What is wrong with a stopped sweep, or None."""
    word, code = EXPECTED[sig]
    if proc.returncode != code:
        return f"exit status {proc.returncode}, expected {code}; stderr:\n{err}"
    if f"{word} finished runs are kept" not in " ".join(err.split()):
        return f"no '{word}' line; stderr:\n{err}"
    if "Traceback" in out + err or "Exception ignored" in out + err:
        return f"a traceback was printed:\n{err}"
    left = wait_gone(sid, 3.0)
    if left:
        return f"processes left behind: {[_cmdline(p) for p in left]}"
    return None if took <= EXIT_WITHIN else f"took {took:.1f} s"


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=20, help="trials per signal (default 20)")
    parser.add_argument("--max-delay", type=float, default=15.0, help="longest wait before the signal (s)")
    parser.add_argument("--dir", type=Path, default=Path("signal-trials"), help="work directory")
    args = parser.parse_args(argv)
    rng = random.Random(0)
    failures = 0
    for sig in (signal.SIGTERM, signal.SIGINT):
        passed = 0
        for i in range(args.trials):
            delay = rng.uniform(0.0, args.max_delay)
            problem, took = trial(args.dir / f"{signal.Signals(sig).name}-{i}", sig, delay)
            passed += problem is None
            status = f"ok, exit {took:.2f} s after it" if problem is None else f"FAILED: {problem}"
            print(
                f"{signal.Signals(sig).name} trial {i + 1} (signal after {delay:.1f} s): {status}", flush=True
            )
        failures += args.trials - passed
        print(f"{signal.Signals(sig).name}: {passed} of {args.trials} trials passed", flush=True)
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
