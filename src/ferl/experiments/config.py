"""Run configurations: the paper's Table 1 settings per task and method, every one overridable.

``resolve_config(task, method, **overrides)`` returns a :class:`RunConfig` with every value filled in and
checked, so a run's ``run.json`` records exactly what ran. Values left ``None`` take the paper's settings:

==========  ==============  =========  =========
setting     scaled FERL     FERL       NNRL
==========  ==============  =========  =========
alpha       0.01 * Z        0.001      0.001
gamma       0.96 (grid), 0.98 (robot)
lambda      0.8
K           20 hidden nodes
Z           sqrt(N_s)       1          (none)
tau0        0.5 (robot: 0.5 for all; grid default schedule 0.5)
tauk        0.01 (robot: 0.01 scaled FERL, 0.002 FERL and NNRL; grid default 0.01)
==========  ==============  =========  =========

The methods beyond the paper's three take their defaults from ``ferl.methods``, the table of methods; the
settings of each task (gamma, episodes, tauk, its environment options) come from ``ferl.tasks``.
"""

from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass, field

import numpy as np

from ferl import methods as methods_
from ferl import tasks as tasks_
from ferl.agents.traces import TRACE_TYPES
from ferl.approximators.base import PAPER_WEIGHT_INIT_STD
from ferl.approximators.rbm import DEFAULT_SCALE_ALPHA, resolve_scale
from ferl.checks import number

TASKS = tuple(tasks_.TASKS)
METHODS = tuple(methods_.METHODS)
DTYPES = ("float64", "float32")

#: Table 1 and section 3 of the paper; those of a task are its own (``ferl.tasks``), here by task name.
GAMMA = {name: t.gamma for name, t in tasks_.TASKS.items()}
LAMBDA = 0.8
HIDDEN = 20
DEFAULT_TAU0 = 0.5
DEFAULT_EPISODES = {name: t.default_episodes for name, t in tasks_.TASKS.items()}
#: The most episodes one run may have: far beyond any study (the paper's longest is below 10^5), and
#: small enough that episode numbers and step totals stay exact in int64 and float64.
MAX_EPISODES = 10**9
#: Environment options that a run always records, default or not: they name the task's variant.
ALWAYS_RECORDED = {name: t.always_recorded for name, t in tasks_.TASKS.items()}
#: Fields added to :class:`RunConfig` after runs were already stored under ids (``sweep_spec.run_id``, the
#: hash of ``to_dict()``), with their defaults: ``to_dict`` leaves a field out while it is at its default,
#: so every run of an older version keeps its id and directory, and its ``run.json`` still loads
#: (``RunConfig(**config)`` fills the default in).
RECORDED_UNLESS_DEFAULT = {
    "weight_init_std": PAPER_WEIGHT_INIT_STD,
    "traces": "accumulating",
    "scale_alpha": 0.0,
}


@dataclass(frozen=True)
class RunConfig:
    """One learning run, fully resolved. Build it with :func:`resolve_config`."""

    task: str
    method: str
    episodes: int
    seed: int
    tau0: float
    tauk: float
    alpha: float
    gamma: float
    lam: float
    hidden: int
    scale: float | None  # Z; None for NNRL
    dtype: str = "float64"
    bias_init_std: float = 0.0
    env_kwargs: dict = field(default_factory=dict)
    weight_init_std: float = PAPER_WEIGHT_INIT_STD  # std of the initial W (section 3: variance 0.001)
    traces: str = "accumulating"  # eligibility trace type (ferl.agents.traces)
    scale_alpha: float = 0.0  # step size of a learned Z (ferl.approximators.rbm), 0: Z fixed at ``scale``

    def to_dict(self):
        """The recorded form (``run.json``, the run id): every field, those of
        :data:`RECORDED_UNLESS_DEFAULT` only when not at their default."""
        out = dataclasses.asdict(self)
        for name, default in RECORDED_UNLESS_DEFAULT.items():
            if out[name] == default:
                del out[name]
        return out


def env_defaults(task) -> dict:
    """The options of ``task``'s environment (keyword arguments of ``gym.make``) and their defaults
    (``ferl.tasks.Task.env_defaults``)."""
    return tasks_.task(task).env_defaults()


def normalize_env_kwargs(task, env_kwargs) -> dict:
    """The one recorded form of a run's environment options, so that the same run has the same id
    however it was asked for (``ferl train``, a sweep, the API): options at their default are left out,
    except those the task always records (``Task.always_recorded``: the robot's ``n_goals``)."""
    spec = tasks_.task(task)
    defaults = spec.env_defaults()
    out = {}
    for key, value in sorted(dict(env_kwargs).items()):
        if key in defaults and key not in spec.always_recorded and _same(value, defaults[key]):
            continue
        out[key] = value
    for key in spec.always_recorded:
        out.setdefault(key, defaults[key])
    return out


def _same(value, default):
    if isinstance(value, bool) != isinstance(default, bool):
        return False
    try:
        return bool(value == default)
    except Exception:  # arrays or odd types: keep the option
        return False


def n_inputs_for(task, env_kwargs):
    """N_s: 784 for the digit floor, 738 * (5 + G) + 3 for the robot task with G goals
    (``ferl.tasks.Task.n_inputs``)."""
    return tasks_.task(task).n_inputs(env_kwargs)


#: The settings of :func:`resolve_config` and their defaults (``None``: the paper's, module docstring).
SETTINGS = {
    "episodes": None,
    "seed": 0,
    "tau0": None,
    "tauk": None,
    "alpha": None,
    "gamma": None,
    "lam": None,
    "hidden": None,
    "scale": None,
    "dtype": "float64",
    "bias_init_std": 0.0,
    "env_kwargs": None,
    "weight_init_std": PAPER_WEIGHT_INIT_STD,
    "traces": "accumulating",
    "scale_alpha": None,
}


