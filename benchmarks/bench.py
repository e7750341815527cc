"""Benchmarks of ferl's compiled learning engine: ``python benchmarks/bench.py [--quick] [--json out.json]``.

For each task (the digit floor; the robot task with 1 and 4 goals) and method (scaled FERL, FERL, NNRL) it
measures, on this machine:

- engine steps/s of one learning run on one core, float64 and float32 (``ferl.experiments.benchmark``: a fresh
  learner from the run configuration of Table 1, two warm-up episodes, then a fixed number of episodes);
- the same for the plain NumPy implementation of the same algorithm (``numpy_baseline.py``), in this process,
  over a fixed number of steps from a fresh learner, and the ratio;
- that the NumPy implementation and the engine give the same episodes on the first few hundred steps;
- aggregate steps/s of one independent run per core, in worker processes started together;
- start-up time to the end of the first learning episode of a new ``python`` process, cold (an empty
  ``NUMBA_CACHE_DIR``: everything compiles) and warm (that cache filled), and that process's peak memory.

Not part of the test run; timings are never asserted. See README.md beside this file for the columns.
"""

from __future__ import annotations

import os

# One core means one thread: the NumPy baseline must not spread its matrix products over a BLAS pool.
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import platform  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from concurrent.futures import ProcessPoolExecutor  # noqa: E402
from multiprocessing import Manager, get_context  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
import ferl  # noqa: E402
from bench_scaling import machine_scaling, paired_rounds, scaling, timed, totals  # noqa: E402
from ferl.engine import run as run_engine  # noqa: E402
from ferl.experiments.benchmark import benchmark_engine  # noqa: E402
from ferl.experiments.config import resolve_config  # noqa: E402
from ferl.experiments.results import atomic_write_bytes  # noqa: E402
from ferl.experiments.train import make_agent, make_env  # noqa: E402
from ferl.methods import PAPER_METHODS as METHODS  # noqa: E402  (the NumPy baseline has these three)
from numpy_baseline import DenseSarsa  # noqa: E402

#: (label, task, env_kwargs) of the benchmarked settings.
TASKS = {
    "gridworld": ("gridworld", {}),
    "robot-1goal": ("robot", {"n_goals": 1}),
    "robot-4goals": ("robot", {"n_goals": 4}),
}

#: Sizes per task: engine episodes per timed run and NumPy baseline steps; rounds (best of); the aggregate's
#: seconds per run and rounds.
SIZES = {
    "full": {"gridworld": (3000, 2000), "robot": (20, 200), "repeats": 5, "aggregate": (3.0, 2)},
    "quick": {"gridworld": (600, 500), "robot": (4, 60), "repeats": 1, "aggregate": (1.0, 1)},
    "tiny": {"gridworld": (3, 40), "robot": (1, 10), "repeats": 1, "aggregate": (0.05, 1)},  # the smoke test
}

#: Steps on which the NumPy implementation must reproduce the engine's episodes (episodes cut at 100 steps).
CHECK_STEPS = 300
CHECK_EPISODE_STEPS = 100


# ------------------------------------------------------------------------------------------ one core


def engine_rate(label, method, episodes, dtype="float64", seed=0, repeats=1):
    """Best-of-``repeats`` engine row (``ferl.experiments.benchmark.benchmark_engine``)."""
    task, kw = TASKS[label]
    rows = [benchmark_engine(task, method, episodes, seed, dtype, env_kwargs=kw) for _ in range(repeats)]
    return max(rows, key=lambda r: r["steps_per_second"])


def numpy_rate(label, method, n_steps, seed=0, repeats=1):
    """Steps/s of the NumPy baseline over ``n_steps`` steps from a fresh learner (best of ``repeats``)."""
    task, kw = TASKS[label]
    best = None
    for _ in range(repeats):
        env, agent, env_seed = make_agent(resolve_config(task, method, seed=seed, env_kwargs=kw))
        learner = DenseSarsa.from_agent(agent)
        start = time.perf_counter()
        records = learner.run_steps(env, n_steps, seed=env_seed)
        seconds = time.perf_counter() - start
        steps = sum(r["steps"] for r in records)
        rate = steps / seconds
        if best is None or rate > best["steps_per_second"]:
            best = {"steps": steps, "seconds": seconds, "steps_per_second": rate, "us_per_step": 1e6 / rate}
    return best


