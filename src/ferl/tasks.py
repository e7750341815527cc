"""The table of tasks: each task of the paper by name, with everything that belongs to it in one place.

A task is a Gymnasium environment (its id, entry point and step cap), the size of its observations, its
Table 1 settings (gamma, the default number of episodes, the default temperature discount rate tauk of
eq. 14), the environment options a run always records, the records its compiled loop adds to the common
ones, that compiled loop (driven by ``ferl.engine.runner``), and how a finished run is evaluated for its
summary (``run.json``), how a learned policy is evaluated afterwards (``ferl evaluate``), and how reports
name the task and the setting a study varies in it (the schedule of eq. 14 on the digit floor, the number of
goals on the robot task). ``ferl.experiments`` and ``ferl.analysis`` ask the task instead of branching on its
name.

=========  ==========================  =========  =====  ========  ===========================
task       environment                 step cap   gamma  episodes  tauk
=========  ==========================  =========  =====  ========  ===========================
gridworld  ``ferl/DigitFloor-v0``      1000       0.96   10 000    0.01
robot      ``ferl/VisualNavigation-v0``  2000     0.98   2 000     per method (``Method.robot_tauk``)
=========  ==========================  =========  =====  ========  ===========================

This module imports nothing of ferl at import time (``ferl.envs`` reads it to register the environments);
the environments, the engine and the evaluations are imported when first asked for.
"""

from __future__ import annotations

import dataclasses
import inspect
from dataclasses import dataclass
from typing import NamedTuple


class Evaluation(NamedTuple):
    """What :meth:`Task.evaluate` adds to a run: its summary's entries and, for the robot, the greedy
    paths of Figure 8 (``trajectories.parquet``; ``None`` when the task has none)."""

    summary: dict
    trajectories: dict | None = None


@dataclass(frozen=True)
class Task:
    """One task: its environment, its settings and its evaluation. Build none; use :func:`task`."""

    name: str
    env_id: str
    entry_point: str  # "module:class" of the environment, as gym.register takes it
    max_steps: int  # the step cap (gym's TimeLimit, max_episode_steps)
    gamma: float  # Table 1's discount factor
    default_episodes: int
    #: Environment options that a run always records, default or not: they name the task's variant.
    always_recorded: tuple[str, ...] = ()
    #: Per-episode records of the compiled loop beyond episode, reward, steps and tau (int64 codes, counts).
    record_keys: tuple[str, ...] = ()
    chunk: str = ""  # the name in ferl.engine.runner of the driver of the task's compiled loop
    tauk: float | None = None  # Table 1's tauk of eq. 14 for every method; None: per method
    # --- how reports show the task -----------------------------------------------------------------
    title: str = ""  # the task in words
    setting_headers: tuple[str, ...] = ()  # table headers of the entries of :meth:`setting`
    #: The per-episode column of the reports' learning curves, its axis label and whether on a log axis.
    curve_column: str = "reward"
    curve_label: str = "average reward"
    curve_log_scale: bool = False
    #: Whether a run's reward per episode reaches 1 when it has learned, so that "episodes to average
    #: reward 0.95" measures learning speed (the digit floor's goal reward; the robot's reward is not so).
    reward_reaches_one: bool = False

    @property
    def env_class(self) -> type:
        """The environment class (imported when first asked for)."""
        from importlib import import_module

        module, _, name = self.entry_point.partition(":")
        return getattr(import_module(module), name)

    def chunk_function(self):
        """``run_chunk(agent, env, first_episode, n, reset_first, max_steps) -> (done, records)``: one chunk
        of episodes in the task's compiled loop (``ferl.engine.runner``)."""
        from ferl.engine import runner

        return getattr(runner, self.chunk)

    def env_defaults(self) -> dict:
        """The options of the environment (keyword arguments of ``gym.make``) and their defaults."""
        raise NotImplementedError

    def n_inputs(self, env_kwargs) -> int:
        """N_s, the length of an observation of the environment with options ``env_kwargs``."""
        raise NotImplementedError

    @property
    def named_records(self) -> dict[str, tuple[str, ...]]:
        """Per-episode records of :attr:`record_keys` that are codes of names: ``{record: names by code}``
        (``episodes.parquet`` stores them as names, ``ferl.experiments.results``)."""
        return {}

    def default_tauk(self, method: str) -> float:
        """Table 1's temperature discount rate tauk (eq. 14) for ``method`` on this task."""
        if self.tauk is None:
            raise NotImplementedError
        return self.tauk

    def evaluate(self, approximator, env, agent, records, diverged: bool) -> Evaluation:
        """The summary entries of a run that learned ``approximator`` in ``env`` (its episodes ``records``,
        as ``episodes.parquet`` holds them); ``diverged``: the run stopped at a NaN or infinite Q."""
        raise NotImplementedError

    def evaluate_policy(self, approximator, env, tau: float, episodes: int, seed):
        """``ferl.analysis.evaluate.RunEvaluation`` of a learned policy at temperature ``tau`` (0: greedy):
        ``episodes`` played episodes and the task's success criterion."""
        raise NotImplementedError

    def evaluation_rows(self, evaluation) -> list[tuple[str, str]]:
        """The task's own lines of ``ferl evaluate``'s table for ``evaluation`` (a ``RunEvaluation``)."""
        raise NotImplementedError

    def setting(self, config: dict) -> tuple:
        """The setting of the task that a study of it varies, from a run's recorded ``config``."""
        raise NotImplementedError

    def setting_label(self, value: tuple) -> str:
        """:meth:`setting` ``value`` in words, for figure titles."""
        raise NotImplementedError

    def setting_order(self, value: tuple) -> tuple:
        """Sort key of :meth:`setting` values: the paper's order."""
        return value


