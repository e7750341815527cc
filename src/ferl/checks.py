"""The one home of ferl's argument checks: a number within bounds, a count of episodes.

Every public entry point (``resolve_config``, ``SarsaLambda``, the approximators, ``ferl.engine.run``)
checks its numbers with :func:`number`, so a bad value gets the same message wherever it is given:
``"<name> must be a number, got ..."``, ``"... must be finite ..."``, ``"... must be an integer ..."`` or
the bounds it missed.
"""

from __future__ import annotations

import math

import numpy as np


def _bounds(low, high, low_open):
    if math.isinf(high) and not math.isinf(low):
        return f"a number {'>' if low_open else '>='} {low}"
    return f"in {'(' if low_open else '['}{low}, {high}]"


def number(name, value, *, low=-math.inf, high=math.inf, low_open=False, integer=False):
    """``value`` as a float (an int with ``integer``), or ``ValueError`` naming ``name`` and what is wrong.

    Booleans are refused, infinities and NaN too; with ``integer`` a float must have an integral value.
    ``low_open`` makes the lower bound exclusive.
    """
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise ValueError(f"{name} must be a number, got {value!r}")
    if not isinstance(value, int | np.integer) and not math.isfinite(value):
        raise ValueError(f"{name} must be finite, got {value!r}")
    if integer and value != int(value):
        raise ValueError(f"{name} must be an integer, got {value!r}")
    too_low = value <= low if low_open else value < low
    if too_low or value > high:
        raise ValueError(f"{name} must be {_bounds(low, high, low_open)}, got {value!r}")
    return int(value) if integer else float(value)


def positive_int(name, value) -> int:
    """An integer >= 1 given as an int (a float is refused: a size or count, not a measured value)."""
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1:
        raise ValueError(f"{name} must be a positive integer, got {value!r}")
    return int(value)


def episode_count(value) -> int:
    """A number of episodes to run: an int >= 0."""
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 0:
        raise ValueError(f"n_episodes must be an integer >= 0, got {value!r}")
    return int(value)
