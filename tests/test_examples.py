"""Every script in ``examples/`` runs, with small episode counts, and every Python snippet of the README is
the opening of one of them (so that it runs as written)."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from ferl.experiments.config import resolve_config
from ferl.experiments.train import train

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"


def run_example(name, *args, cwd):
    env = dict(os.environ, MPLBACKEND="Agg")
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT / "src"), env.get("PYTHONPATH", "")])
    done = subprocess.run(
        [sys.executable, str(EXAMPLES / name), *args],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr
    return done.stdout


def test_quickstart(tmp_path):
    out = run_example("quickstart.py", cwd=tmp_path)
    steps = float(re.search(r"last 100 episodes: ([\d.]+)", out).group(1))
    assert steps < 10  # 8 is the shortest path
    assert "greedy action: 2" in out  # south, from digit 1


def test_cartpole(tmp_path):
    out = run_example("cartpole.py", cwd=tmp_path)
    means = [float(m) for m in re.findall(r"([\d.]+) steps balanced\n", out)]
    assert len(means) == 5 and means[-1] > 2 * means[0]  # it learns: about 35 steps at first, 150 at the end


def test_learning_curve_trains_loads_and_plots(tmp_path):
    out = run_example("learning_curve.py", "--episodes", "300", "--out", "c.png", cwd=tmp_path)
    assert (tmp_path / "c.png").stat().st_size > 10_000
    assert (tmp_path / "runs" / "example" / "run.json").is_file()
    assert "greedy: goal reached" in out
    again = run_example("learning_curve.py", "runs/example", "--out", "d.png", cwd=tmp_path)  # a given run
    assert (tmp_path / "d.png").is_file() and "gridworld success" in again


def test_ray_sweep(tmp_path):
    pytest.importorskip("ray")
    out = run_example("ray_sweep.py", "--episodes", "20", "--out", "sweep", cwd=tmp_path)
    assert "8 runs done, 0 finished before, 0 failed" in out
    assert len(list((tmp_path / "sweep" / "runs").glob("*/run.json"))) == 8


def test_readme_snippets_run_as_written(tmp_path):
    """A README snippet is either the opening of an example (whose test runs it as written) or runs here
    on its own, beside the run directory that ``ferl train gridworld`` writes by default."""
    readme = (ROOT / "README.md").read_text()
    snippets = re.findall(r"```python\n(.*?)```", readme, flags=re.DOTALL)
    assert len(snippets) >= 3
    openings = [p.read_text().split('"""\n\n', 1)[1] for p in EXAMPLES.glob("*.py")]
    alone = [s for s in snippets if not any(code.startswith(s) for code in openings)]
    assert len(snippets) - len(alone) >= 2  # examples/quickstart.py and examples/cartpole.py
    train(
        resolve_config("gridworld", "scaled-ferl", episodes=300, seed=0),
        tmp_path / "runs/gridworld-scaled-ferl-seed0",
    )
    for snippet in alone:
        (tmp_path / "snippet.py").write_text(snippet)
        run_example(tmp_path / "snippet.py", cwd=tmp_path)