@dataclass(frozen=True)
class DigitFloorTask(Task):
    """The digit floor of section 3.1 (``ferl.envs.digit_floor``)."""

    def env_defaults(self) -> dict:
        params = inspect.signature(self.env_class.__init__).parameters
        return {k: p.default for k, p in params.items() if k not in ("self", "render_mode")}

    def n_inputs(self, env_kwargs) -> int:
        return 784

    def evaluate(self, approximator, env, agent, records, diverged: bool) -> Evaluation:
        """``success`` (greedy optimal for every image) and ``greedy_optimal_fraction``
        (``ferl.analysis.digit_floor.evaluate_greedy``); ``False`` and 0 for a diverged run."""
        if diverged:
            return Evaluation({"success": False, "greedy_optimal_fraction": 0.0})
        from ferl.analysis.digit_floor import evaluate_greedy

        evaluation = evaluate_greedy(approximator, env)
        return Evaluation(
            {"success": evaluation.success, "greedy_optimal_fraction": evaluation.optimal_fraction}
        )

    def evaluate_policy(self, approximator, env, tau: float, episodes: int, seed):
        """Section 3.1's criterion (``evaluate_greedy`` on the run's image sets: ``env`` is reset with its
        seed) and ``episodes`` played from the environment's own random stream."""
        from ferl.analysis.digit_floor import evaluate_greedy
        from ferl.analysis.evaluate import RunEvaluation, play

        criterion = evaluate_greedy(approximator, env)
        played = play(approximator, env, episodes, tau=tau, seed=seed)
        return RunEvaluation(self.name, tau, played, criterion.success, criterion.optimal_fraction)

    def evaluation_rows(self, evaluation) -> list[tuple[str, str]]:
        return [
            ("success (greedy optimal for all 160 images)", str(evaluation.success)),
            ("greedy optimal fraction", f"{evaluation.greedy_optimal_fraction:.3f}"),
        ]

    def setting(self, config: dict) -> tuple:
        """The temperature schedule of eq. 14, ``(tau0, tauk)``."""
        return (float(config["tau0"]), float(config["tauk"]))

    def setting_label(self, value: tuple) -> str:
        return f"τ0 = {value[0]:g}, τk = {value[1]:g}"

    def setting_order(self, value: tuple) -> tuple:
        """The paper's order (Figure 4, Table 2): tau0 ascending, then tauk descending."""
        return (value[0], -value[1])


