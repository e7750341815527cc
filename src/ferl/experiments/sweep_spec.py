"""Sweep specifications: a TOML file describing a grid of learning runs, checked before anything runs.

A sweep file (the shipped presets in ``ferl/presets/*.toml`` use the same format)::

    task = "gridworld"                       # required: "gridworld" or "robot"
    methods = ["scaled-ferl", "ferl", "nnrl"]  # required: non-empty list, no repeats
    runs = 20                                # seeds 0..runs-1; or instead:
    # seeds = [0, 1, 2, 7]                   # an explicit list of run seeds (exactly one of runs / seeds)
    episodes = 50000                         # optional; default: config.DEFAULT_EPISODES of the task
    description = "free text"                # optional; ignored

    [grid]                                   # optional; the cartesian product of these lists is swept
    tau0 = [0.5, 1.0, 2.0]
    tauk = [0.01, 0.001, 0.0005]
    # alpha, gamma, lam, hidden, scale (a number or a rule: "sqrt_inputs", "hidden_aware", "learnable"),
    # scale_alpha (the step size of a learned Z), dtype ("float64"/"float32"),
    # bias_init_std, weight_init_std, traces ("accumulating"/"replacing").  A single value instead of
    # a list means that one value for every run.  A key left out takes the paper's Table 1 setting of
    # each method (see ferl.experiments.config), so one file can hold all three methods with their own
    # alpha, scale and (robot) tauk.

    [[variant]]                              # optional, repeatable: one-factor-at-a-time designs
    alpha = [0.001, 0.002, 0.004]            # [grid] with these keys replaced; lists swept as in [grid]
    [[variant]]
    traces = "replacing"
    [[variant]]
    episodes = [100000, 200000]              # a variant may also set the episodes (only a variant may)
    [[variant]]
    methods = ["scaled-ferl"]                # and restrict the methods it applies to (a subset of the
    scale = ["sqrt_inputs", "learnable"]     # top-level methods; by default all of them)

    [env]                                    # optional; keyword arguments of the task's environment
    images_per_state = 20                    # a single value: used as is
    # n_goals = [1, 2, 3, 4]                 # a list: swept like a grid key (robot task)
    # (to pass a list as one value, wrap it in another list: key = [[1, 2]])

The runs of a sweep are every combination of method x env point x grid point x seed, in that order. With
``[[variant]]`` tables the grid points are those of each variant in turn (``[grid]`` updated by the
variant's keys), and a run that two variants share (the baseline that every one-factor variant lists, say)
is run once: the runs are deduplicated by run id. A variant's ``episodes`` take precedence over the
top-level ``episodes`` (and over ``ferl reproduce --episodes``, which sets the top level). A variant's
``methods`` name the top-level methods it is run for (so one file can run FERL at Z = 1 beside scaled FERL
at several scales); ``--methods`` overrides of the top level keep, of each variant, the methods it names.
Any unknown key, wrong type or out-of-range value is rejected with ``ValueError("FILE: KEY: reason")``
before a single run starts: the whole grid is expanded and every point goes through
:func:`ferl.experiments.config.resolve_config`, and the environment is built once for every distinct
``[env]`` combination. Relative paths in ``[env]`` (``mnist_path``) are relative to the working directory.

Every run has an id, :func:`run_id`: the first 12 hex digits of the sha256 of the sorted JSON of its
resolved configuration, so the same configuration always maps to the same run directory
(``<out>/runs/<task>-<method>-<run_id>``) and any changed value to a different one. A part of a sweep
(``ferl sweep --runs/--methods/--only``: :meth:`SweepSpec.with_overrides`, :func:`select_runs`) therefore has
the whole sweep's ids, and the whole sweep, run later into the same directory, skips the runs it finished.
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import math
import re
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

from ferl.experiments.config import METHODS, TASKS, RunConfig, env_defaults, resolve_config

TOP_LEVEL_KEYS = ("task", "methods", "runs", "seeds", "episodes", "description", "grid", "env", "variant")
#: Keys of ``[grid]``, in the order they are expanded (the order in the file does not matter).
GRID_KEYS = (
    "tau0", "tauk", "alpha", "gamma", "lam", "hidden", "scale", "dtype", "bias_init_std", "weight_init_std",
    "traces", "scale_alpha",
)  # fmt: skip
#: Keys of a ``[[variant]]`` table: the grid keys, the number of episodes and the methods it applies to.
VARIANT_KEYS = (*GRID_KEYS, "episodes", "methods")
RUN_ID_LENGTH = 12
#: A sweep of more runs than this needs a confirmation (``ferl sweep --yes``): the paper's largest study
#: has 540 runs, so a bigger grid is more likely a typo than a plan.
CONFIRM_ABOVE = 10_000
#: No sweep may have more runs than this: its run list alone would take gigabytes.
MAX_RUNS = 1_000_000


@dataclass(frozen=True)
class SweepSpec:
    """A parsed, structurally checked sweep file; :func:`expand_spec` turns it into run configurations."""

    task: str
    methods: tuple[str, ...]
    seeds: tuple[int, ...]
    episodes: int | None = None
    grid: dict = field(default_factory=dict)  # key -> tuple of values
    env: dict = field(default_factory=dict)  # key -> tuple of values (a scalar becomes a 1-tuple)
    source: str = "<sweep>"  # file name used in error messages
    description: str = ""
    variants: tuple = ()  # of dicts key -> tuple of values, keys from VARIANT_KEYS; () = [grid] alone

    def with_overrides(self, *, runs=None, seeds=None, episodes=None, methods=None):
        """The same sweep with the seeds (``runs`` -> 0..runs-1), episodes or methods replaced."""
        data = {}
        if runs is not None:
            data["runs"] = runs
        if seeds is not None:
            data["seeds"] = list(seeds)
        if episodes is not None:
            data["episodes"] = episodes
        if methods is not None:
            data["methods"] = list(methods)
        changes = {}
        if "runs" in data or "seeds" in data:
            changes["seeds"] = _parse_seeds(data, self.source)
        if "episodes" in data:
            changes["episodes"] = _parse_episodes(data["episodes"], self.source)
        if "methods" in data:
            changes["methods"] = _parse_methods(data["methods"], self.source)
        return dataclasses.replace(self, **changes)

    def grids(self):
        """The grid tables to expand: ``[grid]``, or ``[grid]`` updated by each variant in turn."""
        if not self.variants:
            return [dict(self.grid)]
        return [
            {**self.grid, **{k: v for k, v in variant.items() if k != "methods"}} for variant in self.variants
        ]

    def variant_methods(self):
        """Per grid table of :meth:`grids`, the methods it is run for (a variant's ``methods`` among the
        sweep's, in the sweep's order)."""
        if not self.variants:
            return [self.methods]
        return [tuple(m for m in self.methods if m in v.get("methods", self.methods)) for v in self.variants]

    @property
    def n_runs(self):
        """The runs of the sweep, counting a run that several variants share once per variant."""
        env = math.prod(len(v) for v in self.env.values())
        points = sum(
            len(methods) * math.prod(len(v) for v in grid.values())
            for grid, methods in zip(self.grids(), self.variant_methods(), strict=True)
        )
        return len(self.seeds) * env * points


def _err(source, key, message):
    return ValueError(f"{source}: {key}: {message}")


def _is_int(value):
    return isinstance(value, int) and not isinstance(value, bool)


def _parse_seeds(data, source):
    if "runs" in data and "seeds" in data:
        raise _err(source, "runs", "give either runs or seeds, not both")
    if "runs" in data:
        runs = data["runs"]
        if not _is_int(runs) or runs < 1:
            raise _err(source, "runs", f"must be a positive integer, got {runs!r}")
        return tuple(range(runs))
    if "seeds" in data:
        seeds = data["seeds"]
        if not isinstance(seeds, list) or not seeds:
            raise _err(source, "seeds", f"must be a non-empty list of integers, got {seeds!r}")
        for s in seeds:
            if not _is_int(s) or s < 0:
                raise _err(source, "seeds", f"every seed must be an integer >= 0, got {s!r}")
        if len(set(seeds)) != len(seeds):
            raise _err(source, "seeds", f"repeated seeds in {seeds!r}")
        return tuple(seeds)
    raise _err(source, "runs", "missing: give runs = N (seeds 0..N-1) or seeds = [...]")


def _parse_episodes(episodes, source):
    if episodes is None:
        return None
    if not _is_int(episodes) or episodes < 1:
        raise _err(source, "episodes", f"must be a positive integer, got {episodes!r}")
    return episodes


def _parse_methods(methods, source):
    if not isinstance(methods, list) or not methods:
        raise _err(source, "methods", f"must be a non-empty list of {', '.join(METHODS)}, got {methods!r}")
    for m in methods:
        if m not in METHODS:
            raise _err(source, "methods", f"unknown method {m!r} (choose from {', '.join(METHODS)})")
    if len(set(methods)) != len(methods):
        raise _err(source, "methods", f"repeated methods in {methods!r}")
    return tuple(methods)


def _parse_table(table, name, source, allowed=None):
    if not isinstance(table, dict):
        raise _err(source, name, f"must be a table ([{name}]), got {table!r}")
    out = {}
    for key, value in table.items():
        if allowed is not None and key not in allowed:
            raise _err(source, f"{name}.{key}", f"unknown key (known: {', '.join(allowed)})")
        if isinstance(value, dict):
            raise _err(source, f"{name}.{key}", "must be a value or a list of values, not a table")
        values = value if isinstance(value, list) else [value]
        if not values:
            raise _err(source, f"{name}.{key}", "empty list: nothing to sweep")
        keys = [json.dumps(v, sort_keys=True) for v in values]
        if len(set(keys)) != len(keys):
            raise _err(source, f"{name}.{key}", f"repeated values in {value!r}")
        out[key] = tuple(values)
    if allowed is not None:
        out = {k: out[k] for k in allowed if k in out}  # canonical order
    return out


def parse_sweep_spec(data: dict, source="<sweep>") -> SweepSpec:
    """Check the structure of a sweep file already read into a dict (values are checked by expand)."""
    unknown = [k for k in data if k not in TOP_LEVEL_KEYS]
    if unknown:
        raise _err(source, unknown[0], f"unknown key (known: {', '.join(TOP_LEVEL_KEYS)})")
    if "task" not in data:
        raise _err(source, "task", f"missing (one of {', '.join(TASKS)})")
    if data["task"] not in TASKS:
        raise _err(source, "task", f"must be one of {', '.join(TASKS)}, got {data['task']!r}")
    if "methods" not in data:
        raise _err(source, "methods", f"missing (a list of {', '.join(METHODS)})")
    description = data.get("description", "")
    if not isinstance(description, str):
        raise _err(source, "description", "must be a string")
    variants = data.get("variant", [])
    if not isinstance(variants, list) or (not variants and "variant" in data):
        raise _err(source, "variant", f"must be a non-empty list of tables ([[variant]]), got {variants!r}")
    variants = tuple(
        _parse_table(v, f"variant[{i}]", source, allowed=VARIANT_KEYS) for i, v in enumerate(variants)
    )
    methods = _parse_methods(data["methods"], source)
    for i, variant in enumerate(variants):
        for m in variant.get("methods", ()):
            if m not in methods:
                raise _err(source, f"variant[{i}].methods", f"{m!r} is not one of the sweep's methods")
        for episodes in variant.get("episodes", ()):
            if not _is_int(episodes) or episodes < 1:
                raise _err(source, f"variant[{i}].episodes", f"must be a positive integer, got {episodes!r}")
    return SweepSpec(
        task=data["task"],
        methods=methods,
        seeds=_parse_seeds(data, source),
        episodes=_parse_episodes(data.get("episodes"), source),
        grid=_parse_table(data.get("grid", {}), "grid", source, allowed=GRID_KEYS),
        env=_parse_table(data.get("env", {}), "env", source),
        source=source,
        description=description,
        variants=variants,
    )


def read_sweep_spec(path) -> SweepSpec:
    """Read and structurally check a sweep TOML file."""
    path = Path(path)
    try:
        with open(path, "rb") as f:
            data = tomllib.load(f)
    except FileNotFoundError:
        raise ValueError(f"{path}: no such sweep file") from None
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{path.name}: not valid TOML ({exc})") from None
    except UnicodeDecodeError as exc:
        raise ValueError(f"{path}: not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    except OSError as exc:
        raise ValueError(f"{path}: cannot read ({exc.strerror})") from None
    return parse_sweep_spec(data, source=path.name)


def _points(table):
    keys = list(table)
    for combo in itertools.product(*(table[k] for k in keys)):
        yield dict(zip(keys, combo, strict=True))


def _config_key(message, grid_point, env_point, variant=None):
    """The sweep-file key a ``resolve_config`` error is about (its message starts with the parameter);
    ``variant``: ``(index, table)`` of the ``[[variant]]`` the grid point comes from."""
    match = re.match(r"\s*(\w+)", message)
    word = match.group(1) if match else ""
    if variant is not None and word in variant[1]:
        return f"variant[{variant[0]}].{word}"
    if word in grid_point:
        return f"grid.{word}"
    if word in env_point:
        return f"env.{word}"
    return {"task": "task", "method": "methods", "episodes": "episodes", "seed": "seeds"}.get(word)


def _env_key(message, env_point):
    named = [k for k in env_point if re.search(rf"\b{re.escape(k)}\b", message)]
    return f"env.{named[0]}" if len(named) == 1 else "env"


def check_env(task, env_point, source="<sweep>"):
    """Build the task's environment with ``env_point`` once, so a bad option fails before any run."""
    import gymnasium as gym

    from ferl.experiments.train import ENV_IDS

    try:
        env = gym.make(ENV_IDS[task], **env_point)
    except Exception as exc:  # the environments raise TypeError/ValueError, a loader may raise more
        message = str(exc).split(" was raised from the environment creator")[0]
        raise _err(source, _env_key(message, env_point), message) from None
    env.close()


