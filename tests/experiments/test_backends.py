"""The local backend's plan: each kernel specialization that several runs share compiled once, in one
worker, before its runs (cold start of a sweep, issue 23 item 6)."""

from __future__ import annotations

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
