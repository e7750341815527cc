"""``ferl.compiled``: every kernel's on-disk cache is stamped with all of ferl's compiled sources."""

from __future__ import annotations

import importlib
import json
import os
import pkgutil
import shutil
import subprocess
import sys
import textwrap

from numba.core.registry import CPUDispatcher

import ferl
from ferl import compiled


def _kernel_modules():
    """Every ferl module outside compiled.NO_COMPILED_CODE, imported."""
    names = [m.name for m in pkgutil.walk_packages(ferl.__path__, "ferl.")]
    left_out = {part.removesuffix(".py") for part in compiled.NO_COMPILED_CODE}
    kept = [n for n in names if n.split(".")[1] not in left_out]
    return [importlib.import_module(n) for n in kept]


def _copy_package(tmp_path):
    """A copy of ferl's sources (no caches) as ``tmp_path/ferl``."""
    package = tmp_path / "ferl"
    shutil.copytree(compiled.PACKAGE_DIR, package, ignore=shutil.ignore_patterns("__pycache__"))
    return package


def test_every_kernel_uses_the_package_wide_cache():
    dispatchers = [
        (module.__name__, name, value)
        for module in _kernel_modules()
        for name, value in vars(module).items()
        if isinstance(value, CPUDispatcher) and value.__module__ == module.__name__
    ]
    assert len(dispatchers) > 30  # the engines, traces, approximators, both environments
    plain = [f"{m}.{n}" for m, n, d in dispatchers if not isinstance(d._cache, compiled.PackageCache)]
    assert plain == [], "compile these with ferl.compiled.jit or kernel, not numba.njit"


def test_the_parts_left_out_of_the_stamp_hold_no_compiled_code():
    for part in compiled.NO_COMPILED_CODE:
        path = compiled.PACKAGE_DIR / part
        files = sorted(path.rglob("*.py")) if path.is_dir() else [path] if path.exists() else []
        for file in files:
            text = file.read_text()
            for marker in ("import numba", "from numba", "njit", "@kernel", "@jit", "kernel(", "jit("):
                assert marker not in text, f"{file} uses {marker!r} but is left out of the source stamp"


def test_source_stamp_follows_the_kernel_sources_only(tmp_path):
    package = _copy_package(tmp_path)
    stamp = compiled.stamp_of(package)
    assert stamp == compiled.stamp_of(package)
    assert compiled.stamp_of(compiled.PACKAGE_DIR) == compiled.source_stamp()
    (package / "cli" / "app.py").write_text("# the CLI changed\n")
    assert compiled.stamp_of(package) == stamp  # left out: no recompile for a CLI edit
    traces = package / "agents" / "traces.py"
    traces.write_text(traces.read_text().replace("FOLD_BELOW = 1e-3", "FOLD_BELOW = 1e-4"))
    assert compiled.stamp_of(package) != stamp
    (package / "agents" / "new_kernels.py").write_text("")
    assert len({stamp, compiled.stamp_of(package)}) == 2


def test_package_stamp_covers_every_source_file(tmp_path):
    package = _copy_package(tmp_path)
    assert compiled.stamp_of(compiled.PACKAGE_DIR, left_out=()) == compiled.package_stamp()
    assert compiled.package_stamp() != compiled.source_stamp()
    stamp = compiled.stamp_of(package, left_out=())
    (package / "cli" / "app.py").write_text("# the CLI changed\n")
    assert compiled.stamp_of(package, left_out=()) != stamp  # which code made a result: all of it counts


CALLER = """
from ferl.compiled import kernel
from ferl.envs._probe_callee import value


@kernel
def call():
    return value() + 10
"""

RUN = """
import json, sys
sys.path.insert(0, sys.argv[1])
from ferl.engine._probe_caller import call
print(json.dumps({"value": call(), "hits": sum(call.stats.cache_hits.values())}))
"""


def test_editing_a_called_kernel_in_another_file_recompiles_its_caller(tmp_path):
    """Numba alone would keep the caller's cached code (it stamps each function with its own file only), so
    the second edit below would still print 11."""
    package = _copy_package(tmp_path)
    callee = package / "envs" / "_probe_callee.py"
    callee.write_text("from ferl.compiled import kernel\n\n\n@kernel\ndef value():\n    return 1\n")
    (package / "engine" / "_probe_caller.py").write_text(textwrap.dedent(CALLER))
    env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR", "NUMBA_DISABLE_JIT")}

    def run():
        command = [sys.executable, "-c", RUN, str(tmp_path)]
        out = subprocess.run(command, capture_output=True, text=True, env=env)
        assert out.returncode == 0, out.stderr
        return json.loads(out.stdout.strip().splitlines()[-1])

    assert run() == {"value": 11, "hits": 0}  # compiled and saved
    assert run() == {"value": 11, "hits": 1}  # loaded from the cache
    (package / "analysis" / "figure4.py").write_text("# a plot changed\n")
    assert run() == {"value": 11, "hits": 1}  # still loaded: no compiled code there
    callee.write_text(callee.read_text().replace("return 1", "return 2"))
    assert run() == {"value": 12, "hits": 0}  # the callee's file changed: the caller compiled again
    assert run() == {"value": 12, "hits": 1}


ON_COMPILE = """
import json, sys
sys.path.insert(0, sys.argv[1])
from ferl.compiled import on_compile
import probe_cached
calls = []
with on_compile(lambda: calls.append("compiling")):
    probe_cached.twice(2.0)
    probe_cached.twice(3.0)  # compiled (or loaded) already: no second call
print(json.dumps(calls))
"""


def test_on_compile_is_called_once_on_a_compile_and_not_on_a_cache_load(tmp_path):
    (tmp_path / "probe_cached.py").write_text(
        "from ferl.compiled import jit\n\n\n@jit\ndef twice(x):\n    return 2.0 * x\n"
    )
    env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR", "NUMBA_DISABLE_JIT")}

    def run():
        out = subprocess.run(
            [sys.executable, "-c", ON_COMPILE, str(tmp_path)], capture_output=True, text=True, env=env
        )
        assert out.returncode == 0, out.stderr
        return json.loads(out.stdout.strip().splitlines()[-1])

    assert run() == ["compiling"]  # not in the cache yet: compiled
    assert run() == []  # loaded from the cache


@compiled.kernel
def _draws(rng, out):
    for i in range(out.shape[0]):
        out[i] = compiled.generator_from(rng).random()


def test_a_generator_handle_draws_the_generators_own_numbers():
    import numpy as np

    rng, twin = np.random.default_rng(7), np.random.default_rng(7)
    handle = compiled.generator_handle(rng)
    out = np.zeros(5)
    draws = compiled.machine_code(_draws, (handle, out))
    draws(handle, out)
    np.testing.assert_array_equal(out, twin.random(5))
    assert rng.random() == twin.random()  # the generator itself moved on by the five draws
    _draws(rng, out)  # the kernel also takes the generator itself
    np.testing.assert_array_equal(out, twin.random(5))