def expand_spec(spec: SweepSpec, *, check_envs=True) -> list[RunConfig]:
    """Every run of the sweep as a resolved :class:`RunConfig`; ``ValueError`` naming the first bad key."""
    if spec.n_runs > MAX_RUNS:
        raise _err(spec.source, "grid", f"{spec.n_runs:,} runs, more than the limit of {MAX_RUNS:,}")
    env_points = list(_points(spec.env))
    if check_envs:
        for env_point in env_points:
            check_env(spec.task, env_point, spec.source)
    variants = list(enumerate(spec.variants)) if spec.variants else [None]
    configs, seen = [], set()
    for method in spec.methods:
        for env_point in env_points:
            for variant, grid, methods in zip(variants, spec.grids(), spec.variant_methods(), strict=True):
                if method not in methods:
                    continue
                for grid_point in _points(grid):
                    episodes = grid_point.pop("episodes", spec.episodes)
                    for seed in spec.seeds:
                        try:
                            config = resolve_config(
                                spec.task,
                                method,
                                episodes=episodes,
                                seed=seed,
                                env_kwargs=env_point,
                                **grid_point,
                            )
                        except (ValueError, TypeError) as exc:
                            key = _config_key(str(exc), grid_point, env_point, variant)
                            if key is None:
                                point = {**grid_point, **env_point}
                                where = ", ".join(f"{k}={v!r}" for k, v in point.items())
                                key = f"{method}, seed {seed}" + (f", {where}" if where else "")
                            raise _err(spec.source, key, str(exc)) from None
                        rid = run_id(config)
                        if rid not in seen:  # two grid points (or variants) may resolve to the same run
                            seen.add(rid)
                            configs.append(config)
    return configs


