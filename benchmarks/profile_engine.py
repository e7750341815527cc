"""Where a learning step spends its time: `perf` samples attributed to the engine's machine code.

    perf record -e cpu-clock -o perf.data python benchmarks/profile_engine.py gridworld scaled-ferl
    python benchmarks/profile_engine.py --report perf.data

Numba's compiled code has no symbols that ``perf`` can read, so ``perf report`` shows it as one anonymous
block. The first command learns for a while in one process (``--episodes``, after a warm-up that loads the
kernels), then copies every anonymous executable memory mapping of the process (where Numba's code lives)
into ``perf.data.code.npz`` (``--code``). The second reads the samples (``perf script``), disassembles
that code (``objdump``) and prints the hottest address ranges: runs of instructions that got samples,
split where many instructions in a row got none, each with its share of the samples in compiled code and
its hottest instructions. A reader tells the loops apart by those instructions; on the digit floor, for
example, the gradient add of ``ferl.agents.traces.add_input_gradient`` is the loop of loads, adds and
stores into the layer rows, the fold multiplies one half of a row by beta and adds it to the other, and
``exp_neg`` is the long chain of multiplies and broadcast adds (benchmarks/README.md has a worked example).

Each range is named after the kernel whose code it lies in (the nearest compiled kernel entry before it,
with the dtype of that specialisation; kernels inlined into another are part of its code). With
``--dtype both`` the process learns in float64 and float32 by turns, so one recording compares the two
dtypes part by part under the same machine conditions.

``-e cpu-clock`` is a software timer, so this works on virtual machines without hardware counters. Needs
``perf`` and ``objdump`` (binutils) on the PATH. Not part of the test run.
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
from collections import Counter

import numpy as np


def anonymous_code_mappings():
    """(start, end) of this process's anonymous executable mappings: JIT-compiled code."""
    regions = []
    with open("/proc/self/maps") as maps:
        for line in maps:
            fields = line.split()
            if len(fields) < 5 or "x" not in fields[1]:
                continue
            if len(fields) >= 6 and fields[5].strip():  # backed by a file or a kernel region ([vdso] ...)
                continue
            start, end = (int(x, 16) for x in fields[0].split("-"))
            regions.append((start, end))
    return regions


def kernel_entries():
    """{entry address: "name (dtype)"} of every compiled specialisation of ferl's kernels in this process.

    The report names each hot address range after the nearest kernel entry before it (an inlined kernel is
    part of its caller's code, so a range is named after the kernel it was inlined into)."""
    from numba.core.registry import CPUDispatcher

    entries = {}
    modules = [m for name, m in list(sys.modules.items()) if name == "ferl" or name.startswith("ferl.")]
    for module in modules:  # every module that learning loaded; only a loaded kernel can have run
        for attr, value in vars(module).items():
            if not isinstance(value, CPUDispatcher) or value.__module__ != module.__name__:
                continue
            for signature, cres in value.overloads.items():
                dtype = "float32" if "float32" in str(signature) else "float64"
                address = cres.library.get_pointer_to_function(cres.fndesc.llvm_func_name)
                entries[address] = f"{attr} ({dtype})"
    return entries


def record(task, method, dtype, episodes, repeats, code_path):
    """Learn in this process (``dtype`` "both": float64 and float32 by turns, so that one recording
    compares them under the same machine conditions), then save the compiled code and the kernel entries."""
    import ctypes

    from ferl.experiments.benchmark import benchmark_engine

    env_kwargs = {"n_goals": 4} if task == "robot" else None
    dtypes = ["float64", "float32"] if dtype == "both" else [dtype]
    for dt in dtypes:
        benchmark_engine(task, method, 1, dtype=dt, env_kwargs=env_kwargs)  # compile or load the cache
    for r in range(repeats):
        for dt in dtypes if r % 2 == 0 else dtypes[::-1]:
            row = benchmark_engine(task, method, episodes, dtype=dt, env_kwargs=env_kwargs)
            us, steps = row["us_per_step"], row["steps"]
            print(f"{task} {method} {dt}: {us:.2f} us/step over {steps} steps", flush=True)
    regions = anonymous_code_mappings()
    blobs = {f"code_{start:x}": np.frombuffer(ctypes.string_at(start, end - start), dtype=np.uint8)
             for start, end in regions}  # fmt: skip
    entries = kernel_entries()
    np.savez(code_path, pid=os.getpid(), entry_addresses=np.array(list(entries), dtype=np.uint64),
             entry_names=np.array(list(entries.values())), **blobs)  # fmt: skip
    print(f"wrote {len(regions)} code regions ({sum(e - s for s, e in regions) // 1024} KB) to {code_path}")


