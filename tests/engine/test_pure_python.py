"""The compiled kernels compute exactly what their Python source says.

With ``NUMBA_DISABLE_JIT=1`` every kernel runs as the plain Python function it is written as (slowly, but
it can be stepped through with a debugger). The compiled engine must give the same episodes and the same
parameters bit for bit: the kernels use no fast-math, and the vectorised loops never reorder an addition.
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from ferl.engine import run
from ferl.experiments.config import resolve_config
from ferl.experiments.train import make_agent

RUNS = {  # (task, method, env_kwargs, episodes): small, since the pure-Python run is slow
    "digit-floor-scaled-ferl": ("gridworld", "scaled-ferl", None, 3),
    "digit-floor-nnrl": ("gridworld", "nnrl", {"max_episode_steps": 80}, 3),
    "robot-ferl": ("robot", "ferl", {"n_goals": 2, "max_episode_steps": 60}, 2),
}

SCRIPT = """
import sys
import numpy as np
from ferl.engine import run
from ferl.experiments.config import resolve_config
from ferl.experiments.train import make_agent

task, method, env_kwargs, episodes, out = {args}
env, agent, seed = make_agent(resolve_config(task, method, seed=5, env_kwargs=env_kwargs))
records = run(agent, env, episodes, seed=seed)
np.savez(out, steps=records["steps"], reward=records["reward"], **agent.approximator.params)
"""


def learn_compiled(task, method, env_kwargs, episodes):
    env, agent, seed = make_agent(resolve_config(task, method, seed=5, env_kwargs=env_kwargs))
    records = run(agent, env, episodes, seed=seed)
    return {"steps": records["steps"], "reward": records["reward"], **agent.approximator.params}


def learn_pure_python(tmp_path, task, method, env_kwargs, episodes):
    out = tmp_path / "pure.npz"
    args = repr((task, method, env_kwargs, episodes, str(out)))
    env = {**os.environ, "NUMBA_DISABLE_JIT": "1"}
    done = subprocess.run(
        [sys.executable, "-c", textwrap.dedent(SCRIPT.format(args=args))],
        env=env, capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr[-3000:]
    return dict(np.load(out))


@pytest.mark.parametrize("name", list(RUNS))
def test_compiled_engine_equals_its_python_source(tmp_path, name):
    task, method, env_kwargs, episodes = RUNS[name]
    compiled = learn_compiled(task, method, env_kwargs, episodes)
    pure = learn_pure_python(tmp_path, task, method, env_kwargs, episodes)
    assert compiled["steps"].sum() > 10  # the episodes did something
    assert set(compiled) == set(pure)
    for key, value in compiled.items():
        np.testing.assert_array_equal(value, pure[key], err_msg=key)
