"""FreeEnergyQ: Q = -F/Z of an RBM (paper section 2.2, eq. 4-10).

Checked here: the closed form against eq. 4 written out and against brute-force enumeration of all 2^K
binary hidden vectors; the scaling Q = -F/Z (Z = 1 and Z = sqrt(N_s)); the initialisation variances of
section 3; every gradient entry against central finite differences; the hidden activations against eq. 5;
argument validation; save/load.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from approximator_reference import STATE_IDS, finite_difference, sigmoid, states

from ferl.approximators.base import load_approximator
from ferl.approximators.free_energy import FreeEnergyQ, free_energy_eq4
from ferl.approximators.neural_net import NeuralNetQ

N, A, K = 12, 3, 4
PARAM_NAMES = ("W", "U", "b_state", "b_action", "b_hidden")


def model(scale=1.0, seed=1, bias_init_std=0.7, n_hidden=K):
    m = FreeEnergyQ(N, A, n_hidden=n_hidden, scale=scale, seed=seed, bias_init_std=bias_init_std)
    # Larger input weights than the N(0, 0.001) initialisation, so the state terms matter numerically.
    m.params["W"] *= 30.0
    return m


def brute_force_free_energy(p, s, a):
    """-log sum_h exp(-E(s, a, h)) over all 2^K binary hidden vectors h, E the RBM energy with biases."""
    W, U, bs, ba, bh = (p[k] for k in PARAM_NAMES)
    a_vec = np.zeros(U.shape[0])
    a_vec[a] = 1.0
    K_ = W.shape[1]
    neg_energies = []
    for bits in itertools.product((0.0, 1.0), repeat=K_):
        h = np.array(bits)
        energy = -(s @ W @ h) - (a_vec @ U @ h) - s @ bs - a_vec @ ba - bh @ h
        neg_energies.append(-energy)
    neg_energies = np.array(neg_energies)
    m = neg_energies.max()
    return -(m + math.log(np.sum(np.exp(neg_energies - m))))


# ---------------------------------------------------------------------------------------------- values


@pytest.mark.parametrize("scale", [1.0, "sqrt_inputs", 2.5])
@pytest.mark.parametrize("s", states(), ids=STATE_IDS)
def test_closed_form_equals_eq4_and_brute_force(scale, s):
    m = model(scale=scale)
    p = m.params
    assert np.all(p["b_state"] != 0) and np.all(p["b_action"] != 0) and np.all(p["b_hidden"] != 0)
    q = m.values(s)
    assert q.shape == (A,)
    for a in range(A):
        f_closed = -q[a] * m.scale
        f_eq4 = free_energy_eq4(p["W"], p["U"], p["b_state"], p["b_action"], p["b_hidden"], s, a)
        f_brute = brute_force_free_energy(p, s, a)
        assert f_closed == pytest.approx(f_eq4, rel=1e-12, abs=1e-12)
        assert f_closed == pytest.approx(f_brute, rel=1e-12, abs=1e-12)
        assert m.free_energy(s, a) == pytest.approx(f_brute, rel=1e-12, abs=1e-12)


@pytest.mark.parametrize("n_hidden", [1, 8])
def test_brute_force_other_hidden_sizes(n_hidden):
    m = model(n_hidden=n_hidden, seed=5)
    for s in states(seed=3)[:2]:
        for a in range(A):
            assert m.free_energy(s, a) == pytest.approx(brute_force_free_energy(m.params, s, a), rel=1e-12)


def test_closed_form_hand_written():
    """-F = sum_i b_i s_i + b_a + sum_k log(1 + exp(z_k)), z = s W + u_a + b_hidden."""
    m = model()
    p = m.params
    s = states()[1]
    for a in range(A):
        z = s @ p["W"] + p["U"][a] + p["b_hidden"]
        neg_f = s @ p["b_state"] + p["b_action"][a] + np.sum(np.log1p(np.exp(z)))
        assert m.values(s)[a] == pytest.approx(neg_f, rel=1e-13)


def test_scale_divides_negative_free_energy():
    s = states()[0]
    plain = model(scale=1.0, seed=7)
    scaled = model(scale="sqrt_inputs", seed=7)
    two = model(scale=2.0, seed=7)
    assert scaled.scale == pytest.approx(math.sqrt(N), rel=1e-15)
    assert plain.scale == 1.0
    for name in PARAM_NAMES:  # the scale does not change the initialisation
        np.testing.assert_array_equal(plain.params[name], scaled.params[name])
    np.testing.assert_allclose(scaled.values(s), plain.values(s) / math.sqrt(N), rtol=1e-14)
    np.testing.assert_allclose(two.values(s), plain.values(s) / 2.0, rtol=1e-14)
    for a in range(A):  # F itself is unscaled
        assert scaled.free_energy(s, a) == pytest.approx(plain.free_energy(s, a), rel=1e-13)


def test_sqrt_inputs_on_the_digit_floor_size():
    assert FreeEnergyQ(784, 4, seed=0, scale="sqrt_inputs").scale == pytest.approx(28.0, rel=1e-15)


def test_extreme_inputs_stay_finite():
    """The softplus must not overflow for large |z| (a naive log(1 + exp(z)) gives inf)."""
    m = FreeEnergyQ(N, A, K, seed=0)
    m.params["W"][:] = 100.0
    s = np.ones(N)
    q = m.values(s)
    assert np.all(np.isfinite(q))
    z = s @ m.params["W"] + m.params["U"]  # (A, K), about 1200
    np.testing.assert_allclose(q, np.sum(z, axis=1), rtol=1e-12)
    m.params["W"][:] = -100.0
    q = m.values(s)
    assert np.all(np.isfinite(q)) and np.all(q >= 0.0) and np.all(q < 1e-12)


# -------------------------------------------------------------------------------------- initialisation


def test_initialisation_variances():
    """Section 3: W ~ N(0, 0.001) and U ~ N(0, 1) (variances); biases 0 by default."""
    m = FreeEnergyQ(784, 500, n_hidden=20, seed=0)
    W, U = m.params["W"], m.params["U"]
    assert W.shape == (784, 20) and U.shape == (500, 20)
    # sample variance of n normal draws has relative standard deviation sqrt(2/n): 1.1% for W, 1.4% for U
    assert W.var() == pytest.approx(0.001, rel=0.06)
    assert U.var() == pytest.approx(1.0, rel=0.07)
    assert abs(W.mean()) < 5 * math.sqrt(0.001 / W.size)
    assert abs(U.mean()) < 5 * math.sqrt(1.0 / U.size)
    for name, size in (("b_state", 784), ("b_action", 500), ("b_hidden", 20)):
        assert m.params[name].shape == (size,)
        np.testing.assert_array_equal(m.params[name], 0.0)
    for arr in m.params.values():
        assert arr.dtype == np.float64


@pytest.mark.parametrize("cls", [FreeEnergyQ, NeuralNetQ])
def test_weight_init_std_reads_the_paper_either_way(cls):
    """Default: the paper's 0.001 as a variance, drawn exactly as before the parameter existed (the same
    numbers: rng.normal(0, sqrt(0.001))); weight_init_std=0.001 reads it as the standard deviation, from
    the same draws (so W scales by exactly that ratio) and leaves the other parameters as they were."""
    default = cls(784, 4, 20, seed=3)
    expected = np.random.default_rng(3).normal(0.0, math.sqrt(0.001), (784, 20))
    np.testing.assert_array_equal(default.params["W"], expected)
    np.testing.assert_array_equal(
        cls(784, 4, 20, seed=3, weight_init_std=math.sqrt(0.001)).params["W"], expected
    )
    narrow = cls(784, 4, 20, seed=3, weight_init_std=0.001)
    np.testing.assert_allclose(narrow.params["W"], expected * (0.001 / math.sqrt(0.001)), rtol=1e-12)
    assert narrow.params["W"].std() == pytest.approx(0.001, rel=0.05)
    for name in default.params.keys() - {"W"}:
        np.testing.assert_array_equal(narrow.params[name], default.params[name], err_msg=name)


@pytest.mark.parametrize("cls", [FreeEnergyQ, NeuralNetQ])
@pytest.mark.parametrize("value", [-0.001, "0.001", True, math.nan])
def test_weight_init_std_is_checked(cls, value):
    with pytest.raises(ValueError, match="weight_init_std must be (a number|finite)"):
        cls(N, A, K, seed=0, weight_init_std=value)


def test_bias_init_std():
    m = FreeEnergyQ(784, 500, n_hidden=20, seed=0, bias_init_std=0.5)
    allb = np.concatenate([m.params["b_state"], m.params["b_action"], m.params["b_hidden"]])
    assert allb.std() == pytest.approx(0.5, rel=0.08)
    assert np.all(allb != 0)


def test_same_seed_same_params_different_seed_differs():
    a = FreeEnergyQ(N, A, K, seed=11, bias_init_std=0.1)
    b = FreeEnergyQ(N, A, K, seed=11, bias_init_std=0.1)
    c = FreeEnergyQ(N, A, K, seed=12, bias_init_std=0.1)
    for name in PARAM_NAMES:
        np.testing.assert_array_equal(a.params[name], b.params[name])
    assert not np.array_equal(a.params["W"], c.params["W"])
    assert not np.array_equal(a.params["U"], c.params["U"])


# ------------------------------------------------------------------------------------------- gradients


@pytest.mark.parametrize("scale", [1.0, "sqrt_inputs"])
@pytest.mark.parametrize("s", states()[:2], ids=STATE_IDS[:2])
def test_gradient_against_finite_differences(scale, s):
    m = model(scale=scale)
    for a in range(A):
        grad = m.gradient(s, a)
        assert set(grad) == set(PARAM_NAMES)
        for name in PARAM_NAMES:
            assert grad[name].shape == m.params[name].shape, name
            fd = finite_difference(m, s, a, name)
            np.testing.assert_allclose(grad[name], fd, rtol=1e-6, atol=1e-8, err_msg=f"{name}, a={a}")


def test_gradient_closed_form_eq10():
    """dQ/dtheta = (1/Z) (s_i h_k, a_j h_k, s_i, a_j, h_k), eq. 9-10."""
    m = model(scale="sqrt_inputs")
    p, Z = m.params, math.sqrt(N)
    s = states()[1]
    for a in range(A):
        h = sigmoid(s @ p["W"] + p["U"][a] + p["b_hidden"])
        onehot = np.eye(A)[a]
        g = m.gradient(s, a)
        np.testing.assert_allclose(g["W"], np.outer(s, h) / Z, rtol=1e-13, atol=1e-15)
        np.testing.assert_allclose(g["U"], np.outer(onehot, h) / Z, rtol=1e-13, atol=1e-15)
        np.testing.assert_allclose(g["b_state"], s / Z, rtol=1e-13)
        np.testing.assert_allclose(g["b_action"], onehot / Z, rtol=1e-13)
        np.testing.assert_allclose(g["b_hidden"], h / Z, rtol=1e-13)


@pytest.mark.parametrize("s", states(), ids=STATE_IDS)
def test_hidden_activations_eq5(s):
    m = model()
    p = m.params
    for a in range(A):
        z = np.zeros(K)
        for k in range(K):
            z[k] = sum(p["W"][i, k] * s[i] for i in range(N)) + p["U"][a, k] + p["b_hidden"][k]
        expected = 1.0 / (1.0 + np.exp(-z))
        h = m.hidden(s, a)
        assert h.shape == (K,)
        np.testing.assert_allclose(h, expected, rtol=1e-13)


def test_hidden_depends_on_action():
    m = model()
    s = states()[0]
    assert not np.allclose(m.hidden(s, 0), m.hidden(s, 1))


# ------------------------------------------------------------------------------------------- bad input


@pytest.mark.parametrize(
    "bad_state",
    [np.zeros(N - 1), np.zeros(N + 1), np.zeros((N, 1)), np.zeros((2, N))],
    ids=["short", "long", "column", "2d"],
)
def test_wrong_state_shape(bad_state):
    m = model()
    for call in (
        m.values,
        lambda s: m.gradient(s, 0),
        lambda s: m.hidden(s, 0),
        lambda s: m.free_energy(s, 0),
    ):
        with pytest.raises(ValueError, match="state"):
            call(bad_state)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_state(bad):
    m = model()
    s = np.zeros(N)
    s[3] = bad
    for call in (m.values, lambda s: m.gradient(s, 0), lambda s: m.hidden(s, 0)):
        with pytest.raises(ValueError, match="state"):
            call(s)


@pytest.mark.parametrize("action", [-1, A, 100, 1.0, True, "0", None])
def test_bad_action(action):
    m = model()
    s = states()[0]
    for call in (m.gradient, m.hidden, m.free_energy):
        with pytest.raises(ValueError, match="action"):
            call(s, action)


def test_numpy_integer_action_accepted():
    m = model()
    s = states()[0]
    assert m.free_energy(s, np.int64(2)) == pytest.approx(m.free_energy(s, 2))


@pytest.mark.parametrize("scale", [0, 0.0, -1.0, "sqrt", "", float("nan"), float("inf"), True, None])
def test_bad_scale(scale):
    with pytest.raises(ValueError, match="scale"):
        FreeEnergyQ(N, A, K, scale=scale, seed=0)


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"n_hidden": 0}, "n_hidden"),
        ({"n_hidden": -3}, "n_hidden"),
        ({"n_hidden": 2.0}, "n_hidden"),
        ({"n_inputs": 0}, "n_inputs"),
        ({"n_actions": 0}, "n_actions"),
        ({"n_actions": True}, "n_actions"),
        ({"bias_init_std": -0.1}, "bias_init_std"),
        ({"bias_init_std": float("nan")}, "bias_init_std"),
    ],
)
def test_bad_constructor_arguments(kwargs, name):
    args = {"n_inputs": N, "n_actions": A, "n_hidden": K, "seed": 0, **kwargs}
    with pytest.raises(ValueError, match=name):
        FreeEnergyQ(**args)


# ------------------------------------------------------------------------------------------- save/load


@pytest.mark.parametrize("scale", [1.0, "sqrt_inputs"])
def test_save_load_round_trip(tmp_path, scale):
    m = model(scale=scale)
    path = tmp_path / "fe.npz"
    m.save(path)
    assert path.exists() and not (tmp_path / "fe.npz.tmp").exists()
    back = load_approximator(path)
    assert type(back) is FreeEnergyQ
    assert (back.n_inputs, back.n_actions, back.n_hidden) == (N, A, K)
    assert back.scale == m.scale
    for name in PARAM_NAMES:
        np.testing.assert_array_equal(back.params[name], m.params[name])
    for s in states():
        np.testing.assert_array_equal(back.values(s), m.values(s))


def test_load_missing_file(tmp_path):
    path = tmp_path / "nope.npz"
    with pytest.raises(ValueError, match="nope.npz"):
        load_approximator(path)


def test_load_garbage_file(tmp_path):
    path = tmp_path / "garbage.npz"
    path.write_bytes(b"this is not a parameter file" * 20)
    with pytest.raises(ValueError, match="garbage.npz"):
        load_approximator(path)


def test_load_foreign_npz(tmp_path):
    path = tmp_path / "foreign.npz"
    np.savez(path, x=np.zeros(3))
    with pytest.raises(ValueError, match="foreign.npz"):
        load_approximator(path)


def test_load_wrong_shape(tmp_path):
    path = tmp_path / "shape.npz"
    m = model()
    m.params["W"] = np.zeros((N + 1, K))
    m.save(path)
    with pytest.raises(ValueError, match="shape.npz"):
        load_approximator(path)


def test_load_truncated_file(tmp_path):
    path = tmp_path / "truncated.npz"
    model().save(path)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(ValueError, match="truncated.npz"):
        load_approximator(path)


def test_load_corrupted_file(tmp_path):
    path = tmp_path / "corrupt.npz"
    model().save(path)
    data = bytearray(path.read_bytes())
    data[200] ^= 0xFF  # inside the stored __meta__ member: the zip CRC check fails on reading it
    path.write_bytes(bytes(data))
    with pytest.raises(ValueError, match="corrupt.npz"):
        load_approximator(path)


def test_load_dispatches_on_class(tmp_path):
    path = tmp_path / "nn.npz"
    NeuralNetQ(N, A, K, seed=0).save(path)
    assert type(load_approximator(path)) is NeuralNetQ


def test_initial_negative_free_energy_is_about_16_on_the_digit_floor():
    """Section 4: "in the gridworld task, the magnitude of the initial negative free-energy is about 16 with
    20 hidden nodes, about 80 with 100 hidden nodes" (unscaled, zero biases as here)."""
    import gymnasium as gym

    import ferl  # noqa: F401

    env = gym.make("ferl/DigitFloor-v0")
    obs, _ = env.reset(seed=0)
    for n_hidden, paper in ((20, 16.0), (100, 80.0)):
        values = [FreeEnergyQ(784, 4, n_hidden, seed=s).values(obs).mean() for s in range(20)]
        assert np.mean(values) == pytest.approx(paper, rel=0.1), n_hidden


@pytest.mark.parametrize("cls", [FreeEnergyQ, NeuralNetQ])
def test_gradient_leaves_the_parameters_as_they_were(cls):
    q = cls(30, 4, 6, seed=3)
    before = {k: (v, v.copy()) for k, v in q.params.items()}
    s = np.zeros(30)
    s[[2, 7, 11]] = 1.0
    grad = q.gradient(s, 1)
    for k, (array, values) in before.items():
        assert q.params[k] is array and np.array_equal(array, values), k  # the same live arrays, unchanged
        assert grad[k].shape == array.shape
