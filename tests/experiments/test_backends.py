"""The local backend's plan: each kernel specialization that several runs share compiled once, in one
worker, before its runs (cold start of a sweep, issue 23 item 6)."""

from __future__ import annotations

import dataclasses

import pytest

from ferl.experiments import backends
from ferl.experiments.config import resolve_config


def test_kernel_key_tells_specializations_apart():
    key = backends.kernel_key
    scaled, plain, net = (resolve_config("gridworld", m) for m in ("scaled-ferl", "ferl", "nnrl"))
    assert key(scaled) == key(plain)  # one model class; Z and alpha are numbers in it
    assert key(scaled) == key(dataclasses.replace(scaled, seed=3, tau0=0.5, hidden=20))
    assert key(scaled) != key(net)
    assert key(net) != key(resolve_config("gridworld", "nnrl-silu"))
    assert key(scaled) != key(resolve_config("robot", "scaled-ferl"))
    for change in ({"dtype": "float32"}, {"traces": "replacing"}, {"lam": 0.0}, {"scale_alpha": 0.1}):
        assert key(scaled) != key(dataclasses.replace(scaled, **change)), change


class FakePool:
    """WorkerPool's interface, running the tasks in this process in order; records what it was given."""

    seen = {}

    def __init__(self, n_workers, on_death=None, describe=None):
        FakePool.seen.update(n_workers=n_workers, describe=describe, on_death=on_death)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        pass

    def run(self, function, tasks, after=None):
        FakePool.seen.update(tasks=tasks, after=after)
        for i, task in enumerate(tasks):
            yield i, (task[0].__name__, task[1].method, task[1].seed)


@pytest.fixture
def fake_pool(monkeypatch):
    FakePool.seen = {}
    monkeypatch.setattr(backends, "WorkerPool", FakePool)
    return FakePool.seen


def test_shared_specializations_compile_once_before_their_runs(fake_pool):
    configs = [
        resolve_config("gridworld", m, seed=s) for m in ("scaled-ferl", "ferl", "nnrl") for s in (0, 1)
    ] + [resolve_config("gridworld", "nnrl-silu")]
    checkpoints = [f"c{i}" for i in range(len(configs))]
    out = list(backends.run_local(configs, 2, checkpoints))
    tasks, after = fake_pool["tasks"], fake_pool["after"]
    # two compiles (the free energy model of scaled-ferl and ferl; the sigmoid network); nnrl-silu's one
    # run compiles its own kernels
    assert [(t[0], t[1]) for t in tasks[:2]] == [
        (backends.compile_kernels, configs[0]),
        (backends.compile_kernels, configs[4]),
    ]
    assert tasks[2:] == [(backends.execute_run, c, p) for c, p in zip(configs, checkpoints, strict=True)]
    assert after == [None, None, 0, 0, 0, 0, 1, 1, None]
    assert fake_pool["n_workers"] == 2
    # the compiles are not results: every run comes once, by its own index
    assert out == [(i, ("execute_run", c.method, c.seed)) for i, c in enumerate(configs)]
    describe = fake_pool["describe"]
    assert describe(0) == "the compile of the kernels of run 1" and describe(1).endswith("run 5")
    assert describe(2) == "run 1"
    death = fake_pool["on_death"](3, -9)
    assert not death["ok"] and "died 2 times (signal 9)" in death["error"]


def test_runs_of_distinct_specializations_start_at_once(fake_pool):
    configs = [resolve_config("gridworld", m) for m in ("scaled-ferl", "nnrl")]
    list(backends.run_local(configs, 2))
    assert [t[0] for t in fake_pool["tasks"]] == [backends.execute_run] * 2
    assert fake_pool["after"] == [None, None]


def test_compile_kernels_reports_a_failure_instead_of_raising(monkeypatch):
    import ferl.experiments.train as train  # noqa: PLC0415

    def broken(config):
        raise FileNotFoundError("no data")

    monkeypatch.setattr(train, "make_agent", broken)
    payload = backends.compile_kernels(resolve_config("gridworld", "nnrl"))
    assert not payload["ok"] and payload["error"] == "FileNotFoundError: no data"


MODULE = "from ferl.compiled import jit\n\n\n@jit\ndef add_one(x):\n    return x + 1\n"
SAVER = """
import sys, time
import numpy as np
from numba.core import caching
sys.path.insert(0, sys.argv[1])
load_index = caching.IndexDataCacheFile._load_index

def slow_load_index(self):  # a wide window between reading a function's index and writing it back
    overloads = load_index(self)
    time.sleep(0.2)
    return overloads

caching.IndexDataCacheFile._load_index = slow_load_index
import racemod
while time.time() < float(sys.argv[2]):
    time.sleep(0.001)
for name in sys.argv[3].split(","):
    racemod.add_one(getattr(np, name)(1))
"""
LOADER = """
import sys
import numpy as np
from numba.core import event
sys.path.insert(0, sys.argv[1])
import racemod
compiled = []

class Listener(event.Listener):
    def on_start(self, ev):
        compiled.append(ev.data["args"])

    def on_end(self, ev):
        pass

with event.install_listener("numba:compile", Listener()):
    for name in sys.argv[2].split(","):
        assert racemod.add_one(getattr(np, name)(1)) == 2
print(len(compiled))
"""


def test_two_processes_saving_specializations_of_one_function_keep_them_all(tmp_path):
    """What lets two workers compile different specializations at once: ferl's cache saves one at a time
    (``ferl.compiled.PackageCache``); Numba's own rereads and rewrites the index, and lost 4-6 of these 12."""
    import subprocess  # noqa: PLC0415
    import sys  # noqa: PLC0415
    import time  # noqa: PLC0415

    (tmp_path / "racemod.py").write_text(MODULE)
    groups = ["int8,int16,int32,int64,uint8,float32", "uint16,uint32,uint64,float64,complex64,complex128"]
    start = str(time.time() + 4.0)  # both past their imports: the saves overlap
    savers = [subprocess.Popen([sys.executable, "-c", SAVER, str(tmp_path), start, g]) for g in groups]
    assert [p.wait(timeout=120) for p in savers] == [0, 0]
    loaded = subprocess.run(
        [sys.executable, "-c", LOADER, str(tmp_path), ",".join(groups)],
        capture_output=True, text=True, check=True, timeout=120,
    )  # fmt: skip
    assert loaded.stdout.strip() == "0"  # every specialization came from the cache
