"""The column types of ``episodes.parquet``, and every reader of it on files of the new and the old format.

The old format (runs written before the change): ``episode`` and ``steps`` float64, the robot's ``goal`` and
``start_area`` bare int64 codes. The new one: counts int64, goal and start area a dictionary column of names.
"""

import shutil

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from ferl.analysis import figure7
from ferl.analysis.report import load_runs
from ferl.envs.robot_world import CORNERS, START_AREAS
from ferl.evaluation.visual_navigation import failed_pairs
from ferl.experiments import results
from ferl.experiments.config import resolve_config
from ferl.experiments.train import load_run, train


def write_old_format(path, records):
    """``records`` as the code before the change wrote them: float counts, integer goal / start codes."""
    columns = {}
    for name, values in records.items():
        values = np.asarray(values)
        if name in results.NAMED_COLUMNS:
            values = np.array([results.NAMED_COLUMNS[name].index(v) for v in values], dtype=np.int64)
        elif name in ("episode", "steps"):
            values = values.astype(np.float64)
        columns[name] = values
    pq.write_table(pa.table(columns), path)


@pytest.fixture(scope="module")
def robot_sweep(tmp_path_factory):
    """``OUT/runs/new``, a 30-episode 2-goal robot run, and ``OUT/runs/old``, the same in the old format."""
    out = tmp_path_factory.mktemp("format")
    config = resolve_config("robot", "ferl", episodes=30, seed=1, env_kwargs={"n_goals": 2})
    result = train(config, out / "runs" / "new")
    shutil.copytree(out / "runs" / "new", out / "runs" / "old")
    write_old_format(out / "runs" / "old" / results.EPISODES_FILE, result.records)
    old_summary = results.read_run(out / "runs" / "old")
    del old_summary["files"]  # runs of that time listed no files
    results.write_json(out / "runs" / "old" / results.RUN_FILE, old_summary)
    return out, result


def test_counts_are_integers_in_the_file(tmp_path):
    train(resolve_config("gridworld", "scaled-ferl", episodes=5, seed=0), tmp_path)
    schema = pq.read_schema(tmp_path / results.EPISODES_FILE)
    assert schema.field("episode").type == pa.int64()
    assert schema.field("steps").type == pa.int64()
    assert schema.field("reward").type == pa.float64()


def test_robot_goal_and_start_area_are_names(robot_sweep):
    out, result = robot_sweep
    path = out / "runs" / "new" / results.EPISODES_FILE
    schema = pq.read_schema(path)
    for name in ("goal", "start_area", "collisions"):
        assert name in schema.names
    assert schema.field("goal").type == pa.dictionary(pa.int8(), pa.string())
    frame = pq.read_table(path).to_pandas()  # a pandas categorical, categories in robot_world's code order
    assert list(frame["goal"].cat.categories) == list(CORNERS)
    assert list(frame["start_area"].cat.categories) == list(START_AREAS)
    assert set(frame["goal"]) <= {"SW", "NE"}  # the two-goal set
    assert str(frame["collisions"].dtype) == "int64" and str(frame["steps"].dtype) == "int64"
    assert set(result.records["goal"].tolist()) == set(frame["goal"])


@pytest.mark.parametrize("kind", ["new", "old"])
def test_read_episodes_reads_both_formats_alike(robot_sweep, kind):
    out, result = robot_sweep
    table = results.read_episodes(out / "runs" / kind / results.EPISODES_FILE)
    assert set(table) == set(result.records)
    for name, values in result.records.items():
        np.testing.assert_array_equal(table[name], values, err_msg=name)
    assert table["episode"].dtype == np.int64 and table["steps"].dtype == np.int64
    assert set(table["start_area"].tolist()) <= set(START_AREAS)
    one = results.read_episodes(out / "runs" / kind / results.EPISODES_FILE, columns=["goal"])
    assert list(one) == ["goal"] and one["goal"].tolist() == result.records["goal"].tolist()


def test_load_run_and_failed_pairs_on_both_formats(robot_sweep):
    out, result = robot_sweep
    new, old = load_run(out / "runs" / "new"), load_run(out / "runs" / "old")
    for name in new.records:
        np.testing.assert_array_equal(old.records[name], new.records[name], err_msg=name)
    assert failed_pairs(old.records) == failed_pairs(new.records) == result.summary["failed_pairs"]


def test_failed_pairs_takes_names_or_codes():
    goal_codes = np.array([0, 2, 0, 2] * 30)
    start_codes = np.array([0, 0, 1, 1] * 30)
    reward = np.where((start_codes == 1) & (goal_codes == 2), 0.0, 1.0)  # N->NE never reached
    by_code = {"reward": reward, "goal": goal_codes, "start_area": start_codes}
    by_name = results.episode_table(by_code)
    assert by_name["goal"][:2].tolist() == ["SW", "NE"] and by_name["start_area"][2] == "N"
    assert failed_pairs(by_code) == failed_pairs(by_name) == ["N->NE"]


def test_report_reads_both_formats_alike(robot_sweep):
    out, _ = robot_sweep
    runs, problems = load_runs(out)
    assert not problems and [r.name for r in runs] == ["new", "old"]
    new, old = runs
    np.testing.assert_array_equal(old.column("steps"), new.column("steps"))
    assert old.column("steps").dtype == np.int64
    assert old.column("goal").tolist() == new.column("goal").tolist()
    assert figure7.final_steps(old) == figure7.final_steps(new)


def test_unknown_name_is_refused(tmp_path):
    with pytest.raises(ValueError, match="unknown names.*'XX'"):
        results.write_episodes(tmp_path / "e.parquet", {"goal": np.array(["SW", "XX"])})