def check_same_episodes(label, method, n_steps=CHECK_STEPS, seed=0):
    """Run the engine and the NumPy baseline side by side from the same fresh learner and seeds.

    Episodes are cut at ``CHECK_EPISODE_STEPS`` steps so that the check covers several of them. Returns
    ``{"same_episodes", "steps", "max_param_diff"}``: the per-episode steps and rewards must be identical and
    the parameters equal to rounding.
    """
    task, kw = TASKS[label]
    config = resolve_config(task, method, seed=seed, env_kwargs=kw)
    _, agent, env_seed = make_agent(config)
    learner = DenseSarsa.from_agent(agent)
    env_engine = make_env(config, max_episode_steps=CHECK_EPISODE_STEPS)
    env_numpy = make_env(config, max_episode_steps=CHECK_EPISODE_STEPS)
    same, steps, first = True, 0, True
    while steps < n_steps:
        ours = run_engine(agent, env_engine, 1, seed=env_seed if first else None)
        ref = learner.run_episode(env_numpy, seed=env_seed if first else None)
        first = False
        same = same and int(ours["steps"][0]) == ref["steps"] and float(ours["reward"][0]) == ref["reward"]
        steps += ref["steps"]
    diff = max(
        float(np.max(np.abs(agent.approximator.params[k] - learner.params[k]))) for k in learner.params
    )
    return {"same_episodes": bool(same), "steps": steps, "max_param_diff": diff}


# ------------------------------------------------------------------------------------------ all cores


#: Episodes per engine call in a timed aggregate run (it stops at the first call that ends past its time).
AGGREGATE_CHUNK = {"gridworld": 20, "robot": 1}


def _timed_run(label, method, seconds, seed, barrier):
    """Worker: warm up (load the compiled code), wait for the others, then learn for ``seconds``."""
    task, kw = TASKS[label]
    config = resolve_config(task, method, seed=seed, env_kwargs=kw)
    env, agent, env_seed = make_agent(config)
    run_engine(agent, env, 2, seed=env_seed)
    return timed(lambda: int(run_engine(agent, env, AGGREGATE_CHUNK[task])["steps"].sum()), seconds, barrier)


def aggregate_rate(pool, barriers, workers, label, method, seconds, repeats=1):
    """Steps/s of a batch of ``workers`` independent runs (seeds 0, 1, ...) on all cores and on one core.

    Each round runs the batch twice in the same worker processes: one run per process, all started together
    at a barrier and learning for ``seconds`` (``steps_per_second``: total steps over the wall-clock time
    from the first start to the last end), and the same runs one after the other in one process, each for
    ``seconds`` too (``one_core_steps_per_second``). Timing by duration rather than by episodes keeps every
    window long enough on a machine whose speed drifts, whatever the method's episode lengths. The rounds
    alternate so that both see the same machine; the best round of each is kept. Their ratio is the
    scaling; ``scaling_per_round`` has each round's own ratio (its two halves seconds apart).
    ``steps_per_cpu_second`` sums each run's steps per second of its own CPU time: what the batch reaches
    with a core per run, whatever else the machine is doing.
    """

    def submit(barrier, seed):
        return pool.submit(_timed_run, label, method, seconds, seed, barrier)

    rounds = paired_rounds(barriers, workers, submit, repeats)
    best_all, best_one, per_round = None, None, []
    for together, alone in rounds:
        steps, wall, one_steps, one_seconds = totals(together, alone)
        per_round.append(scaling(together, alone))
        row = {
            "steps": steps,
            "seconds": wall,
            "steps_per_second": steps / wall,
            "steps_per_cpu_second": sum(r[0] / r[3] for r in together),
        }
        one = {
            "one_core_steps": one_steps,
            "one_core_seconds": one_seconds,
            "one_core_steps_per_second": one_steps / one_seconds,
        }
        if best_all is None or row["steps_per_second"] > best_all["steps_per_second"]:
            best_all = row
        if best_one is None or one["one_core_steps_per_second"] > best_one["one_core_steps_per_second"]:
            best_one = one
    return {"workers": workers, "seconds_per_run": seconds, "rounds": repeats, **best_all, **best_one,
            "scaling_per_round": per_round}  # fmt: skip


# ------------------------------------------------------------------------------------------ start-up