@dataclass(frozen=True)
class RobotTask(Task):
    """The visual navigation of section 3.2 (``ferl.envs.visual_navigation``)."""

    def env_defaults(self) -> dict:
        from ferl.envs.robot_world import RobotWorldConfig

        return {f.name: f.default for f in dataclasses.fields(RobotWorldConfig)}

    @property
    def named_records(self) -> dict[str, tuple[str, ...]]:
        """The goal corner and the start area of each episode (``ferl.envs.robot_world``)."""
        from ferl.envs.robot_world import CORNERS, START_AREAS

        return {"goal": tuple(CORNERS), "start_area": tuple(START_AREAS)}

    def n_inputs(self, env_kwargs) -> int:
        """738 * (5 + G) + 3 with G goals (``n_goals``, default 4)."""
        return 738 * (5 + int(env_kwargs.get("n_goals", 4))) + 3

    def default_tauk(self, method: str) -> float:
        """The method's own (``ferl.methods.Method.robot_tauk``): 0.01 scaled FERL, 0.002 FERL and NNRL."""
        from ferl.methods import method as method_

        return method_(method).robot_tauk

    def evaluate(self, approximator, env, agent, records, diverged: bool) -> Evaluation:
        """``failed_pairs`` of the learning episodes (``ferl.analysis.robot_outcome``; ``["diverged"]`` for
        a diverged run) and ``success`` (none failed); then, at the end-of-learning temperature
        ``evaluation_tau``, the greedy paths from the start areas (``evaluation``, the trajectories) and
        ``policy_success_fraction`` (``ferl.analysis.robot_trajectories``; 0 for a diverged run)."""
        from ferl.analysis.robot_outcome import failed_pairs

        summary = {"failed_pairs": ["diverged"] if diverged else failed_pairs(records)}
        summary["success"] = not summary["failed_pairs"]
        if diverged:
            summary["policy_success_fraction"] = 0.0
            return Evaluation(summary)
        from ferl.analysis.robot_trajectories import policy_success, trajectory_table

        tau = agent.temperature()  # the end-of-learning policy (see ferl.analysis.robot_trajectories)
        trajectories, reached = trajectory_table(approximator, env, tau=tau)
        summary["evaluation_tau"] = tau
        summary["evaluation"] = reached
        summary["policy_success_fraction"] = policy_success(approximator, env, tau=tau)
        return Evaluation(summary, trajectories)

    def evaluate_policy(self, approximator, env, tau: float, episodes: int, seed):
        """``episodes`` played from ``env`` reset with ``seed`` (starts, goals, wheel noise), and for every
        (start area, goal) pair the episode from the area's centre (``ferl.analysis.evaluate``): success is
        every pair reached from its centre."""
        from ferl.analysis.evaluate import RunEvaluation, pair_rows, play

        env.reset(seed=seed)
        played = play(approximator, env, episodes, tau=tau, seed=seed)
        pairs = pair_rows(approximator, env, played, tau, seed)
        success = all(p["from_centre_reached"] for p in pairs)
        return RunEvaluation(self.name, tau, played, success, pairs=pairs)

    def evaluation_rows(self, evaluation) -> list[tuple[str, str]]:
        solved = sum(p["from_centre_reached"] for p in evaluation.pairs)
        return [
            ("success (every pair reached from its area centre)", str(evaluation.success)),
            ("pairs reached from the area centres", f"{solved} of {len(evaluation.pairs)}"),
        ]

    def setting(self, config: dict) -> tuple:
        """The number of goals, ``(n_goals,)`` (4 when the run did not record it)."""
        return (int(config.get("env_kwargs", {}).get("n_goals", 4)),)

    def setting_label(self, value: tuple) -> str:
        return f"{value[0]} goal{'s' if value[0] != 1 else ''}"


_TABLE = (
    DigitFloorTask("gridworld", "ferl/DigitFloor-v0", "ferl.envs.digit_floor:DigitFloorEnv", max_steps=1000,
                   gamma=0.96, default_episodes=10_000, chunk="ferl.engine.loops.digit_floor", tauk=0.01,
                   title="digit floor", setting_headers=("τ0", "τk"), reward_reaches_one=True),
    RobotTask("robot", "ferl/VisualNavigation-v0", "ferl.envs.visual_navigation:VisualNavigationEnv",
              max_steps=2000, gamma=0.98, default_episodes=2_000, always_recorded=("n_goals",),
              record_keys=("goal", "collisions", "start_area"), chunk="ferl.engine.loops.visual_navigation",
              title="robot navigation", setting_headers=("goals",), curve_column="steps",
              curve_label="steps to goal", curve_log_scale=True),
)  # fmt: skip

TASKS: dict[str, Task] = {t.name: t for t in _TABLE}


def task(name: str) -> Task:
    """The task called ``name``; ``ValueError`` naming the choices otherwise."""
    try:
        return TASKS[name]
    except (KeyError, TypeError):
        raise ValueError(f"task must be one of {', '.join(TASKS)}, got {name!r}") from None


def task_of_env(env) -> Task | None:
    """The task whose environment ``env`` is (exactly that class, not a subclass, nor a wrapper), or
    ``None``."""
    for t in _TABLE:
        if type(env) is t.env_class:
            return t
    return None
