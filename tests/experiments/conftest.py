"""Fixtures of the sweep tests (test_sweep*.py)."""

import pytest
from sweep_helpers import reference_sweep


@pytest.fixture(scope="session")
def reference(tmp_path_factory):
    """The tiny sweep of ``sweep_helpers.TINY``, uninterrupted, in this process: ``(out, outcome)``."""
    return reference_sweep(tmp_path_factory.mktemp("reference"))