_STARTUP_CODE = """
import json, resource, sys, time
from ferl.engine import run
from ferl.experiments.config import resolve_config
from ferl.experiments.train import make_agent
task, method, kw, more = sys.argv[1], sys.argv[2], json.loads(sys.argv[3]), int(sys.argv[4])
env, agent, seed = make_agent(resolve_config(task, method, seed=0, env_kwargs=kw))
run(agent, env, 1, seed=seed)
first = time.time()
run(agent, env, more)
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
try:  # Linux carries the parent's high-water mark into ru_maxrss across exec; VmHWM is this process's own
    peak = int(next(line for line in open("/proc/self/status") if line.startswith("VmHWM")).split()[1])
except (OSError, StopIteration):
    pass
print(json.dumps({"first_episode_done": first, "maxrss_kb": peak}))
"""


def startup(label, method, cache_dir, more_episodes):
    """Seconds from launching ``python`` to the end of its first learning episode, and its peak memory.

    The child then learns ``more_episodes`` more episodes so that its peak memory is that of a real run.
    ``cache_dir=None`` keeps this process's Numba cache.
    """
    task, kw = TASKS[label]
    env = dict(os.environ) if cache_dir is None else {**os.environ, "NUMBA_CACHE_DIR": str(cache_dir)}
    args = [sys.executable, "-c", _STARTUP_CODE, task, method, json.dumps(kw), str(more_episodes)]
    launched = time.time()
    out = subprocess.run(args, env=env, capture_output=True, text=True, check=True)
    info = json.loads(out.stdout.strip().splitlines()[-1])
    return info["first_episode_done"] - launched, info["maxrss_kb"] / 1024.0


def startup_times(labels, methods, more_episodes):
    """Cold and warm start-up per (task, method). Each method has machine code of its own (its kernels are
    chosen at compile time, ``ferl.approximators.protocol``), so each gets its own cold compile; the
    environment's kernels, shared, are compiled by the first method's cold start only."""
    out = {}
    for label in labels:
        with tempfile.TemporaryDirectory(prefix="ferl-numba-cache-") as cache:
            for method in methods:
                cold, _ = startup(label, method, cache, 0)
                warm, peak = startup(label, method, cache, more_episodes[TASKS[label][0]])
                out[label, method] = {"cold_s": cold, "warm_s": warm, "peak_mb": peak}
    return out


# ------------------------------------------------------------------------------------------ the suite


def machine_info():
    model = platform.processor() or platform.machine()
    try:
        for line in subprocess.run(["lscpu"], capture_output=True, text=True).stdout.splitlines():
            if line.startswith("Model name:"):
                model = line.split(":", 1)[1].strip()
    except OSError:
        pass
    import numba

    return {
        "cpu": model,
        "cores": os.cpu_count(),
        "load_average_1min": os.getloadavg()[0],
        "python": platform.python_version(),
        "numpy": np.__version__,
        "numba": numba.__version__,
        "ferl": ferl.__version__,
        "commit": source_commit(),
    }


