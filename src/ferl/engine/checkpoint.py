"""A learning run's state at an episode boundary: saved, and restored so that the run goes on bit for bit.

Between episodes the eligibility traces have been folded into the weights (``ferl.agents.traces.fold``), so
the whole state of a run is: the approximator's parameters, the trace arrays (kept too, so that nothing a
kernel might read is left out), the agent's and the environment's random generator states, the number of
episodes done (the temperature of eq. 14 follows from it) and the records so far. The environment's other
state is rebuilt by ``env.reset(seed=env_seed)`` (the digit floor's image sets) and redrawn at the start of
the next episode (the images of the states, the robot's pose and goal).

A checkpoint is one ``.npz`` (written atomically, :mod:`ferl.atomic`) with the arrays and a ``__meta__``
JSON entry: the run's configuration and the ``ferl_source_sha256`` of the code that wrote it. It is
restored only into the same configuration and the same code, since only then does the resumed run give the
episodes of an uninterrupted one.
"""

from __future__ import annotations

import json
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ferl.atomic import atomic_path

__all__ = [
    "Checkpoint",
    "CheckpointMismatch",
    "check_compatible",
    "load_checkpoint",
    "restore_checkpoint",
    "save_checkpoint",
]


class CheckpointMismatch(ValueError):
    """The checkpoint belongs to another configuration or was written by other code."""


@dataclass
class Checkpoint:
    """What :func:`load_checkpoint` read: the arrays, the records so far and the metadata."""

    arrays: dict
    records: dict
    meta: dict

    @property
    def episodes_done(self) -> int:
        return int(self.meta["episodes_done"])


def _generator(env):
    return env.unwrapped.np_random


def save_checkpoint(path, agent, env, records, meta) -> None:
    """Write the state of ``agent`` and ``env`` (at an episode boundary) with ``records`` and ``meta``."""
    arrays = {f"param_{k}": v for k, v in agent.approximator.live_arrays().items()}
    arrays.update({f"trace_{k}": v for k, v in agent.traces._asdict().items()})
    arrays.update({f"record_{k}": np.asarray(v) for k, v in records.items()})
    meta = dict(
        meta,
        episodes_done=int(agent.episodes_done),
        agent_rng=agent.rng.bit_generator.state,
        env_rng=_generator(env).bit_generator.state,
    )
    with atomic_path(path) as tmp, open(tmp, "wb") as f:
        np.savez(f, __meta__=np.array(json.dumps(meta)), **arrays)


def load_checkpoint(path) -> Checkpoint:
    """Read a checkpoint; ``ValueError`` naming the file when it is not one."""
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as data:
            meta = json.loads(str(data["__meta__"]))
            arrays = {k: data[k] for k in data.files if k != "__meta__"}
    except (OSError, EOFError, ValueError, KeyError, json.JSONDecodeError, zipfile.BadZipFile) as exc:
        raise ValueError(f"{path}: not a ferl checkpoint ({exc})") from None
    records = {k.removeprefix("record_"): v for k, v in arrays.items() if k.startswith("record_")}
    return Checkpoint(arrays=arrays, records=records, meta=meta)


def check_compatible(checkpoint: Checkpoint, path, expected: dict) -> None:
    """``CheckpointMismatch`` naming the first value of ``expected`` (config, source hash) that differs."""
    for key, value in expected.items():
        found = checkpoint.meta.get(key)
        if found != value:
            if isinstance(value, dict) and isinstance(found, dict):
                diff = sorted(k for k in set(value) | set(found) if value.get(k) != found.get(k))
                detail = ", ".join(f"{k}={found.get(k)!r} there, {value.get(k)!r} now" for k in diff)
            else:
                detail = f"{found!r} there, {value!r} now"
            raise CheckpointMismatch(f"{path}: checkpoint of another run ({key}: {detail})")


def restore_checkpoint(checkpoint: Checkpoint, agent, env, env_seed) -> None:
    """Put the saved state into a freshly built ``agent`` and ``env`` (of the same configuration)."""
    env.reset(seed=env_seed)  # rebuilds what the seed decides (the digit floor's image sets)
    for name, array in agent.approximator.live_arrays().items():
        array[...] = checkpoint.arrays[f"param_{name}"]
    for name, array in agent.traces._asdict().items():
        array[...] = checkpoint.arrays[f"trace_{name}"]
    agent.rng.bit_generator.state = checkpoint.meta["agent_rng"]
    _generator(env).bit_generator.state = checkpoint.meta["env_rng"]
    agent.episodes_done = checkpoint.episodes_done
