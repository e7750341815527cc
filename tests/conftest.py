"""Shared fixtures: a tiny random MDP Gymnasium environment and an action-recording wrapper.

The toy MDP has flat observations (binary, or real-valued in [0, 1]), a ``Discrete`` action space, optional
terminal states and a little stochasticity drawn from the environment's own ``np_random`` (so the
environment seed matters). It lets the learner be checked on a problem small enough for a dense oracle.
"""

from __future__ import annotations

import os

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces


class ToyMDP(gym.Env):
    """A random finite MDP with fixed (``mdp_seed``) tables and an observation vector per state."""

    metadata = {"render_modes": []}

    def __init__(
        self,
        n_states=6,
        n_obs=12,
        n_actions=3,
        terminal=(5,),
        real_valued=False,
        slip=0.2,
        mdp_seed=0,
    ):
        r = np.random.default_rng(mdp_seed)
        if real_valued:
            obs = r.uniform(0.0, 1.0, (n_states, n_obs))
            obs[r.random((n_states, n_obs)) < 0.4] = 0.0  # sparse, as the learner's kernels expect
            self.observation_space = spaces.Box(0.0, 1.0, (n_obs,), dtype=np.float64)
        else:
            obs = (r.random((n_states, n_obs)) < 0.4).astype(np.int8)
            self.observation_space = spaces.MultiBinary(n_obs)
        # every state has at least one active input
        obs[:, 0] = np.maximum(obs[:, 0], 0.5) if real_valued else 1
        self.obs_table = obs
        self.next_state = r.integers(0, n_states, (n_states, n_actions))
        self.reward_table = np.round(r.normal(0.0, 1.0, (n_states, n_actions)), 3)
        self.terminal = np.zeros(n_states, dtype=bool)
        self.terminal[list(terminal)] = True
        self.slip = slip
        self.n_states = n_states
        self.action_space = spaces.Discrete(n_actions)
        self.state = 0

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        starts = np.flatnonzero(~self.terminal)
        self.state = int(starts[self.np_random.integers(0, starts.size)])
        return self.obs_table[self.state].copy(), {}

    def step(self, action):
        action = int(action)
        reward = float(self.reward_table[self.state, action])
        if self.np_random.random() < self.slip:
            self.state = int(self.np_random.integers(0, self.n_states))
        else:
            self.state = int(self.next_state[self.state, action])
        return self.obs_table[self.state].copy(), reward, bool(self.terminal[self.state]), False, {}


class ActionRecorder(gym.Wrapper):
    """Records the actions passed to ``step``, one list per episode (a new list at each reset)."""

    def __init__(self, env):
        super().__init__(env)
        self.episodes: list[list[int]] = []

    def reset(self, **kwargs):
        self.episodes.append([])
        return self.env.reset(**kwargs)

    def step(self, action):
        self.episodes[-1].append(int(action))
        return self.env.step(action)


@pytest.fixture
def make_toy_env():
    """Factory: ``make_toy_env(max_steps=60, record=False, **ToyMDP kwargs)``, wrapped in a TimeLimit."""

    def make(max_steps=60, record=False, **kwargs):
        env = gym.wrappers.TimeLimit(ToyMDP(**kwargs), max_episode_steps=max_steps)
        return ActionRecorder(env) if record else env

    return make


@pytest.fixture
def recorder():
    """The :class:`ActionRecorder` wrapper class, for wrapping any environment."""
    return ActionRecorder


@pytest.fixture
def row_traces(monkeypatch):
    """The digit floor's compiled loop with the row traces of ``ferl.agents.traces`` instead of its default
    per-state traces (``ferl.agents.image_traces``): for tests that compare it with ``SarsaLambda.learn``
    bit for bit, which holds only for the same order of additions. ``tests/agents/test_image_traces.py``
    checks the per-state traces against the row traces."""
    from ferl.engine import runner

    monkeypatch.setattr(runner, "IMAGE_TRACES", False)