def load_sweep_spec(path) -> list[RunConfig]:
    """Read a sweep TOML file and return every run it describes, all validated."""
    return expand_spec(read_sweep_spec(path))


def parse_only(items) -> dict[str, tuple]:
    """``{key: values}`` from ``KEY=V1,V2`` strings (``ferl sweep --only``): each value as TOML reads it
    (``100`` an integer, ``0.5`` a float, ``true`` a bool), else as a string (``float32``)."""
    only = {}
    for item in items:
        key, sep, text = item.partition("=")
        key = key.strip()
        values = [v.strip() for v in text.split(",") if v.strip()]
        if not sep or not key or not values:
            raise ValueError(f"--only {item!r}: expected KEY=VALUE[,VALUE...], e.g. hidden=100,200")
        parsed = []
        for v in values:
            try:
                parsed.append(tomllib.loads(f"v = {v}")["v"])
            except tomllib.TOMLDecodeError:
                parsed.append(v)
        only[key] = (*only.get(key, ()), *parsed)
    return only


def _same_value(recorded, wanted):
    """Whether a recorded config value is ``wanted``: numbers by value (100 == 100.0), the rest exactly."""
    numbers = (int, float)
    if isinstance(recorded, numbers) and isinstance(wanted, numbers):
        return not isinstance(recorded, bool) and not isinstance(wanted, bool) and recorded == wanted
    return recorded == wanted


