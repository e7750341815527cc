"""The contract of a task's compiled-loop module (``ferl.engine.loop``): what every entry of the task table
names by ``Task.loop``."""

from __future__ import annotations

from importlib import import_module
from typing import NamedTuple

import pytest

from ferl.engine import loop
from ferl.tasks import TASKS


@pytest.mark.parametrize("name", list(TASKS))
def test_every_task_names_a_loop_module_with_its_records_and_driver(name):
    spec = TASKS[name]
    module = import_module(spec.loop)
    assert module.RECORD_KEYS == spec.record_keys  # the rows of Records.task, in the table's order
    assert callable(module.run_chunk)
    registered = [v for v in vars(module).values() if isinstance(v, type) and loop.registered(v)]
    assert len(registered) == 1  # one compiled environment, with its four operations


def test_register_refuses_a_missing_or_unknown_operation():
    class Env(NamedTuple):
        x: int

    ops = dict.fromkeys(loop.OPERATIONS, lambda *a: None)
    with pytest.raises(TypeError, match="missing"):
        loop.register(Env, **{k: v for k, v in ops.items() if k != "env_step"})
    with pytest.raises(TypeError, match="unknown"):
        loop.register(Env, **ops, env_render=lambda env: None)
    assert not loop.registered(Env)
