"""The scalar activations of ferl.approximators.activations: exp_neg, sigmoid, softplus, SiLU, dSiLU.

Checked here: each against its NumPy / math formula written out independently; dsilu = silu' and
dsilu_derivative = dsilu' by central finite differences; sigmoid and softplus finite and exact at +-700
(where a naive formula overflows); exp_neg against math.exp(-t) to rtol 1e-15 over a wide range.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from ferl.approximators.activations import dsilu, dsilu_derivative, exp_neg, sigmoid, silu, softplus

ZS = np.concatenate([np.linspace(-12.0, 12.0, 97), [-30.0, -3.3, -1e-3, 0.0, 1e-3, 0.7, 4.1, 30.0]])


def np_sigmoid(z):
    return 1.0 / (1.0 + math.exp(-z)) if z >= 0 else math.exp(z) / (1.0 + math.exp(z))


def np_silu(z):
    return z * np_sigmoid(z)


def np_dsilu(z):
    s = np_sigmoid(z)
    return s * (1.0 + z * (1.0 - s))


def np_dsilu_derivative(z):
    s = np_sigmoid(z)
    return s * (1.0 - s) * (2.0 + z * (1.0 - 2.0 * s))


@pytest.mark.parametrize(
    ("f", "reference"),
    [(sigmoid, np_sigmoid), (silu, np_silu), (dsilu, np_dsilu), (dsilu_derivative, np_dsilu_derivative)],
    ids=["sigmoid", "silu", "dsilu", "dsilu_derivative"],
)
def test_against_formulas(f, reference):
    for z in ZS:
        assert f(float(z)) == pytest.approx(reference(float(z)), rel=1e-13, abs=1e-300), z


def test_softplus_against_formula():
    for z in ZS:
        z = float(z)
        assert softplus(z) == pytest.approx(float(np.logaddexp(0.0, z)), rel=1e-13, abs=1e-300), z


def test_dsilu_equals_silu_derivative_hand_form():
    """dSiLU = d/dz (z sigma(z)) = sigma + z sigma (1 - sigma), written out by the product rule."""
    for z in ZS:
        z = float(z)
        s = 1.0 / (1.0 + np.exp(-z))
        assert dsilu(z) == pytest.approx(s + z * s * (1.0 - s), rel=1e-12, abs=1e-300)


def central(f, z, eps=1e-5):
    return (f(z + eps) - f(z - eps)) / (2.0 * eps)


@pytest.mark.parametrize(
    ("f", "df"),
    [(silu, dsilu), (dsilu, dsilu_derivative), (softplus, sigmoid)],
    ids=["silu'=dsilu", "dsilu'=dsilu_derivative", "softplus'=sigmoid"],
)
def test_derivatives_by_finite_differences(f, df):
    for z in ZS:
        z = float(z)
        assert df(z) == pytest.approx(central(f, z), rel=1e-7, abs=1e-9), z


def test_known_values():
    assert sigmoid(0.0) == 0.5
    assert silu(0.0) == 0.0
    assert dsilu(0.0) == 0.5
    assert dsilu_derivative(0.0) == 0.5  # 1/4 * 2
    assert softplus(0.0) == pytest.approx(math.log(2.0), rel=1e-15)
    # dSiLU peaks at z ~ 2.3994 at about 1.0998 (Elfwing et al. 2018), where its derivative is 0
    zmax = 2.399357280515467
    assert abs(dsilu_derivative(zmax)) < 1e-12
    assert dsilu(zmax) == pytest.approx(1.0998, abs=1e-4)


@pytest.mark.parametrize("z", [700.0, -700.0, 1e4, -1e4, 745.0, -745.0])
def test_stable_at_large_arguments(z):
    s, sp = sigmoid(z), softplus(z)
    assert math.isfinite(s) and math.isfinite(sp)
    if z > 0:
        assert s == 1.0
        assert sp == z  # log1p(e^-z) is below half an ulp of z
        assert silu(z) == z
        assert dsilu(z) == 1.0
        assert dsilu_derivative(z) == 0.0
    else:
        assert 0.0 <= s < 1e-300
        assert 0.0 <= sp < 1e-300
        assert silu(z) <= 0.0 and math.isfinite(silu(z)) and abs(silu(z)) < 1e-290
        assert math.isfinite(dsilu(z)) and abs(dsilu(z)) < 1e-290
        assert math.isfinite(dsilu_derivative(z)) and abs(dsilu_derivative(z)) < 1e-290
    if abs(z) == 700.0:
        expected = math.exp(-700.0)
        if z < 0:
            assert s == pytest.approx(expected, rel=1e-14)
            assert sp == pytest.approx(expected, rel=1e-14)


def test_exp_neg_against_math_exp():
    t = np.concatenate(
        [np.linspace(0.0, 700.0, 20011), np.geomspace(1e-12, 700.0, 2001), [0.5 * math.log(2)]]
    )
    for x in t:
        x = float(x)
        assert exp_neg(x) == pytest.approx(math.exp(-x), rel=1e-15, abs=0.0), x
    assert exp_neg(0.0) == 1.0


def test_exp_neg_far_tail_and_nan():
    assert 0.0 <= exp_neg(800.0) < 1e-300  # capped at 708: tiny, finite, non-negative
    assert exp_neg(1e308) >= 0.0 and exp_neg(1e308) < 1e-300
    assert math.isnan(exp_neg(math.nan))
