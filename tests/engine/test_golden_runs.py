"""The engine's episodes and final parameters equal those recorded at 1267064 (``golden_runs.py``)."""

from __future__ import annotations

import json

import pytest
from golden_runs import CASES, GOLDEN_FILE, run_case

GOLDEN = json.loads(GOLDEN_FILE.read_text())


def test_every_case_has_a_recorded_hash():
    assert sorted(GOLDEN) == sorted(name for name, *_ in CASES)


@pytest.mark.parametrize(("name", "task", "method", "options", "episodes"), CASES, ids=[c[0] for c in CASES])
def test_run_is_bit_identical_to_the_recorded_one(name, task, method, options, episodes):
    assert run_case(task, method, options, episodes) == GOLDEN[name]
