"""ExpectedEnergyQ: Q = -<E(s, a, h)>/Z under p(h | s, a) of an RBM (Elfwing, Uchibe & Doya 2016).

Checked here: the closed form sum_k z_k sigma(z_k) + sum_i b_i s_i + b_a against the average energy over all
2^K hidden configurations (the module's ``expected_energy_bruteforce`` and an enumeration of its own here,
written from the energy of eq. 4 with itertools), for binary and [0, 1]-valued states, every action, Z = 1
and Z = sqrt(N_s); every gradient entry against central finite differences of ``values``; the hidden
activations sigma(z); stability at large |z|; argument checks; save/load (fixed and learned Z); float32.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from approximator_reference import STATE_IDS, finite_difference, sigmoid, states

from ferl.approximators import ExpectedEnergyQ, FreeEnergyQ, load_approximator
from ferl.approximators.expected_energy import expected_energy_bruteforce

N, A, K = 12, 3, 5
PARAM_NAMES = ("W", "U", "b_state", "b_action", "b_hidden")


def model(scale=1.0, seed=1, bias_init_std=0.7, n_hidden=K, **kwargs):
    m = ExpectedEnergyQ(
        N, A, n_hidden=n_hidden, scale=scale, seed=seed, bias_init_std=bias_init_std, **kwargs
    )
    m.params["W"] *= 30.0  # larger than the N(0, 0.001) initialisation, so the state terms matter
    return m


def enumerated_expected_energy(p, s, a):
    """sum_h p(h | s, a) E(s, a, h) over all 2^K binary h, with p(h | s, a) = exp(-E) / sum_h' exp(-E')
    (the Boltzmann distribution itself, not the factorised sigma(z_k) form)."""
    W, U, bs, ba, bh = (p[k] for k in PARAM_NAMES)
    a_vec = np.eye(U.shape[0])[a]
    energies = []
    for bits in itertools.product((0.0, 1.0), repeat=W.shape[1]):
        h = np.array(bits)
        energies.append(-(s @ W @ h) - (a_vec @ U @ h) - s @ bs - a_vec @ ba - bh @ h)
    energies = np.array(energies)
    weights = np.exp(-(energies - energies.min()))
    return float(np.sum(weights * energies) / np.sum(weights))


# ---------------------------------------------------------------------------------------------- values


@pytest.mark.parametrize("scale", [1.0, "sqrt_inputs"])
@pytest.mark.parametrize("s", states(), ids=STATE_IDS)
def test_closed_form_equals_enumeration(scale, s):
    m = model(scale=scale)
    p = m.params
    assert np.all(p["b_state"] != 0) and np.all(p["b_action"] != 0) and np.all(p["b_hidden"] != 0)
    q = m.values(s)
    assert q.shape == (A,)
    z_expected = 1.0 if scale == 1.0 else math.sqrt(N)
    assert m.scale == pytest.approx(z_expected, rel=1e-15)
    for a in range(A):
        mine = enumerated_expected_energy(p, s, a)
        module = expected_energy_bruteforce(p["W"], p["U"], p["b_state"], p["b_action"], p["b_hidden"], s, a)
        assert module == pytest.approx(mine, rel=1e-11, abs=1e-11)
        assert -q[a] * z_expected == pytest.approx(mine, rel=1e-11, abs=1e-11)
        assert m.expected_energy(s, a) == pytest.approx(mine, rel=1e-11, abs=1e-11)


@pytest.mark.parametrize("n_hidden", [1, 8])
def test_enumeration_other_hidden_sizes(n_hidden):
    m = model(n_hidden=n_hidden, seed=5)
    for s in states(seed=3)[:2]:
        for a in range(A):
            assert m.expected_energy(s, a) == pytest.approx(
                enumerated_expected_energy(m.params, s, a), rel=1e-11
            )


def test_closed_form_hand_written_and_differs_from_free_energy():
    """-<E> = sum_k z_k sigma(z_k) + sum_i b_i s_i + b_a; -F adds the entropy, so -F > -<E>."""
    m = model(scale="sqrt_inputs")
    p = m.params
    fe = FreeEnergyQ(N, A, K, scale="sqrt_inputs", seed=0)
    fe.params.update({k: v.copy() for k, v in p.items()})
    for s in states():
        for a in range(A):
            z = s @ p["W"] + p["U"][a] + p["b_hidden"]
            neg_e = np.sum(z * sigmoid(z)) + s @ p["b_state"] + p["b_action"][a]
            assert m.values(s)[a] == pytest.approx(neg_e / math.sqrt(N), rel=1e-13)
            hk = sigmoid(z)
            entropy = -np.sum(hk * np.log(hk) + (1 - hk) * np.log(1 - hk))
            assert fe.values(s)[a] == pytest.approx((neg_e + entropy) / math.sqrt(N), rel=1e-11)
            assert fe.values(s)[a] > m.values(s)[a]


def test_scale_divides():
    s = states()[1]
    plain, scaled, two = model(1.0, seed=7), model("sqrt_inputs", seed=7), model(2.0, seed=7)
    for name in PARAM_NAMES:
        np.testing.assert_array_equal(plain.params[name], scaled.params[name])
    np.testing.assert_allclose(scaled.values(s), plain.values(s) / math.sqrt(N), rtol=1e-14)
    np.testing.assert_allclose(two.values(s), plain.values(s) / 2.0, rtol=1e-14)


# ------------------------------------------------------------------------------------------- gradients


@pytest.mark.parametrize("scale", [1.0, "sqrt_inputs"])
@pytest.mark.parametrize("s", states()[:2] + states()[3:], ids=["binary", "real", "ones"])
def test_gradient_against_finite_differences(scale, s):
    m = model(scale=scale)
    for a in range(A):
        grad = m.gradient(s, a)
        assert set(grad) == set(PARAM_NAMES)
        for name in PARAM_NAMES:
            assert grad[name].shape == m.params[name].shape, name
            fd = finite_difference(m, s, a, name)
            np.testing.assert_allclose(grad[name], fd, rtol=1e-6, atol=1e-8, err_msg=f"{name}, a={a}")


def test_gradient_closed_form():
    """dQ/dtheta = (1/Z) (s_i dSiLU(z_k), a_j dSiLU(z_k), s_i, a_j, dSiLU(z_k))."""
    m = model(scale="sqrt_inputs")
    p, Z = m.params, math.sqrt(N)
    s = states()[1]
    for a in range(A):
        z = s @ p["W"] + p["U"][a] + p["b_hidden"]
        sg = sigmoid(z)
        d = sg + z * sg * (1 - sg)
        onehot = np.eye(A)[a]
        g = m.gradient(s, a)
        np.testing.assert_allclose(g["W"], np.outer(s, d) / Z, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(g["U"], np.outer(onehot, d) / Z, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(g["b_state"], s / Z, rtol=1e-13)
        np.testing.assert_allclose(g["b_action"], onehot / Z, rtol=1e-13)
        np.testing.assert_allclose(g["b_hidden"], d / Z, rtol=1e-12)


@pytest.mark.parametrize("s", states(), ids=STATE_IDS)
def test_hidden_is_sigma_of_z(s):
    m = model()
    p = m.params
    for a in range(A):
        z = np.array([sum(p["W"][i, k] * s[i] for i in range(N)) + p["U"][a, k] + p["b_hidden"][k]
                      for k in range(K)])  # fmt: skip
        np.testing.assert_allclose(m.hidden(s, a), 1.0 / (1.0 + np.exp(-z)), rtol=1e-13)
    assert not np.allclose(m.hidden(states()[0], 0), m.hidden(states()[0], 1))


# ------------------------------------------------------------------------------------------- stability


@pytest.mark.parametrize("w", [100.0, -100.0, 1e4, -1e4])
def test_large_pre_activations_stay_finite(w):
    m = ExpectedEnergyQ(N, A, K, seed=0)
    m.params["W"][:] = w
    s = np.ones(N)
    q = m.values(s)
    z = s @ m.params["W"] + m.params["U"]  # (A, K): +-1200 or +-1.2e5
    assert np.all(np.isfinite(q))
    if w > 0:
        np.testing.assert_allclose(q, np.sum(z, axis=1), rtol=1e-12)  # silu(z) = z for z >> 0
    else:
        assert np.all(np.abs(q) < 1e-100)  # silu(z) -> 0 from below
    for a in range(A):
        g = m.gradient(s, a)
        for name, arr in g.items():
            assert np.all(np.isfinite(arr)), name
        h = m.hidden(s, a)
        assert np.all(np.isfinite(h)) and np.all((h == 1.0) if w > 0 else (h < 1e-100))
        np.testing.assert_allclose(g["b_hidden"], 1.0 if w > 0 else 0.0, atol=1e-100)


# ------------------------------------------------------------------------------------------- bad input


@pytest.mark.parametrize("scale", [0, -1.0, "sqrt", "", math.nan, math.inf, True, None, "SQRT_INPUTS"])
def test_bad_scale(scale):
    with pytest.raises(ValueError, match="scale"):
        ExpectedEnergyQ(N, A, K, scale=scale, seed=0)


@pytest.mark.parametrize("action", [-1, A, 1.0, True, "0", None])
def test_bad_action(action):
    m = model()
    s = states()[0]
    for call in (m.gradient, m.hidden, m.expected_energy):
        with pytest.raises(ValueError, match="action"):
            call(s, action)


@pytest.mark.parametrize("bad_state", [np.zeros(N - 1), np.zeros(N + 1), np.zeros((N, 1))])
def test_wrong_state_length(bad_state):
    m = model()
    for call in (
        m.values,
        lambda s: m.gradient(s, 0),
        lambda s: m.hidden(s, 0),
        lambda s: m.expected_energy(s, 0),
    ):
        with pytest.raises(ValueError, match="state"):
            call(bad_state)


def test_non_finite_state():
    m = model()
    s = np.zeros(N)
    s[2] = np.nan
    with pytest.raises(ValueError, match="state"):
        m.values(s)


# --------------------------------------------------------------------------------- save/load and dtype


@pytest.mark.parametrize("scale", [1.0, "sqrt_inputs", 3.5])
def test_save_load_round_trip(tmp_path, scale):
    m = model(scale=scale)
    path = tmp_path / "ee.npz"
    m.save(path)
    back = load_approximator(path)
    assert type(back) is ExpectedEnergyQ
    assert (back.n_inputs, back.n_actions, back.n_hidden) == (N, A, K)
    assert back.scale == m.scale and not back.learns_scale
    for name in PARAM_NAMES:
        np.testing.assert_array_equal(back.params[name], m.params[name])
    for s in states():
        np.testing.assert_array_equal(back.values(s), m.values(s))


def test_save_load_keeps_a_learned_scale(tmp_path):
    m = model(scale="learnable", scale_alpha=0.05)
    assert m.learns_scale and m.scale == pytest.approx(math.sqrt(N))
    m._scale[0] = 7.25  # as if learned
    path = tmp_path / "ee_learned.npz"
    m.save(path)
    back = load_approximator(path)
    assert type(back) is ExpectedEnergyQ
    assert back.learns_scale
    assert back.scale == 7.25
    assert back.scale_alpha == 0.05
    for s in states():
        np.testing.assert_array_equal(back.values(s), m.values(s))
    assert set(back.live_arrays()) == set(PARAM_NAMES) | {"scale"}


def test_float32():
    m = model(scale="sqrt_inputs")
    ref = {s.tobytes(): m.values(s) for s in states()}
    m.astype(np.float32)
    for name in PARAM_NAMES:
        assert m.params[name].dtype == np.float32
    for s in states():
        q = m.values(s)
        assert np.all(np.isfinite(q))
        np.testing.assert_allclose(q, ref[s.tobytes()], rtol=1e-5, atol=1e-5)
        g = m.gradient(s, 1)
        assert set(g) == set(PARAM_NAMES)
        assert all(np.all(np.isfinite(v)) for v in g.values())