def _value_order(v):
    return (0, v, "") if isinstance(v, int | float) and not isinstance(v, bool) else (1, 0, str(v))


def select_runs(configs: list[RunConfig], only: dict[str, tuple], source="<sweep>") -> list[RunConfig]:
    """The runs of ``configs`` whose recorded value of every key of ``only`` is one of its values, in order.

    A key is a field of the run's configuration (``hidden``, ``tau0``, ``scale`` as recorded in run.json, a
    number for every Z rule, ...) or an option of its environment (``n_goals``; at its default when not
    recorded). The ids of the runs kept are those of the whole sweep, so a selection run first and the
    whole sweep later share their finished runs. An unknown key, or a value that no run has, is a
    ``ValueError`` naming it.
    """
    fields = {f.name for f in dataclasses.fields(RunConfig)} - {"env_kwargs"}
    defaults = {task: env_defaults(task) for task in {c.task for c in configs}}

    def value(config, key):
        if key in fields:
            return getattr(config, key)
        return config.env_kwargs.get(key, defaults[config.task].get(key))

    known = sorted(fields | {k for d in defaults.values() for k in d})
    for key, wanted in only.items():
        if key not in known:
            raise _err(source, f"--only {key}", f"unknown key (known: {', '.join(known)})")
        present = [value(c, key) for c in configs]
        for w in wanted:
            if not any(_same_value(v, w) for v in present):
                distinct = {repr(v): v for v in present}.values()
                have = ", ".join(str(v) for v in sorted(distinct, key=_value_order))
                raise _err(
                    source, f"--only {key}", f"no run of the sweep has {key} = {w!r} (its values: {have})"
                )
    return [c for c in configs if all(any(_same_value(value(c, k), w) for w in ws) for k, ws in only.items())]


def run_id(config: RunConfig) -> str:
    """Short sha256 of the sorted JSON of the run's full resolved configuration."""
    blob = json.dumps(config.to_dict(), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(blob.encode()).hexdigest()[:RUN_ID_LENGTH]


def run_name(config: RunConfig) -> str:
    """The run's directory name: ``<task>-<method>-<run_id>``."""
    return f"{config.task}-{config.method}-{run_id(config)}"


def preset_names() -> list[str]:
    """Names of the shipped presets (``ferl/presets/<name>.toml``)."""
    folder = resources.files("ferl") / "presets"
    return sorted(p.name[: -len(".toml")] for p in folder.iterdir() if p.name.endswith(".toml"))


def preset_path(name) -> Path:
    """Path of a shipped preset sweep file, e.g. ``preset_path("gridworld-quick")``."""
    path = resources.files("ferl") / "presets" / f"{name}.toml"
    if not path.is_file():
        raise ValueError(f"no preset named {name!r} (available: {', '.join(preset_names())})")
    return Path(str(path))
