"""NeuralNetQ, the NNRL baseline (paper section 3, eq. 15): Q(s, a) = sum_k V_ka sigma(sum_i W_ik s_i).

Checked here: values and hidden activations by hand; both gradients against eq. 15 and against central
finite differences entry by entry; initialisation variances; argument validation; save/load.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from approximator_reference import STATE_IDS, finite_difference, sigmoid, states

from ferl.approximators.base import load_approximator
from ferl.approximators.neural_net import NeuralNetQ

N, A, K = 12, 3, 4


def model(seed=1):
    m = NeuralNetQ(N, A, n_hidden=K, seed=seed)
    m.params["W"] *= 30.0  # away from the near-linear regime of the N(0, 0.001) initialisation
    return m


@pytest.mark.parametrize("s", states(), ids=STATE_IDS)
def test_values_by_hand(s):
    m = model()
    W, V = m.params["W"], m.params["V"]
    q = m.values(s)
    assert q.shape == (A,)
    for a in range(A):
        expected = 0.0
        for k in range(K):
            expected += V[k, a] * (1.0 / (1.0 + math.exp(-sum(W[i, k] * s[i] for i in range(N)))))
        assert q[a] == pytest.approx(expected, rel=1e-13, abs=1e-15)


def test_zero_state_gives_half_sum_of_output_weights():
    m = model()
    np.testing.assert_allclose(m.values(np.zeros(N)), 0.5 * m.params["V"].sum(axis=0), rtol=1e-14)


@pytest.mark.parametrize("s", states(), ids=STATE_IDS)
def test_hidden_by_hand_and_action_independent(s):
    m = model()
    h = m.hidden(s)
    np.testing.assert_allclose(h, sigmoid(s @ m.params["W"]), rtol=1e-13)
    for a in range(A):
        np.testing.assert_array_equal(m.hidden(s, a), h)


@pytest.mark.parametrize("s", states()[:2] + states()[3:], ids=["binary", "real", "ones"])
def test_gradient_against_finite_differences(s):
    m = model()
    for a in range(A):
        grad = m.gradient(s, a)
        assert set(grad) == {"W", "V"}
        for name in ("W", "V"):
            assert grad[name].shape == m.params[name].shape
            fd = finite_difference(m, s, a, name)
            np.testing.assert_allclose(grad[name], fd, rtol=1e-6, atol=1e-8, err_msg=f"{name}, a={a}")


def test_gradient_eq15():
    """dQ/dw_ik = d_k (1 - d_k) w_ka s_i and dQ/dw_ka = d_k (zero for the other outputs)."""
    m = model()
    W, V = m.params["W"], m.params["V"]
    s = states()[1]
    d = sigmoid(s @ W)
    for a in range(A):
        g = m.gradient(s, a)
        np.testing.assert_allclose(g["W"], np.outer(s, d * (1 - d) * V[:, a]), rtol=1e-13, atol=1e-16)
        expected_v = np.zeros((K, A))
        expected_v[:, a] = d
        np.testing.assert_allclose(g["V"], expected_v, rtol=1e-13)


def test_initialisation_variances():
    """Section 3: input weights N(0, 0.001), output weights N(0, 1) (variances)."""
    m = NeuralNetQ(784, 500, n_hidden=20, seed=0)
    W, V = m.params["W"], m.params["V"]
    assert W.shape == (784, 20) and V.shape == (20, 500)
    assert W.var() == pytest.approx(0.001, rel=0.06)
    assert V.var() == pytest.approx(1.0, rel=0.07)
    assert abs(W.mean()) < 5 * math.sqrt(0.001 / W.size)
    assert abs(V.mean()) < 5 * math.sqrt(1.0 / V.size)
    assert set(m.params) == {"W", "V"}
    assert m.scale == 1.0


def test_same_seed_same_params():
    a, b, c = NeuralNetQ(N, A, K, seed=3), NeuralNetQ(N, A, K, seed=3), NeuralNetQ(N, A, K, seed=4)
    for name in ("W", "V"):
        np.testing.assert_array_equal(a.params[name], b.params[name])
        assert not np.array_equal(a.params[name], c.params[name])


@pytest.mark.parametrize("bad_state", [np.zeros(N - 1), np.zeros(N + 1), np.zeros((N, 2))])
def test_wrong_state_shape(bad_state):
    m = model()
    for call in (m.values, m.hidden, lambda s: m.gradient(s, 0)):
        with pytest.raises(ValueError, match="state"):
            call(bad_state)


def test_nan_state():
    m = model()
    s = np.zeros(N)
    s[0] = np.nan
    for call in (m.values, m.hidden, lambda s: m.gradient(s, 0)):
        with pytest.raises(ValueError, match="state"):
            call(s)


@pytest.mark.parametrize("action", [-1, A, 0.0, False, "1"])
def test_bad_action(action):
    m = model()
    with pytest.raises(ValueError, match="action"):
        m.gradient(states()[0], action)
    with pytest.raises(ValueError, match="action"):
        m.hidden(states()[0], action)


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [({"n_hidden": 0}, "n_hidden"), ({"n_inputs": -1}, "n_inputs"), ({"n_actions": 1.5}, "n_actions")],
)
def test_bad_constructor_arguments(kwargs, name):
    args = {"n_inputs": N, "n_actions": A, "n_hidden": K, "seed": 0, **kwargs}
    with pytest.raises(ValueError, match=name):
        NeuralNetQ(**args)


def test_save_load_round_trip(tmp_path):
    m = model()
    path = tmp_path / "nn.npz"
    m.save(path)
    back = load_approximator(path)
    assert type(back) is NeuralNetQ
    assert (back.n_inputs, back.n_actions, back.n_hidden) == (N, A, K)
    for name in ("W", "V"):
        np.testing.assert_array_equal(back.params[name], m.params[name])
    for s in states():
        np.testing.assert_array_equal(back.values(s), m.values(s))


# ------------------------------------------------------------------------ SiLU and dSiLU hidden nodes

NEW_ACTIVATIONS = {
    "silu": lambda z: z * sigmoid(z),
    "dsilu": lambda z: sigmoid(z) * (1.0 + z * (1.0 - sigmoid(z))),
}


def model_with(activation, seed=1):
    m = NeuralNetQ(N, A, n_hidden=K, activation=activation, seed=seed)
    m.params["W"] *= 60.0  # pre-activations of order 1, where SiLU and dSiLU are far from linear
    return m


@pytest.mark.parametrize("activation", list(NEW_ACTIVATIONS))
@pytest.mark.parametrize("s", states(), ids=STATE_IDS)
def test_new_activations_forward_pass(activation, s):
    m = model_with(activation)
    assert m.activation == activation
    W, V = m.params["W"], m.params["V"]
    delta = NEW_ACTIVATIONS[activation](s @ W)
    np.testing.assert_allclose(m.hidden(s), delta, rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(m.values(s), delta @ V, rtol=1e-12, atol=1e-14)
    if activation == "silu":  # silu(0) = 0: the zero state has zero values
        np.testing.assert_array_equal(m.values(np.zeros(N)), 0.0)
    else:  # dsilu(0) = 1/2, as the sigmoid
        np.testing.assert_allclose(m.values(np.zeros(N)), 0.5 * V.sum(axis=0), rtol=1e-14)


def test_activations_differ():
    s = states()[1]
    q = {act: NeuralNetQ(N, A, K, activation=act, seed=3).values(s) for act in ("sigmoid", "silu", "dsilu")}
    assert not np.allclose(q["sigmoid"], q["silu"])
    assert not np.allclose(q["sigmoid"], q["dsilu"])
    assert not np.allclose(q["silu"], q["dsilu"])
    for act in ("silu", "dsilu"):  # the activation does not change the initialisation
        a, b = NeuralNetQ(N, A, K, activation=act, seed=3), NeuralNetQ(N, A, K, seed=3)
        for name in ("W", "V"):
            np.testing.assert_array_equal(a.params[name], b.params[name])


@pytest.mark.parametrize("activation", list(NEW_ACTIVATIONS))
@pytest.mark.parametrize("s", states()[:2] + states()[3:], ids=["binary", "real", "ones"])
def test_new_activations_gradient_against_finite_differences(activation, s):
    m = model_with(activation)
    z = s @ m.params["W"]
    assert np.any(np.abs(z) > 0.5)  # not the near-linear regime
    for a in range(A):
        grad = m.gradient(s, a)
        assert set(grad) == {"W", "V"}
        for name in ("W", "V"):
            assert grad[name].shape == m.params[name].shape
            fd = finite_difference(m, s, a, name)
            np.testing.assert_allclose(
                grad[name], fd, rtol=1e-6, atol=1e-8, err_msg=f"{activation} {name} a={a}"
            )


@pytest.mark.parametrize("activation", ["relu", "tanh", "", None, 1, True, "SiLU"])
def test_bad_activation_refused(activation):
    with pytest.raises(ValueError, match="activation"):
        NeuralNetQ(N, A, K, activation=activation, seed=0)


@pytest.mark.parametrize("activation", ["sigmoid", "silu", "dsilu"])
def test_save_load_keeps_the_activation(tmp_path, activation):
    m = model_with(activation)
    path = tmp_path / f"nn_{activation}.npz"
    m.save(path)
    back = load_approximator(path)
    assert type(back) is NeuralNetQ
    assert back.activation == activation
    for s in states():
        np.testing.assert_array_equal(back.values(s), m.values(s))
        for name, g in back.gradient(s, 1).items():
            np.testing.assert_array_equal(g, m.gradient(s, 1)[name])
