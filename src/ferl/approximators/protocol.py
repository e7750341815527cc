"""The compiled interface between an action-value function and the learner: five operations per method.

``ferl.agents.sarsa.sarsa_step`` learns with any action-value function without knowing which one it runs.
Each function's module defines a *kernel model*, a ``NamedTuple`` of its small live arrays (the input
weights and their traces are the learner's ``Traces.layer``, see ``ferl.agents.traces``), and registers
five compiled kernels for it with :func:`register`:

``pre_activations(m, sums, beta, x) -> bias``
    The hidden pre-activations ``x`` (K,) of a state from the row sums of its active input rows
    (``traces.input_sums``: true sum ``sums[j] + beta * sums[M + j]``); returns the action-independent
    term of Q that the input rows carry besides (the RBM's state-bias term ``sum_i b_i s_i``, or 0).
``action_values(m, x, bias, h, q)``
    Q(s, a) for every action into ``q``; ``h`` is K float64 scratch.
``value_and_gradient(m, x, bias, a, g, grad_in) -> Q(s, a)``
    Q(s, a) and the factors of its gradient: ``g`` (K,) those of the head parameters (read back by
    ``add_head_gradient``), ``grad_in`` (M,) those of an input row, dQ/dlayer[i, :M] = s_i * grad_in.
``add_head_gradient(m, tr, a, g, q_sa)``
    e <- e + dQ(s, a)/dtheta for the head parameters (their dense traces in ``tr``), or e <- dQ/dtheta
    for replacing traces (``traces.is_replacing``).
``apply_update(m, tr, alpha_delta, delta)``
    theta <- theta + alpha * delta * e for the head parameters (eq. 1 / 7).

The learner calls the generic functions below; Numba resolves them at compile time from the type of ``m``
(each kernel model class is its own Numba type), so every method gets its own machine code and no
run-time switch. Without the JIT (``NUMBA_DISABLE_JIT=1``) they dispatch on ``type(m)`` in Python. The
choice of method by name is ``ferl.methods``; this module only knows the kernels.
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


def add_head_gradient(m, tr, a, g, q_sa):
    return _KERNELS[type(m)]["add_head_gradient"](m, tr, a, g, q_sa)


def apply_update(m, tr, alpha_delta, delta):
    return _KERNELS[type(m)]["apply_update"](m, tr, alpha_delta, delta)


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
def _add_head_gradient(m, tr, a, g, q_sa):
    f = _kernel_of(m, "add_head_gradient")
    return None if f is None else (lambda m, tr, a, g, q_sa: f(m, tr, a, g, q_sa))


@overload(apply_update, inline="always")
def _apply_update(m, tr, alpha_delta, delta):
    f = _kernel_of(m, "apply_update")
    return None if f is None else (lambda m, tr, alpha_delta, delta: f(m, tr, alpha_delta, delta))
