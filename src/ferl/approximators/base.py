"""What every action-value function of ferl shares: argument checks, sparse states, the dense traces of its
head parameters, saving and loading."""

from __future__ import annotations

import json
import math
import os
import zipfile
from pathlib import Path
from typing import NamedTuple, Self

import numpy as np
import numpy.typing as npt

from ferl import checks
from ferl.approximators import protocol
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


class HeadTraces(NamedTuple):
    """Dense eligibility traces of a method's head parameters (every parameter outside the learner's input
    layer), as two flat buffers and named views of them.

    The learner decays and clears the buffers without knowing what is in them (``ferl.agents.traces``:
    ``Traces.head``, ``Traces.head_f64``); the method's kernels read and write the views, which its kernel
    model carries (``ferl.approximators.protocol``)."""

    flat: np.ndarray  # every trace in the parameters' dtype, one after the other
    flat_f64: np.ndarray  # the float64 traces (of a method's own float64 state, such as a learned Z)
    views: dict[str, np.ndarray]  # each trace by the name of its array, shaped like it (C-contiguous)


def head_traces(like: dict[str, np.ndarray], like_f64: dict[str, np.ndarray], dtype) -> HeadTraces:
    """Zero :class:`HeadTraces`: a trace shaped like each array of ``like`` in ``dtype``, and of ``like_f64``
    in float64, laid out in the order of the dicts."""
    views = {}
    buffers = []
    for arrays, dt in ((like, dtype), (like_f64, np.float64)):
        flat = np.zeros(sum(int(np.size(a)) for a in arrays.values()), dtype=dt)
        start = 0
        for name, a in arrays.items():
            views[name] = flat[start : start + np.size(a)].reshape(np.shape(a))
            start += np.size(a)
        buffers.append(flat)
    return HeadTraces(buffers[0], buffers[1], views)


class ActionValueFunction:
    """Base of ferl's action-value functions (:class:`FreeEnergyQ`, :class:`ExpectedEnergyQ`,
    :class:`NeuralNetQ`): Q(s, .) for a flat state, discrete actions.

    A subclass has its method's compiled kernels registered for the kernel model that
    :meth:`kernel_model` returns (``ferl.approximators.protocol``), and names the parameters that the
    learner's input layer holds (:attr:`input_params`); the learner needs nothing else. The kernel model
    carries the dense traces of the other parameters (:meth:`live_head_traces`).
    """

    #: The parameters that the learner's input layer holds, one row per input (``ferl.agents.traces``): the
    #: input weights (N_s, K) first, then any (N_s,) columns, in the order in which the method's kernels
    #: read the row sums (``pre_activations``) and write the gradient factors (``grad_in``).
    input_params: tuple[str, ...] = ("W",)

    def __init__(self, n_inputs: int, n_actions: int, n_hidden: int, seed: Seed) -> None:
        self.n_inputs = checks.positive_int("n_inputs", n_inputs)
        self.n_actions = checks.positive_int("n_actions", n_actions)
        self.n_hidden = checks.positive_int("n_hidden", n_hidden)
        self._init_rng = np.random.default_rng(seed)
        self.params: dict[str, np.ndarray] = {}
        self._head_traces: HeadTraces | None = None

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

    def kernel_model(self, traces: HeadTraces | None = None):
        """The ``NamedTuple`` of live arrays that the method's compiled kernels take (``protocol``), with the
        head traces ``traces`` (default: :meth:`live_head_traces`)."""
        raise NotImplementedError

    def _traced_arrays(self) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
        """The arrays with a dense trace: the parameters outside :attr:`input_params` (in the parameters'
        dtype), and a method's own float64 state (none here; a learned Z for the RBMs)."""
        return {k: v for k, v in self.params.items() if k not in self.input_params}, {}

    def head_traces(self, dtype: npt.DTypeLike | None = None) -> HeadTraces:
        """New zero traces of the head parameters, in ``dtype`` (default: the parameters'): not the live ones,
        for a gradient computed on the side (``gradient``)."""
        like, like_f64 = self._traced_arrays()
        weights = self.params[self.input_params[0]]
        return head_traces(like, like_f64, weights.dtype if dtype is None else dtype)

    def new_head_traces(self) -> HeadTraces:
        """Fresh zero head traces, which the kernel model carries from now on: a learner's
        (``ferl.agents.traces.make_traces``, which holds their buffers)."""
        self._head_traces = self.head_traces()
        return self._head_traces

    def live_head_traces(self) -> HeadTraces:
        """The head traces that :meth:`kernel_model` carries (made at the first call)."""
        if self._head_traces is None:
            self.new_head_traces()
        return self._head_traces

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
        self._head_traces = None  # made again, in the new dtype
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
    """Read a file written by ``save`` back into the approximator that wrote it: the class that the file
    names, as registered by ``ferl.approximators.protocol.approximator`` (every method module of
    ``ferl.approximators`` registers its class when the package is imported)."""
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
    cls = protocol.approximator_class(meta.get("class"))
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
    model._head_traces = None  # in the dtype of the file's parameters
    return model
