"""The table of tasks: each task by name, with everything that belongs to it in one entry.

A task is a Gymnasium environment (its id, entry point and step cap), its Table 1 settings (gamma, the
default number of episodes, the temperature discount rate tauk of eq. 14, per method where the paper gives
one per method), the environment options that ``ferl train TASK`` offers and a run always records, the
records its compiled loop adds to the common ones, and how reports show it. Its parts are named by module,
as Gymnasium's registry names an environment's entry point, so this table sits at the bottom of ferl's
layers and imports nothing of ferl; the layer that needs a part loads it (:func:`load`):

- ``entry_point``: the environment class (``ferl.envs``);
- ``observation_size``: N_s, an int or a function of the environment options (``ferl.envs``);
- ``loop``: the module of the task's compiled learning loop (``ferl.engine.loops``);
- ``evaluation``: the module of the task's success criterion and study setting (``ferl.evaluation``;
  ``ferl.evaluation.generic`` lists what such a module provides).

=========  ============================  =========  =====  ========  =====================================
task       environment                   step cap   gamma  episodes  tauk
=========  ============================  =========  =====  ========  =====================================
gridworld  ``ferl/DigitFloor-v0``        1000       0.96   10 000    0.01
robot      ``ferl/VisualNavigation-v0``  2000       0.98   2 000     0.002; 0.01 for the scaled methods
=========  ============================  =========  =====  ========  =====================================

A new task is its environment module, its compiled loop module, its evaluation module (or the generic
one) and one entry here, or one call of :func:`register` (ARCHITECTURE.md has the recipe).
"""

from __future__ import annotations

import dataclasses
import inspect
from dataclasses import dataclass
from importlib import import_module
from pathlib import Path


def load(ref: str):
    """The object that ``ref`` (``"package.module:name"``, or a module path alone) names."""
    module, _, name = ref.partition(":")
    loaded = import_module(module)
    return getattr(loaded, name) if name else loaded


@dataclass(frozen=True)
class TaskOption:
    """One environment option of a task as ``ferl train TASK`` offers it, ``--FLAG VALUE``.

    ``default`` is what the command passes when the option is not given (``None``: nothing is passed, the
    environment's own default holds); ``choices`` are the values allowed (empty: any of ``type``).
    """

    flag: str  # the option's long name without dashes, e.g. "goals"
    env_kwarg: str  # the keyword of gym.make it sets
    help: str
    type: type = int
    default: object = None
    choices: tuple = ()
    short: str = ""  # a one-letter alias, e.g. "g"
    show_default: str | None = None  # the default in words, where ``default`` does not say it


@dataclass(frozen=True)
class Task:
    """One task: its environment, its settings, its parts by module and how reports show it."""

    name: str
    env_id: str
    entry_point: str  # "module:Class" of the environment, as gym.register takes it
    max_steps: int  # the step cap (gym's TimeLimit, max_episode_steps)
    gamma: float  # Table 1's discount factor
    default_episodes: int
    observation_size: str  # "module:name" of N_s: an int, or a function of the environment options
    loop: str = ""  # the module of the task's compiled loop (ferl.engine.loops); "": none, the Python loop
    evaluation: str = "ferl.evaluation.generic"  # the module of the task's evaluation
    tauk: float = 0.01  # Table 1's tauk of eq. 14
    method_tauk: tuple[tuple[str, float], ...] = ()  # (method, tauk) of the methods that have their own
    env_options: str = ""  # "module:name" whose keywords or fields are the environment's options
    #: Environment options that a run always records, default or not: they name the task's variant.
    always_recorded: tuple[str, ...] = ()
    #: Per-episode records of the compiled loop beyond episode, reward, steps and tau (int64 codes, counts).
    record_keys: tuple[str, ...] = ()
    #: Records of :attr:`record_keys` that are codes of names: ``(record, "module:NAMES")`` pairs.
    named_record_refs: tuple[tuple[str, str], ...] = ()
    #: The environment options of ``ferl train TASK``.
    cli_options: tuple[TaskOption, ...] = ()
    # --- how the CLI and reports show the task --------------------------------------------------------
    title: str = ""  # the task in words
    summary: str = ""  # the sentence of ``ferl train TASK --help``
    setting_headers: tuple[str, ...] = ("τ0", "τk")  # table headers of the entries of the study setting
    #: The per-episode column of the reports' learning curves, its axis label and whether on a log axis.
    curve_column: str = "reward"
    curve_label: str = "average reward"
    curve_log_scale: bool = False
    #: Whether a run's reward per episode reaches 1 when it has learned, so that "episodes to average
    #: reward 0.95" measures learning speed (the digit floor's goal reward; the robot's reward is not so).
    reward_reaches_one: bool = False
    #: The report's sections that compare the task's runs with the paper: ``"module:function"`` of
    #: ``ferl.analysis``, each ``f(runs, figure_dir) -> section``, in the report's order; and their figures.
    paper_sections: tuple[str, ...] = ()
    paper_figures: str = ""

    @property
    def env_class(self) -> type:
        """The environment class."""
        return load(self.entry_point)

    @property
    def evaluation_module(self):
        """The module of the task's evaluation (``ferl.evaluation.generic`` lists its functions)."""
        return load(self.evaluation)

    def env_defaults(self) -> dict:
        """The options of the environment (keyword arguments of ``gym.make``) and their defaults: the fields
        of :attr:`env_options` if it names a dataclass, else the keywords of its (or the environment's)
        constructor."""
        source = load(self.env_options or self.entry_point)
        if dataclasses.is_dataclass(source):
            return {f.name: f.default for f in dataclasses.fields(source)}
        params = inspect.signature(source.__init__).parameters
        return {
            k: p.default
            for k, p in params.items()
            if k not in ("self", "render_mode") and p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD)
        }

    def n_inputs(self, env_kwargs) -> int:
        """N_s, the length of an observation of the environment with options ``env_kwargs``."""
        size = load(self.observation_size)
        return int(size(**dict(env_kwargs)) if callable(size) else size)

    @property
    def named_records(self) -> dict[str, tuple[str, ...]]:
        """Per-episode records of :attr:`record_keys` that are codes of names: ``{record: names by code}``
        (``episodes.parquet`` stores them as names, ``ferl.experiments.results``)."""
        return {record: tuple(load(ref)) for record, ref in self.named_record_refs}

    def default_tauk(self, method: str) -> float:
        """Table 1's temperature discount rate tauk (eq. 14) for ``method`` on this task."""
        return float(dict(self.method_tauk).get(method, self.tauk))

    def setting(self, config: dict) -> tuple:
        """The setting of the task that a study of it varies, from a run's recorded ``config``."""
        return self.evaluation_module.setting(config)

    def setting_label(self, value: tuple) -> str:
        """:meth:`setting` ``value`` in words, for figure titles."""
        return self.evaluation_module.setting_label(value)

    def setting_order(self, value: tuple) -> tuple:
        """Sort key of :meth:`setting` values: the paper's order."""
        return self.evaluation_module.setting_order(value)


