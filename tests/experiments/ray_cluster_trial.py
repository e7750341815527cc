"""A sweep on a real two-node Ray cluster whose worker node dies mid-sweep (issue 13, point 11).

Starts a head node (``ray start --head``) and a second node (``ray start --address``) on this machine,
one CPU each, runs a sweep with ``ferl sweep --backend ray --address HEAD``, kills the second node's
raylet (and with it the runs it held) while the sweep runs, and checks that the sweep either finishes
(Ray runs the lost tasks again on the head node) or stops with one clear line, that running the same
command again completes it, and that every run's episodes and parameters equal those of the same sweep
run locally. Needs Ray (``pip install "ferl[ray]"``) and about a minute::

    python tests/experiments/ray_cluster_trial.py
"""

from __future__ import annotations

import argparse
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

SWEEP = """
task = "gridworld"
methods = ["scaled-ferl", "nnrl"]
runs = 6
episodes = 600
"""
HEAD_PORT = 6391
WORKER_NODE_PORT = 6400


def ray_cli(*args, check=True):
    ray = Path(sys.executable).with_name("ray")
    env = dict(os.environ, RAY_USAGE_STATS_ENABLED="0")
    return subprocess.run([str(ray), *args], capture_output=True, text=True, env=env, check=check)


def start_cluster(temp_dir: Path):
    ray_cli("start", "--head", f"--port={HEAD_PORT}", "--num-cpus=1", "--include-dashboard=false",
            "--disable-usage-stats", f"--temp-dir={temp_dir}")  # fmt: skip
    ports = (f"--node-manager-port={WORKER_NODE_PORT}", f"--object-manager-port={WORKER_NODE_PORT + 1}")
    ray_cli("start", f"--address=127.0.0.1:{HEAD_PORT}", "--num-cpus=1", *ports)


def worker_node_pids() -> list[int]:
    """The raylet of the second node and the processes it started (its Ray workers)."""
    out = subprocess.run(["ps", "-eo", "pid,ppid,args"], capture_output=True, text=True).stdout
    rows = [line.split(None, 2) for line in out.splitlines()[1:]]
    raylet = [int(p) for p, _, a in rows if "raylet" in a and f"node_manager_port={WORKER_NODE_PORT}" in a]
    children = [int(p) for p, pp, _ in rows if raylet and int(pp) in raylet]
    return raylet + children


def ferl_sweep(spec: Path, out: Path, *extra) -> subprocess.Popen:
    cmd = [sys.executable, "-m", "ferl", "sweep", str(spec), "--out", str(out), "--no-progress", *extra]
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def same_runs(a: Path, b: Path) -> list[str]:
    """Names of the runs whose episodes or parameters differ between sweep directories a and b."""
    import pyarrow.parquet as pq

    names_a = sorted(p.name for p in (a / "runs").iterdir() if not p.name.startswith("."))
    names_b = sorted(p.name for p in (b / "runs").iterdir() if not p.name.startswith("."))
    if names_a != names_b:
        return ["different run directories"]
    differ = []
    for name in names_a:
        if not pq.read_table(a / "runs" / name / "episodes.parquet").equals(
            pq.read_table(b / "runs" / name / "episodes.parquet")
        ):
            differ.append(name)
            continue
        with (
            np.load(a / "runs" / name / "params.npz") as pa_,
            np.load(b / "runs" / name / "params.npz") as pb,
        ):
            if any(not np.array_equal(pa_[k], pb[k]) for k in pa_.files if k != "__meta__"):
                differ.append(name)
    return differ


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--kill-after", type=float, default=8.0, help="seconds into the sweep (default 8)")
    args = parser.parse_args(argv)
    work = Path(tempfile.mkdtemp(prefix="ferl-ray-cluster-"))
    spec = work / "sweep.toml"
    spec.write_text(SWEEP)
    try:
        local = ferl_sweep(spec, work / "local", "--jobs", "1")
        local.communicate(timeout=600)
        print(f"local sweep: exit {local.returncode}", flush=True)
        start_cluster(work / "ray")
        print("cluster: head node and a second node started", flush=True)
        address = f"127.0.0.1:{HEAD_PORT}"
        proc = ferl_sweep(spec, work / "ray-sweep", "--backend", "ray", "--address", address)
        time.sleep(args.kill_after)
        victims = worker_node_pids()
        for pid in victims:
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        print(
            f"killed the second node ({len(victims)} processes) {args.kill_after} s into the sweep",
            flush=True,
        )
        out, err = proc.communicate(timeout=600)
        print(f"sweep on the cluster: exit {proc.returncode}", flush=True)
        print(
            "  " + "\n  ".join(line for line in (out + err).splitlines() if line.strip())[-1500:], flush=True
        )
        if proc.returncode not in (0, 1) or "Traceback" in out + err:
            print("FAILED: the sweep neither finished nor stopped with a clear line")
            return 1
        again = ferl_sweep(spec, work / "ray-sweep", "--backend", "ray", "--address", address)
        out, err = again.communicate(timeout=600)
        print(f"the same command again: exit {again.returncode}", flush=True)
        if again.returncode != 0:
            print(out + err)
            return 1
        differ = same_runs(work / "local", work / "ray-sweep")
        print("results identical to the local sweep" if not differ else f"FAILED: differ: {differ}")
        return 1 if differ else 0
    finally:
        ray_cli("stop", "--force", check=False)
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