def resolve_config(task: str, method: str, **settings: object) -> RunConfig:
    """Fill in the paper's settings for ``task`` and ``method`` and validate every value.

    ``settings`` are those of :data:`SETTINGS` (the fields of :class:`RunConfig` but ``task`` and
    ``method``); one left out, or ``None``, takes the paper's value. ``scale`` is a positive number or a
    rule of ``ferl.approximators.rbm.SCALE_RULES``; the rules are resolved here into the number recorded:
    ``"learnable"`` records Z's starting value sqrt(N_s) and ``scale_alpha``, its step size (default 0.01;
    ``scale_alpha > 0`` with a number learns Z from there).

    Raises ``ValueError`` naming the first bad parameter (``TypeError`` for a setting that does not exist).
    """
    unknown = sorted(set(settings) - set(SETTINGS))
    if unknown:
        raise TypeError(f"resolve_config() got unknown setting(s) {unknown}; known: {', '.join(SETTINGS)}")
    given = {**SETTINGS, **settings}
    episodes, seed, tau0, tauk, alpha, gamma, lam, hidden, scale = (
        given[k] for k in ("episodes", "seed", "tau0", "tauk", "alpha", "gamma", "lam", "hidden", "scale")
    )
    dtype, bias_init_std, env_kwargs, weight_init_std, traces, scale_alpha = (
        given[k] for k in ("dtype", "bias_init_std", "env_kwargs", "weight_init_std", "traces", "scale_alpha")
    )
    task_spec = tasks_.task(task)
    spec = methods_.method(method)
    if dtype not in DTYPES:
        raise ValueError(f"dtype must be one of {', '.join(DTYPES)}, got {dtype!r}")
    if traces not in TRACE_TYPES:
        raise ValueError(f"traces must be one of {', '.join(TRACE_TYPES)}, got {traces!r}")
    env_kwargs = normalize_env_kwargs(task, env_kwargs or {})
    episodes = task_spec.default_episodes if episodes is None else episodes
    episodes = number("episodes", episodes, low=1, high=MAX_EPISODES, integer=True)
    seed = number("seed", seed, low=0, high=2**63 - 1, integer=True)
    if tau0 is None:
        tau0 = DEFAULT_TAU0
    if tauk is None:
        tauk = task_spec.default_tauk(method)
    tau0 = number("tau0", tau0, low=0.0, low_open=True)
    tauk = number("tauk", tauk, low=0.0)
    gamma = number("gamma", task_spec.gamma if gamma is None else gamma, low=0.0, high=1.0)
    lam = number("lam", LAMBDA if lam is None else lam, low=0.0, high=1.0)
    hidden = number("hidden", HIDDEN if hidden is None else hidden, low=1, integer=True)
    bias_init_std = number("bias_init_std", bias_init_std, low=0.0)
    weight_init_std = number("weight_init_std", weight_init_std, low=0.0)
    n_inputs = task_spec.n_inputs(env_kwargs)
    _check_memory(n_inputs, hidden, dtype)
    if not spec.has_scale:
        for name, value in (("scale", scale), ("bias_init_std", bias_init_std), ("scale_alpha", scale_alpha)):
            if value:
                raise ValueError(f"{name} applies to the RBM methods only, not to {method} (a network)")
        scale, scale_alpha = None, 0.0
    else:
        scale, learnable = resolve_scale(spec.default_scale if scale is None else scale, n_inputs, hidden)
        if scale_alpha is None:
            scale_alpha = DEFAULT_SCALE_ALPHA if learnable else 0.0
        scale_alpha = number("scale_alpha", scale_alpha, low=0.0)
        if learnable and scale_alpha == 0.0:
            raise ValueError("scale_alpha must be > 0 for scale='learnable' (it is Z's step size)")
        scale = number("scale", scale, low=0.0, low_open=True)
        if scale_alpha > 0.0 and scale < 1.0:
            raise ValueError(f"a learned Z starts at 1 or above, got scale={scale!r}")
    if alpha is None:
        alpha = spec.default_alpha(scale)
    alpha = number("alpha", alpha, low=0.0, low_open=True)
    return RunConfig(
        task=task,
        method=method,
        episodes=episodes,
        seed=seed,
        tau0=tau0,
        tauk=tauk,
        alpha=alpha,
        gamma=gamma,
        lam=lam,
        hidden=hidden,
        scale=scale,
        dtype=dtype,
        bias_init_std=bias_init_std,
        env_kwargs=env_kwargs,
        weight_init_std=weight_init_std,
        traces=traces,
        scale_alpha=scale_alpha,
    )


def learner_bytes(n_inputs, hidden, dtype) -> int:
    """About the memory of a learner: the input layer (weights and their lazy traces, N_s x 2(K+1)) and
    the scratch and dense traces beside it, in ``dtype``."""
    return int(n_inputs) * 2 * (int(hidden) + 2) * np.dtype(dtype).itemsize + 64 * int(hidden)


def _physical_memory():
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):  # not available on this system
        return None


def _check_memory(n_inputs, hidden, dtype):
    need, have = learner_bytes(n_inputs, hidden, dtype), _physical_memory()
    if have is not None and need > have:
        raise ValueError(
            f"hidden must fit in memory: {hidden} hidden nodes need about {need / 2**30:,.1f} GiB for the "
            f"weights and traces ({n_inputs} inputs, {dtype}), more than this machine's "
            f"{have / 2**30:,.1f} GiB"
        )


def derive_seeds(seed):
    """Independent seeds for the environment, the weight initialisation and the policy, from one run seed."""
    env_seed, init_seed, policy_seed = np.random.SeedSequence(seed).generate_state(3)
    return int(env_seed), int(init_seed), int(policy_seed)