def source_commit():
    """The git commit of this checkout (with "+changes" when the working tree differs), or None."""
    repo = Path(__file__).resolve().parents[1]
    try:
        head = subprocess.run(["git", "-C", str(repo), "rev-parse", "HEAD"], capture_output=True, text=True)
        dirty = subprocess.run(["git", "-C", str(repo), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True)  # fmt: skip
    except OSError:
        return None
    if head.returncode != 0:
        return None
    return head.stdout.strip() + ("+changes" if dirty.stdout.strip() else "")


def run_suite(size="full", labels=tuple(TASKS), methods=METHODS, workers=None, progress=print, startup=True):
    """Every measurement of the module docstring; returns ``{"machine", "protocol", "rows"}``.

    ``startup=False`` leaves out the start-up times (fresh processes, the slowest part).
    """
    sizes = SIZES[size]
    repeats = sizes["repeats"]
    workers = workers or os.cpu_count() or 1
    rows = []
    machine = machine_info()  # the load average before the suite: other work on the cores skews the timings
    if machine["load_average_1min"] > 0.5:
        progress(f"warning: load average {machine['load_average_1min']:.2f}; other processes share the cores")
    start = time.time()
    progress("compiling / loading the kernels ...")
    for label in labels:  # compile (or load) everything once, outside the timings
        engine_rate(label, methods[0], 1)
        engine_rate(label, methods[0], 1, dtype="float32")
    ctx = get_context("spawn")  # a clean process per worker, as a user's batch of runs would be
    with Manager() as manager, ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
        barriers = {1: manager.Barrier(1), workers: manager.Barrier(workers)}
        progress("the machine's own scaling ...")
        machine["scaling_ceiling"] = machine_scaling(pool, barriers, workers, *sizes["aggregate"])
        for label in labels:
            task = TASKS[label][0]
            episodes, numpy_steps = sizes[task]
            for method in methods:
                progress(f"{label} {method} ...")
                rows.append(
                    _measure(
                        label,
                        method,
                        episodes,
                        numpy_steps,
                        repeats,
                        sizes["aggregate"],
                        pool,
                        barriers,
                        workers,
                    )
                )
    if startup:
        progress("start-up times (fresh python processes) ...")
        more = {"gridworld": sizes["gridworld"][0], "robot": sizes["robot"][0]}
        for row, times in zip(rows, _startup_rows(rows, labels, methods, more), strict=True):
            row["startup"] = times
    protocol = {
        "size": size,
        "repeats_best_of": repeats,
        "engine": "fresh learner (Table 1 settings, seed 0), 2 warm-up episodes, then the timed episodes; "
        "float64, float32 and NumPy timings alternate in rounds, best of each",
        "engine_episodes": {t: sizes[t][0] for t in ("gridworld", "robot")},
        "numpy": "fresh learner, the first N steps (its per-step cost does not depend on the policy)",
        "numpy_steps": {t: sizes[t][1] for t in ("gridworld", "robot")},
        "aggregate": f"seeds 0..{workers - 1} in {workers} spawned worker processes started at a barrier, "
        f"{sizes['aggregate'][0]} s each, against the same runs one after the other in one of them; "
        f"{sizes['aggregate'][1]} alternating rounds, best of each",
        "scaling_ceiling": "the same protocol for work that shares nothing (CEILING_WORK: a multiply-add "
        "chain, adds over arrays in L1 and in L2), once before the rows; machine_scaling_l1 per row: one "
        "round of the L1 work right after the row's aggregate",
        "startup": "python -c: launch to the end of the first learning episode; cold = empty NUMBA_CACHE_DIR",
        "threads": {v: os.environ.get(v) for v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS")},
    }
    machine["load_average_1min_after"] = os.getloadavg()[0]
    machine["suite_seconds"] = time.time() - start
    return {"machine": machine, "protocol": protocol, "rows": rows}


def _measure(label, method, episodes, numpy_steps, repeats, aggregate, pool, barriers, workers):
    """One row of the table: every measurement but the start-up times.

    The one-core timings (engine float64, float32, NumPy) alternate in ``repeats`` rounds and the best of
    each is kept, so that a slow phase of a shared machine does not fall on one of them only. The ratios
    of each round (timings a second or two apart) are kept too: their spread shows how much the machine
    drifted.
    """
    f64 = f32 = ref = None
    vs_numpy_rounds, f32_rounds = [], []
    for _ in range(repeats):
        a = engine_rate(label, method, episodes)
        b = engine_rate(label, method, episodes, dtype="float32")
        c = numpy_rate(label, method, numpy_steps)
        vs_numpy_rounds.append(a["steps_per_second"] / c["steps_per_second"])
        f32_rounds.append(b["steps_per_second"] / a["steps_per_second"])
        f64, f32, ref = _faster(f64, a), _faster(f32, b), _faster(ref, c)
    check = check_same_episodes(label, method, n_steps=min(CHECK_STEPS, 10 * numpy_steps))
    agg = aggregate_rate(pool, barriers, workers, label, method, *aggregate)
    # what the machine gives to work that shares nothing, right after (it drifts): one round
    ceiling = machine_scaling(pool, barriers, workers, aggregate[0], 1, kinds=("l1",))["l1"][0]
    one_core_cpu_rate = f64["steps"] / f64["cpu_seconds"]
    return {
        "task": label,
        "method": method,
        "engine": f64,
        "engine_float32": f32,
        "numpy": ref,
        "speedup_vs_numpy": f64["steps_per_second"] / ref["steps_per_second"],
        "float32_speedup": f32["steps_per_second"] / f64["steps_per_second"],
        "speedup_vs_numpy_per_round": vs_numpy_rounds,
        "float32_speedup_per_round": f32_rounds,
        "aggregate": agg,
        "aggregate_scaling": agg["steps_per_second"] / agg["one_core_steps_per_second"],
        "aggregate_cpu_scaling": agg["steps_per_cpu_second"] / one_core_cpu_rate,
        "machine_scaling_l1": ceiling,
        "equivalence": check,
    }


def _faster(best, row):
    return row if best is None or row["steps_per_second"] > best["steps_per_second"] else best


def _startup_rows(rows, labels, methods, more):
    times = startup_times(labels, methods, more)
    return [times[r["task"], r["method"]] for r in rows]


def _spread(row, key, fmt):
    """`` (lo-hi)``: the range of a ratio over the rounds, when there was more than one."""
    values = row.get(key, [])
    if len(values) < 2:
        return ""
    return f" ({fmt.format(min(values))}-{fmt.format(max(values))})"


def print_table(result, console=None):
    from rich.console import Console
    from rich.table import Table

    console = console or Console(width=max(Console().width, 210))  # the table is wide; so is a log file
    m = result["machine"]
    table = Table(title=f"ferl engine on {m['cpu']} ({m['cores']} cores), numba {m['numba']}")
    columns = (
        "task", "method", "steps/s", "us/step", "f32 steps/s", "f32 x", "numpy steps/s", "vs numpy",
        f"{result['rows'][0]['aggregate']['workers']}-proc steps/s", "scaling", "machine", "cpu scaling",
        "cold s", "warm s", "peak MB", "same eps",
    )  # fmt: skip
    for col in columns:
        table.add_column(col, justify="left" if col in ("task", "method") else "right")
    for r in result["rows"]:
        s = r.get("startup", {"cold_s": math.nan, "warm_s": math.nan, "peak_mb": math.nan})
        table.add_row(
            r["task"],
            r["method"],
            f"{r['engine']['steps_per_second']:,.0f}",
            f"{r['engine']['us_per_step']:.2f}",
            f"{r['engine_float32']['steps_per_second']:,.0f}",
            f"{r['float32_speedup']:.2f}" + _spread(r, "float32_speedup_per_round", "{:.2f}"),
            f"{r['numpy']['steps_per_second']:,.0f}",
            f"{r['speedup_vs_numpy']:.0f}x" + _spread(r, "speedup_vs_numpy_per_round", "{:.0f}"),
            f"{r['aggregate']['steps_per_second']:,.0f}",
            f"{r['aggregate_scaling']:.2f}" + _spread(r["aggregate"], "scaling_per_round", "{:.2f}"),
            f"{r['machine_scaling_l1']:.2f}",
            f"{r['aggregate_cpu_scaling']:.2f}",
            f"{s['cold_s']:.1f}",
            f"{s['warm_s']:.2f}",
            f"{s['peak_mb']:.0f}",
            "yes" if r["equivalence"]["same_episodes"] else "NO",
        )
    console.print(table)
    ceiling = m.get("scaling_ceiling")
    if ceiling:
        rounds = ", ".join(f"{kind} " + " ".join(f"{x:.2f}" for x in v) for kind, v in ceiling.items())
        workers = result["rows"][0]["aggregate"]["workers"]
        console.print(
            f"The machine's own {workers}-process scaling for work that shares nothing, per round: {rounds}. "
            "Column 'machine': the L1 work, right after each row's aggregate."
        )


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="smaller runs, one repeat (about 30 s)")
    parser.add_argument("--json", type=Path, help="also write the results to this JSON file")
    parser.add_argument("--workers", type=int, default=None, help="processes for the aggregate (all cores)")
    parser.add_argument("--tasks", nargs="+", choices=list(TASKS), default=list(TASKS))
    parser.add_argument("--methods", nargs="+", choices=list(METHODS), default=list(METHODS))
    args = parser.parse_args(argv)
    result = run_suite(
        "quick" if args.quick else "full",
        labels=tuple(args.tasks),
        methods=tuple(args.methods),
        workers=args.workers,
        progress=lambda msg: print(msg, file=sys.stderr, flush=True),
    )
    print_table(result)
    if args.json is not None:
        atomic_write_bytes(args.json, json.dumps(result, indent=2).encode())  # never half a file
    return result


if __name__ == "__main__":
    main()
