"""``ferl animate``: an end-of-learning episode of a robot run as a GIF; one-line errors, exit status 2."""

from __future__ import annotations

import json
import shutil

import pytest
from PIL import Image
from typer.testing import CliRunner

from ferl.cli import app
from ferl.experiments import results

runner = CliRunner()


def run_dir(out):
    return out / "runs" / "robot-scaled-ferl-2-0"


@pytest.mark.parametrize("where", [["--case", "S->NE"], ["--start", "n", "--goal", "sw"], []])
def test_animate_writes_a_gif(tiny_robot_run, tmp_path, where):
    gif = tmp_path / "episode.gif"
    result = runner.invoke(
        app, ["animate", str(run_dir(tiny_robot_run)), *where, "--out", str(gif), "--max-steps", "4"]
    )
    assert result.exit_code == 0, result.output
    assert str(gif) in result.output and "reached" in result.output
    with Image.open(gif) as image:
        assert image.format == "GIF"
        assert 2 <= image.n_frames <= 5  # the first picture and one per step (identical ones merged)
        assert image.size[0] > image.size[1] > 100
    if where:
        assert "facing the wall" in result.output
        assert ("goal NE" if "S->NE" in where else "goal SW") in result.output


def test_animate_errors(tiny_robot_run, tmp_path):
    good = str(run_dir(tiny_robot_run))
    grid = tmp_path / "grid"
    shutil.copytree(run_dir(tiny_robot_run), grid)
    summary = json.loads((grid / results.RUN_FILE).read_text())
    summary["config"]["task"] = "gridworld"
    (grid / results.RUN_FILE).write_text(json.dumps(summary))
    cases = [
        ([str(tmp_path / "missing")], "no such run directory"),
        ([str(tmp_path)], "not a finished run"),
        ([str(grid)], "not a robot run"),
        ([good, "--case", "S->XX"], "unknown goal corner"),
        ([good, "--case", "Q->NE"], "unknown start area"),
        ([good, "--case", "NE"], "--case must look like"),
        ([good, "--case", "S->SE"], "not in the goal set"),
        ([good, "--case", "S->NE", "--start", "N"], "either --case or --start"),
        ([good, "--out", str(tmp_path / "x.png")], ".gif or .mp4"),
    ]
    for args, needle in cases:
        result = runner.invoke(app, ["animate", *args, "--max-steps", "2"])
        assert result.exit_code == 2, (args, result.output)
        assert needle in result.output, (args, result.output)
        assert "Traceback" not in result.output
        assert len(result.output.strip().splitlines()) == 1, result.output
    assert not list(tmp_path.glob("*.gif"))
