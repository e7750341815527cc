"""The compiled interface between an action-value function and the learner: five operations per method,
and the registry of the methods' classes.

``ferl.agents.sarsa.sarsa_step`` learns with any action-value function without knowing which one it runs.
Each function's module defines a *kernel model*, a ``NamedTuple`` of its small live arrays and of their
dense eligibility traces (the input weights and their lazy traces are the learner's ``Traces.layer``, see
``ferl.agents.traces``; the head traces are views of flat buffers that the learner decays and clears,
``ferl.approximators.base.HeadTraces``), and registers five compiled kernels for it with :func:`register`:

``pre_activations(m, sums, beta, x) -> bias``
    The hidden pre-activations ``x`` (K,) of a state from the row sums of its active input rows
    (``traces.input_sums``: true sum ``sums[j] + beta * sums[M + j]``); returns the action-independent
    term of Q that the input rows carry besides (the RBM's state-bias term ``sum_i b_i s_i``, or 0).
``action_values(m, x, bias, h, q)``
    Q(s, a) for every action into ``q``; ``h`` is K float64 scratch.
``value_and_gradient(m, x, bias, a, g, grad_in) -> Q(s, a)``
    Q(s, a) and the factors of its gradient: ``g`` (K,) those of the head parameters (read back by
    ``add_head_gradient``), ``grad_in`` (M,) those of an input row, dQ/dlayer[i, :M] = s_i * grad_in.
``add_head_gradient(m, a, g, q_sa, replace)``
    e <- e + dQ(s, a)/dtheta for the head parameters (their dense traces in ``m``, eq. 3 / 9), or
    e <- dQ/dtheta where theta's input node is on when ``replace`` (replacing traces; the learner passes
    ``traces.is_replacing(tr)``, a compile-time constant, so each trace type gets its own machine code).
``apply_update(m, alpha_delta, delta)``
    theta <- theta + alpha * delta * e for the head parameters (eq. 1 / 7).

The learner calls the generic functions below; Numba resolves them at compile time from the type of ``m``
(each kernel model class is its own Numba type), so every method gets its own machine code and no
run-time switch. Without the JIT (``NUMBA_DISABLE_JIT=1``) they dispatch on ``type(m)`` in Python.

Each method's Python class (an ``ActionValueFunction``) is recorded by :func:`approximator`, a class
decorator: :func:`approximator_class` finds it by name for ``ferl.approximators.base.load_approximator``,
so this registry is the one list of the classes. The choice of method by name is ``ferl.methods``.
"""

from __future__ import annotations

from collections.abc import Callable

from numba.extending import overload

OPERATIONS = ("pre_activations", "action_values", "value_and_gradient", "add_head_gradient", "apply_update")

_KERNELS: dict[type, dict[str, Callable]] = {}


def register(model_class: type, **kernels: Callable) -> None:
    """Make ``kernels`` (one per name of :data:`OPERATIONS`) the operations of ``model_class``."""
    missing = sorted(set(OPERATIONS) - set(kernels))
    extra = sorted(set(kernels) - set(OPERATIONS))
    if missing or extra:
        raise TypeError(f"register({model_class.__name__}): missing {missing}, unknown {extra}")
    _KERNELS[model_class] = dict(kernels)


def registered(model_class: type) -> bool:
    return model_class in _KERNELS


_APPROXIMATORS: dict[str, type] = {}


def approximator(cls: type) -> type:
    """Class decorator: record the action-value class ``cls`` under its name, the ``"class"`` of the files
    that its ``save`` writes (``load_approximator`` reads them back through :func:`approximator_class`)."""
    known = _APPROXIMATORS.get(cls.__name__)
    if known is not None and known is not cls:
        raise TypeError(f"another approximator class is registered as {cls.__name__!r}: {known!r}")
    _APPROXIMATORS[cls.__name__] = cls
    return cls


def approximator_class(name: str) -> type | None:
    """The approximator class registered as ``name``, or None."""
    return _APPROXIMATORS.get(name)


def approximator_classes() -> dict[str, type]:
    """Every registered approximator class, by name."""
    return dict(_APPROXIMATORS)


def _kernel_of(model_type, name):
    """The kernel ``name`` registered for the Numba type ``model_type``, or None (not a kernel model)."""
    ops = _KERNELS.get(getattr(model_type, "instance_class", None))
    return None if ops is None else ops[name]


def pre_activations(m, sums, beta, x):
    return _KERNELS[type(m)]["pre_activations"](m, sums, beta, x)


def action_values(m, x, bias, h, q):
    return _KERNELS[type(m)]["action_values"](m, x, bias, h, q)


def value_and_gradient(m, x, bias, a, g, grad_in):
    return _KERNELS[type(m)]["value_and_gradient"](m, x, bias, a, g, grad_in)


def add_head_gradient(m, a, g, q_sa, replace):
    return _KERNELS[type(m)]["add_head_gradient"](m, a, g, q_sa, replace)


def apply_update(m, alpha_delta, delta):
    return _KERNELS[type(m)]["apply_update"](m, alpha_delta, delta)


@overload(pre_activations, inline="always")
def _pre_activations(m, sums, beta, x):
    f = _kernel_of(m, "pre_activations")
    return None if f is None else (lambda m, sums, beta, x: f(m, sums, beta, x))


@overload(action_values, inline="always")
def _action_values(m, x, bias, h, q):
    f = _kernel_of(m, "action_values")
    return None if f is None else (lambda m, x, bias, h, q: f(m, x, bias, h, q))


@overload(value_and_gradient, inline="always")
def _value_and_gradient(m, x, bias, a, g, grad_in):
    f = _kernel_of(m, "value_and_gradient")
    return None if f is None else (lambda m, x, bias, a, g, grad_in: f(m, x, bias, a, g, grad_in))


@overload(add_head_gradient, inline="always")
def _add_head_gradient(m, a, g, q_sa, replace):
    f = _kernel_of(m, "add_head_gradient")
    return None if f is None else (lambda m, a, g, q_sa, replace: f(m, a, g, q_sa, replace))


@overload(apply_update, inline="always")
def _apply_update(m, alpha_delta, delta):
    f = _kernel_of(m, "apply_update")
    return None if f is None else (lambda m, alpha_delta, delta: f(m, alpha_delta, delta))
