"""What every action-value function of ferl shares: argument checks, sparse states, saving and loading."""

from __future__ import annotations

import json
import math
import os
import zipfile
from pathlib import Path
from typing import Self

import numpy as np
import numpy.typing as npt

from ferl import checks
from ferl.atomic import atomic_path

#: A state: a flat array of the observation's values (binary or real, any numeric dtype).
State = npt.ArrayLike
#: What seeds a random stream (anything ``numpy.random.default_rng`` takes).
Seed = int | np.random.SeedSequence | np.random.Generator | None


def as_sparse(state, n_inputs):
    """``(indices, values)`` of the nonzero entries of a flat state vector of length ``n_inputs``.

    The states of both tasks are binary images (plus three proximity values for the robot) that are mostly
    zeros; every kernel works on this sparse form, so the cost of a step grows with the active inputs only.
    """
    s = np.asarray(state, dtype=np.float64)
    if s.ndim != 1 or s.shape[0] != n_inputs:
        raise ValueError(f"state must be a flat vector of length {n_inputs}, got shape {s.shape}")
    if not np.all(np.isfinite(s)):
        raise ValueError("state contains NaN or infinite values")
    idx = np.flatnonzero(s)
    return idx.astype(np.int64), s[idx]


#: The standard deviation of the initial input weights W: section 3's "variance equal to 0.001" read as a
#: variance, std sqrt(0.001) ~ 0.0316 (``weight_init_std=0.001`` is the other reading, 0.001 as the std).
PAPER_WEIGHT_INIT_STD = math.sqrt(0.001)


class ActionValueFunction:
    """Base of ferl's action-value functions (:class:`FreeEnergyQ`, :class:`ExpectedEnergyQ`,
    :class:`NeuralNetQ`): Q(s, .) for a flat state, discrete actions.

    A subclass has its method's compiled kernels registered for the kernel model that
    :meth:`kernel_model` returns (``ferl.approximators.protocol``); the learner needs nothing else.
    """

    def __init__(self, n_inputs: int, n_actions: int, n_hidden: int, seed: Seed) -> None:
        self.n_inputs = checks.positive_int("n_inputs", n_inputs)
        self.n_actions = checks.positive_int("n_actions", n_actions)
        self.n_hidden = checks.positive_int("n_hidden", n_hidden)
        self._init_rng = np.random.default_rng(seed)
        self.params: dict[str, np.ndarray] = {}

    @staticmethod
    def _check_nonnegative(name, value):
        return checks.number(name, value, low=0.0)

    def _check_action(self, action):
        if isinstance(action, bool) or not isinstance(action, int | np.integer):
            raise ValueError(f"action must be an integer in 0..{self.n_actions - 1}, got {action!r}")
        if not 0 <= action < self.n_actions:
            raise ValueError(f"action must be an integer in 0..{self.n_actions - 1}, got {action!r}")
        return int(action)

    @property
    def scale(self) -> float:  # overridden by the RBM methods; the network has no scale (Z = 1)
        return 1.0

    def live_arrays(self) -> dict[str, np.ndarray]:
        """Every array that learning changes: ``params``, and a method's own state (a learned Z)."""
        return dict(self.params)

    def kernel_model(self):
        """The ``NamedTuple`` of live arrays that the method's compiled kernels take (``protocol``)."""
        raise NotImplementedError

    def values(self, state: State) -> np.ndarray:
        raise NotImplementedError

    def greedy_action(self, state: State) -> int:
        """argmax_a Q(s, a) (ties go to the lowest action index)."""
        return int(np.argmax(self.values(state)))

    def astype(self, dtype: npt.DTypeLike) -> Self:
        """Cast the parameters in place (``float64`` is the reference; ``float32`` halves the memory).

        Do it before building a ``SarsaLambda``: the learner takes over ``W`` and ``b_state``.
        """
        for name, arr in self.params.items():
            self.params[name] = np.ascontiguousarray(arr, dtype=dtype)
        return self

    def _extra_state(self):
        return {}

    def save(self, path: str | os.PathLike) -> None:
        """Write the parameters and shape to an ``.npz`` file that :func:`load_approximator` reads back.

        The file is written under a temporary name and renamed, so an interrupted save leaves no file
        that looks complete.
        """
        path = Path(path)
        meta = {
            "class": type(self).__name__,
            "n_inputs": self.n_inputs,
            "n_actions": self.n_actions,
            "n_hidden": self.n_hidden,
            **self._extra_state(),
        }
        with atomic_path(path) as tmp, open(tmp, "wb") as f:
            np.savez(f, __meta__=np.array(json.dumps(meta)), **self.params)


def load_approximator(path: str | os.PathLike) -> ActionValueFunction:
    """Read a file written by ``save`` back into the approximator that wrote it."""
    from ferl.approximators.expected_energy import ExpectedEnergyQ
    from ferl.approximators.free_energy import FreeEnergyQ
    from ferl.approximators.neural_net import NeuralNetQ

    classes = {c.__name__: c for c in (FreeEnergyQ, ExpectedEnergyQ, NeuralNetQ)}
    path = Path(path)
    if path.is_file() and not zipfile.is_zipfile(path):
        raise ValueError(f"{path}: not a ferl parameter file (not a NumPy .npz archive)")
    try:
        with np.load(path, allow_pickle=False) as data:
            meta = json.loads(str(data["__meta__"]))
            arrays = {k: data[k] for k in data.files if k != "__meta__"}
    except FileNotFoundError:
        raise ValueError(f"{path}: no such parameter file") from None
    except (OSError, EOFError, ValueError, KeyError, json.JSONDecodeError, zipfile.BadZipFile) as exc:
        raise ValueError(f"{path}: not a ferl parameter file ({exc})") from None
    cls = classes.get(meta.get("class"))
    if cls is None:
        raise ValueError(f"{path}: unknown approximator class {meta.get('class')!r}")
    try:
        model = cls._from_saved(meta)
    except (KeyError, TypeError, ValueError) as exc:
        raise ValueError(f"{path}: not a ferl parameter file (bad metadata: {exc})") from None
    for name, arr in model.params.items():
        if name not in arrays or arrays[name].shape != arr.shape:
            raise ValueError(f"{path}: parameter {name!r} missing or of the wrong shape")
        model.params[name] = np.ascontiguousarray(arrays[name])
    return model