# --- How the suite runs: in parallel, each Numba specialization compiled once, a quick tier -------------
#
# ``python -m pytest`` runs the tests on one xdist worker per CPU (at most MAX_WORKERS) when pytest-xdist is
# installed (the ``test`` extra) and no ``-n`` is given; ``-n 0`` or ``-p no:xdist`` runs them in one process.
# Distribution is ``loadgroup``: the tests of one ``xdist_group`` (GROUPS below) run on one worker, one after
# another. ``compile_once`` makes a worker that needs a kernel specialization that another worker is
# compiling wait for it and load it from the cache instead of compiling it too.

MAX_WORKERS = 8


def _worker_count():
    env = os.environ.get("PYTEST_XDIST_AUTO_NUM_WORKERS")
    if env:
        return int(env)
    cpus = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1
    return max(1, min(cpus, MAX_WORKERS))


@pytest.hookimpl(tryfirst=True)  # before xdist's own, which turns -n into workers
def pytest_cmdline_main(config):
    if not config.pluginmanager.hasplugin("xdist") or hasattr(config, "workerinput"):
        return
    option = config.option
    serial = option.usepdb or option.collectonly or getattr(option, "trace", False)
    if option.numprocesses is None and not getattr(option, "tx", None) and not serial:
        option.numprocesses = _worker_count()
    if option.dist == "no" and option.numprocesses:
        option.dist = "loadgroup"
        option.loadscopereorder = False  # hand out the groups in the order of pytest_collection_modifyitems


def pytest_configure(config):
    import compile_once

    compile_once.install()


#: Tests left out of the quick tier (``pytest -m "not slow"``): those that take a second or more on a warm
#: compile cache, start processes, or compile an episode loop of their own (5-60 s each on a cold cache,
#: which an edit of any kernel source makes). By file: every test of the file (``None``) or the named test
#: functions. A new slow test can also carry ``@pytest.mark.slow`` itself.
SLOW = {
    "agents/test_forward_cache.py": None,
    "agents/test_image_traces.py": {
        "test_same_learning_as_the_row_traces",
        "test_same_learning_with_many_folds_per_episode",
        "test_same_learning_with_truncated_episodes",
        "test_same_learning_in_float32",
        "test_a_reset_mid_walk_sums_s_t_from_its_own_copy",
    },
    "agents/test_learn_frozen.py": None,
    "agents/test_new_methods_learn.py": {
        "test_engine_equals_learn",
        "test_engine_equals_learn_in_float32",
        "test_engine_equals_learn_with_a_learned_scale",
        "test_methods_differ",
    },
    "agents/test_sarsa.py": {
        "test_learner_and_approximator_share_the_input_weights",
        "test_softmax_frequencies",
        "test_replacing_traces_oracle_toy_mdp",
        "test_replacing_traces_oracle_many_folds",
        "test_replacing_traces_oracle_digit_floor",
    },
    "analysis/test_animate.py": None,
    "analysis/test_evaluate.py": None,
    "analysis/test_report.py": None,
    "analysis/test_report_methods.py": None,
    "analysis/test_robot_paths.py": None,
    "approximators/test_expected_energy.py": {"test_float32"},
    "approximators/test_neural_net.py": {"test_new_activations_gradient_against_finite_differences"},
    "benchmarks_smoke/test_bench_smoke.py": None,
    "engine/test_engine_equivalence.py": None,
    "engine/test_engine_wrappers.py": {
        "test_an_observation_wrapper_on_the_robot_task_is_what_learn_sees",
        "test_the_robot_task_behind_statistics_learns_as_in_the_compiled_loop",
    },
    "engine/test_float32.py": None,
    "engine/test_golden_runs.py": None,
    "engine/test_pure_python.py": None,
    "engine/test_robot_engine.py": None,
    "experiments/test_episode_format.py": None,
    "experiments/test_resume.py": None,
    "experiments/test_sweep.py": None,
    "experiments/test_sweep_backends.py": None,
    "experiments/test_sweep_cli.py": None,
    "experiments/test_sweep_select.py": None,
    "experiments/test_sweep_variants.py": {"test_cli_sweep_of_variants_and_its_sensitivity_table"},
    "experiments/test_train.py": None,
    "experiments/test_workers.py": None,
    "test_cli.py": {
        "test_train_gridworld_smoke",
        "test_train_trace_type_and_weight_init_reading",
        "test_train_says_when_it_compiles_the_loop_and_only_then",
        "test_bench_robot_and_bad_goals",
    },
    "test_cli_methods.py": None,
    "test_cli_reliability.py": None,
    "test_compiled.py": {
        "test_editing_a_called_kernel_in_another_file_recompiles_its_caller",
        "test_on_compile_is_called_once_on_a_compile_and_not_on_a_cache_load",
    },
    "test_examples.py": None,
    "test_toy_task.py": None,
}