def disassemble(start, code, entries=()):
    """[(address, instruction text)] of the raw x86-64 bytes ``code`` loaded at ``start``.

    objdump decodes linearly, so constant pools or padding between functions can leave it out of step with
    the instruction boundaries for a while. The sweep is therefore restarted at every known function entry
    address in ``entries`` that lies inside the code (each segment is decoded on its own)."""
    cuts = sorted({0, len(code), *(a - start for a in entries if 0 < a - start < len(code))})
    rows = []
    for lo, hi in zip(cuts[:-1], cuts[1:], strict=True):
        rows.extend(_objdump(start + lo, code[lo:hi]))
    return rows


def _objdump(start, code):
    tmp = f"/tmp/ferl-profile-{os.getpid()}.bin"
    code.tofile(tmp)
    try:
        out = subprocess.run(
            ["objdump", "-D", "-b", "binary", "-mi386:x86-64", f"--adjust-vma={start:#x}", tmp],
            capture_output=True, text=True, check=True,
        ).stdout  # fmt: skip
    finally:
        os.remove(tmp)
    rows = []
    for line in out.splitlines():
        m = re.match(r"\s*([0-9a-f]+):\s+(?:[0-9a-f]{2} )+\s*(.*)", line)
        if m:
            rows.append((int(m.group(1), 16), m.group(2).strip()))
    return rows


def report(perf_data, code_path, top, gap):
    code = np.load(code_path)
    regions = [(int(k[5:], 16), code[k]) for k in code.files if k.startswith("code_")]
    script = subprocess.run(["perf", "script", "-i", perf_data, "-F", "ip"], capture_output=True, text=True)
    if script.returncode != 0:
        sys.exit(f"perf script failed: {script.stderr.strip()}")
    ips = [int(x, 16) for x in script.stdout.split()]
    in_code = Counter(ip for ip in ips if any(s <= ip < s + len(c) for s, c in regions))
    n_code = sum(in_code.values())
    print(f"{len(ips)} samples, {n_code} ({100 * n_code / max(len(ips), 1):.1f} %) in compiled code")
    entries = []  # recordings made before the entries were saved have none
    if "entry_names" in code.files:
        entries = sorted(zip(code["entry_addresses"].tolist(), code["entry_names"].tolist(), strict=True))
    entry_addresses = [a for a, _ in entries]
    clusters = []  # (start of the code region, [(address, instruction, samples)])
    for start, blob in regions:
        if not any(start <= ip < start + len(blob) for ip in in_code):
            continue
        current, cold = [], 0
        for address, text in disassemble(start, blob, entry_addresses):
            hits = in_code.get(address, 0)
            if hits and cold >= gap and current:
                clusters.append((start, current))
                current = []
            cold = 0 if hits else cold + 1
            current.append((address, text, hits))
        clusters.append((start, current))
    ranked = sorted(clusters, key=lambda c: -sum(h for _, _, h in c[1]))
    for region, cluster in ranked[:top]:
        hot = [row for row in cluster if row[2]]
        if not hot:
            break
        share = 100 * sum(h for _, _, h in cluster) / n_code
        name = next((n for a, n in reversed(entries) if region <= a <= hot[0][0]), "?")
        first, last = hot[0][0], hot[-1][0]
        print(f"\n{share:5.1f} %  {first:#x}-{last:#x}  in {name}  ({len(hot)} instructions with samples)")
        for address, text, hits in sorted(hot, key=lambda r: -r[2])[:8]:
            print(f"   {100 * hits / n_code:5.2f} %  {address:#x}  {text}")


#: Where a recording writes its code dump: the recording process cannot see perf's ``-o``.
DEFAULT_CODE = "perf.data.code.npz"


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("task", nargs="?", choices=["gridworld", "robot"], default="gridworld")
    parser.add_argument("method", nargs="?", choices=["scaled-ferl", "ferl", "nnrl"], default="scaled-ferl")
    parser.add_argument("--dtype", choices=["float64", "float32", "both"], default="float64",
                        help="both: float64 and float32 by turns in one recording")  # fmt: skip
    parser.add_argument("--episodes", type=int, default=None, help="per repeat (default 10000; robot 20)")
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--code", default=None, help=f"code dump (default: {DEFAULT_CODE})")
    parser.add_argument("--report", metavar="PERF_DATA", help="analyse a recording instead of running")
    parser.add_argument("--top", type=int, default=12, help="address ranges to print")
    parser.add_argument("--gap", type=int, default=24, help="cold instructions that end a range")
    args = parser.parse_args(argv)
    if args.report:
        code = args.code or next(
            (c for c in (f"{args.report}.code.npz", DEFAULT_CODE) if os.path.exists(c)), None
        )
        if code is None or not os.path.exists(code):
            parser.error(f"no code dump for {args.report}: pass --code (recordings write {DEFAULT_CODE})")
        report(args.report, code, args.top, args.gap)
    else:
        episodes = args.episodes or (20 if args.task == "robot" else 10000)
        record(args.task, args.method, args.dtype, episodes, args.repeats, args.code or DEFAULT_CODE)


if __name__ == "__main__":
    main()
