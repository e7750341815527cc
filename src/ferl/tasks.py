"""The table of tasks: each task of the paper by name, with everything that belongs to it in one place.

A task is a Gymnasium environment (its id, entry point and step cap), the size of its observations, its
Table 1 settings (gamma, the default number of episodes, the default temperature discount rate tauk of
eq. 14), the environment options a run always records, the records its compiled loop adds to the common
ones, that compiled loop (driven by ``ferl.engine.runner``), and how a finished run is evaluated for its
summary (``run.json``). ``ferl.experiments`` asks the task instead of branching on its name.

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

    def default_tauk(self, method: str) -> float:
        """Table 1's temperature discount rate tauk (eq. 14) for ``method`` on this task."""
        if self.tauk is None:
            raise NotImplementedError
        return self.tauk

    def evaluate(self, approximator, env, agent, records, diverged: bool) -> Evaluation:
        """The summary entries of a run that learned ``approximator`` in ``env`` (its episodes ``records``,
        as ``episodes.parquet`` holds them); ``diverged``: the run stopped at a NaN or infinite Q."""
        raise NotImplementedError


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


@dataclass(frozen=True)
class RobotTask(Task):
    """The visual navigation of section 3.2 (``ferl.envs.visual_navigation``)."""

    def env_defaults(self) -> dict:
        from ferl.envs.robot_world import RobotWorldConfig

        return {f.name: f.default for f in dataclasses.fields(RobotWorldConfig)}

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


_TABLE = (
    DigitFloorTask("gridworld", "ferl/DigitFloor-v0", "ferl.envs.digit_floor:DigitFloorEnv", max_steps=1000,
                   gamma=0.96, default_episodes=10_000, chunk="digit_floor_chunk", tauk=0.01),
    RobotTask("robot", "ferl/VisualNavigation-v0", "ferl.envs.visual_navigation:VisualNavigationEnv",
              max_steps=2000, gamma=0.98, default_episodes=2_000, always_recorded=("n_goals",),
              record_keys=("goal", "collisions", "start_area"), chunk="visual_navigation_chunk"),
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