#: Tests that stop or kill real sweeps and check how fast they go: one xdist group, so that they run one
#: after another on one worker (each starts a driver and two worker processes of its own).
SIGNAL_TESTS = {
    "experiments/test_workers.py": None,
    "experiments/test_sweep_backends.py": {
        "test_sigkill_and_resume_gives_the_uninterrupted_results",
        "test_sigterm_to_the_driver_stops_the_workers_and_keeps_finished_runs",
    },
}

#: Files whose tests share an expensive module- or session-scoped fixture (a sweep, a trained run): one
#: xdist group each (by the group's name), so that the fixture is built once, not once per worker.
FIXTURE_GROUPS = {
    "analysis/test_animate.py": "tiny-robot-run",  # tiny_robot_run of analysis/conftest.py
    "analysis/test_evaluate.py": "tiny-robot-run",
    "analysis/test_report.py": "analysis/test_report.py",
    "analysis/test_report_methods.py": "analysis/test_report_methods.py",
    "analysis/test_robot_paths.py": "analysis/test_robot_paths.py",
    "benchmarks_smoke/test_bench_smoke.py": "benchmarks_smoke/test_bench_smoke.py",
    "experiments/test_episode_format.py": "experiments/test_episode_format.py",
    "experiments/test_resume.py": "experiments/test_resume.py",
    # the session fixture ``reference`` of experiments/conftest.py, a tiny sweep
    "experiments/test_sweep.py": "reference-sweep",
    "experiments/test_sweep_backends.py": "reference-sweep",
    "experiments/test_sweep_cli.py": "reference-sweep",
    "experiments/test_train.py": "experiments/test_train.py",
}

#: Tests that compile the most distinct episode loops, first in the run (after the golden runs, which
#: compile one loop each for every method on both tasks): both workers compile different loops at once,
#: and the tests after them, and the processes that they start, find them in the cache.
COMPILE_FIRST = (
    "engine/test_golden_runs.py",
    "agents/test_new_methods_learn.py",
    "engine/test_float32.py",
    "benchmarks_smoke/test_bench_smoke.py",
    "agents/test_image_traces.py",
    "engine/test_robot_engine.py",
    "agents/test_sarsa.py",
    "analysis/test_animate.py",
)

TESTS_DIR = os.path.dirname(os.path.abspath(__file__))


def _where(item):
    """(path of the item's file relative to tests/, its test function's name)."""
    path = os.path.relpath(str(item.path), TESTS_DIR).replace(os.sep, "/")
    return path, getattr(item, "originalname", None) or item.name.split("[")[0]


def _listed(table, path, name):
    return path in table and (table[path] is None or name in table[path])


def pytest_collection_modifyitems(config, items):
    order = {path: i for i, path in enumerate(COMPILE_FIRST)}
    for item in items:
        path, name = _where(item)
        if _listed(SLOW, path, name):
            item.add_marker(pytest.mark.slow)
        if not any(m.name == "xdist_group" for m in item.iter_markers()):
            if _listed(SIGNAL_TESTS, path, name):
                item.add_marker(pytest.mark.xdist_group("signals"))
            elif path in FIXTURE_GROUPS:
                item.add_marker(pytest.mark.xdist_group(FIXTURE_GROUPS[path]))
        item.stash[_RANK] = (order.get(path, len(order)), 1 if _listed(SIGNAL_TESTS, path, name) else 0)
    # Compile-heavy files first, the signal group after the others (the loops it runs are compiled by then);
    # the order within a file is kept (a stable sort).
    items.sort(key=lambda item: item.stash[_RANK])


_RANK = pytest.StashKey[tuple]()