_SCALED_METHODS_TAUK = (("scaled-ferl", 0.01), ("scaled-eerl", 0.01))

_TABLE = (
    Task(
        "gridworld", "ferl/DigitFloor-v0", "ferl.envs.digit_floor:DigitFloorEnv", max_steps=1000, gamma=0.96,
        default_episodes=10_000, observation_size="ferl.envs.digit_floor:N_PIXELS",
        loop="ferl.engine.loops.digit_floor", evaluation="ferl.evaluation.digit_floor", tauk=0.01,
        cli_options=(
            TaskOption("images-per-state", "images_per_state", "Images per digit, as in the paper.",
                       default=20),
            TaskOption("mnist", "mnist_path", "MNIST IDX directory/file or mnist.npz.", type=Path,
                       show_default="$FERL_MNIST, else the first 1000 MNIST training images shipped "
                                    "with ferl"),
        ),
        title="digit floor",
        summary="The digit floor gridworld (section 2.4) with the Table 1 settings of METHOD.",
        reward_reaches_one=True,
        paper_sections=("ferl.analysis.figure4:figure4_section", "ferl.analysis.figure4:success_section",
                        "ferl.analysis.figure5:figure5_section", "ferl.analysis.figure6:figure6_section"),
        paper_figures="Figures 4-6",
    ),
    Task(
        "robot", "ferl/VisualNavigation-v0", "ferl.envs.visual_navigation:VisualNavigationEnv",
        max_steps=2000, gamma=0.98, default_episodes=2_000,
        observation_size="ferl.envs.visual_navigation:observation_size",
        loop="ferl.engine.loops.visual_navigation", evaluation="ferl.evaluation.visual_navigation",
        tauk=0.002, method_tauk=_SCALED_METHODS_TAUK, env_options="ferl.envs.robot_world:RobotWorldConfig",
        always_recorded=("n_goals",), record_keys=("goal", "collisions", "start_area"),
        named_record_refs=(("goal", "ferl.envs.robot_world:CORNERS"),
                           ("start_area", "ferl.envs.robot_world:START_AREAS")),
        cli_options=(
            TaskOption("goals", "n_goals", "Number of goal corners G (1-4).", default=1, choices=(1, 2, 3, 4),
                       short="g"),
            TaskOption("collision-rule", "collision_rule", "Slide along walls and blocks, or stay in place.",
                       type=str, default="slide", choices=("slide", "stay")),
        ),
        title="robot navigation",
        summary="The robot visual navigation task (section 2.5) with G goals and the paper's settings of "
                "METHOD.",
        setting_headers=("goals",), curve_column="steps", curve_label="steps to goal", curve_log_scale=True,
        paper_sections=("ferl.analysis.figure7:figure7_section", "ferl.analysis.figure8:figure8_section",
                        "ferl.analysis.figure9:figure9_section"),
        paper_figures="Figures 7-9",
    ),
)  # fmt: skip

TASKS: dict[str, Task] = {t.name: t for t in _TABLE}


def register(spec: Task) -> Task:
    """Add ``spec`` to the table (a task of one's own: ARCHITECTURE.md) and its environment to Gymnasium's
    registry; ``ValueError`` if the name is taken by another task."""
    if TASKS.get(spec.name, spec) != spec:
        raise ValueError(f"a task named {spec.name!r} is in the table already")
    TASKS[spec.name] = spec
    register_env(spec)
    return spec


def register_env(spec: Task) -> None:
    """Register the environment of ``spec`` with Gymnasium under its id and step cap (idempotent)."""
    import gymnasium as gym

    if spec.env_id not in gym.registry:
        gym.register(id=spec.env_id, entry_point=spec.entry_point, max_episode_steps=spec.max_steps)


def task(name: str) -> Task:
    """The task called ``name``; ``ValueError`` naming the choices otherwise."""
    try:
        return TASKS[name]
    except (KeyError, TypeError):
        raise ValueError(f"task must be one of {', '.join(TASKS)}, got {name!r}") from None


def task_of_env(env) -> Task | None:
    """The task whose environment ``env`` is (exactly that class, not a subclass, nor a wrapper), or
    ``None``."""
    for t in TASKS.values():
        if type(env) is t.env_class:
            return t
    return None
