"""The registry of ``ferl.approximators.protocol`` and the head traces that each method owns."""

from __future__ import annotations

import ast
from pathlib import Path

import numpy as np
import pytest

import ferl.approximators as approximators_package
from ferl.agents import SarsaLambda
from ferl.agents import traces as traces_module
from ferl.approximators import ExpectedEnergyQ, FreeEnergyQ, NeuralNetQ, protocol
from ferl.approximators.base import head_traces, load_approximator

HYPER = dict(alpha=0.01, gamma=0.9, lam=0.8, tau0=0.5, tauk=0.0)


def test_the_registry_holds_every_approximator_class_by_name():
    classes = protocol.approximator_classes()
    assert classes == {c.__name__: c for c in (FreeEnergyQ, ExpectedEnergyQ, NeuralNetQ)}
    assert protocol.approximator_class("FreeEnergyQ") is FreeEnergyQ
    assert protocol.approximator_class("RBMActionValues") is None  # the shared base is no method


def test_another_class_under_a_registered_name_is_refused():
    protocol.approximator(FreeEnergyQ)  # the same class again is fine
    other = type("FreeEnergyQ", (FreeEnergyQ,), {})
    with pytest.raises(TypeError, match="FreeEnergyQ"):
        protocol.approximator(other)
    assert protocol.approximator_class("FreeEnergyQ") is FreeEnergyQ


def test_load_approximator_finds_a_registered_class(tmp_path):
    """A class registered after the package loaded (a new method) loads back without base.py knowing it."""

    @protocol.approximator
    class ToyNetQ(NeuralNetQ):
        pass

    try:
        model = ToyNetQ(6, 3, 4, seed=1)
        model.save(tmp_path / "toy.npz")
        back = load_approximator(tmp_path / "toy.npz")
        assert type(back) is ToyNetQ
        np.testing.assert_array_equal(back.params["V"], model.params["V"])
    finally:
        protocol._APPROXIMATORS.pop("ToyNetQ")


def _imports(path: Path) -> set[str]:
    out = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module:
            out.add(node.module)
    return out


def test_approximators_import_neither_the_agents_nor_each_other_upward():
    """The approximators are below the agents (none imports ``ferl.agents``), and ``base.py`` imports none
    of the methods built on it (the registry finds them)."""
    folder = Path(approximators_package.__file__).parent
    for path in folder.glob("*.py"):
        assert not any(m.startswith("ferl.agents") for m in _imports(path)), path.name
    methods = {"ferl.approximators." + p.stem for p in folder.glob("*.py")} - {
        "ferl.approximators.base",
        "ferl.approximators.protocol",
        "ferl.approximators.activations",
        "ferl.approximators.__init__",
    }
    assert not _imports(folder / "base.py") & methods


def test_head_traces_are_views_of_two_flat_buffers():
    like = {"U": np.ones((3, 2), np.float32), "b": np.ones(3, np.float32)}
    tr = head_traces(like, {"z": np.ones(1)}, np.float32)
    assert tr.flat.shape == (9,) and tr.flat.dtype == np.float32
    assert tr.flat_f64.shape == (1,) and tr.flat_f64.dtype == np.float64
    tr.flat[:] = np.arange(9)
    np.testing.assert_array_equal(tr.views["U"], [[0, 1], [2, 3], [4, 5]])
    np.testing.assert_array_equal(tr.views["b"], [6, 7, 8])
    assert tr.views["U"].flags.c_contiguous and np.shares_memory(tr.views["z"], tr.flat_f64)


@pytest.mark.parametrize(
    ("make", "traced"),
    [
        (lambda: FreeEnergyQ(6, 3, 4, scale="learnable", seed=0), ["U", "b_action", "b_hidden", "scale"]),
        (lambda: ExpectedEnergyQ(6, 3, 4, seed=0), ["U", "b_action", "b_hidden", "scale"]),
        (lambda: NeuralNetQ(6, 3, 4, seed=0), ["V"]),
    ],
)
def test_the_learner_holds_the_buffers_of_the_method_s_own_head_traces(make, traced):
    """The kernel model carries the method's head traces, views of the learner's ``Traces.head`` (and
    ``head_f64``): the traces the learner decays and clears are those the method's kernels write."""
    approx = make()
    agent = SarsaLambda(approx, **HYPER)
    live = approx.live_head_traces()
    assert list(live.views) == traced
    assert live.flat is agent.traces.head and live.flat_f64 is agent.traces.head_f64
    model = approx.kernel_model()
    for name, view in live.views.items():
        assert any(field is view for field in model), name
        assert np.shares_memory(view, agent.traces.head if name != "scale" else agent.traces.head_f64)
        assert view.shape == (approx.params[name] if name in approx.params else approx._scale).shape
    protocol.add_head_gradient(model, 1, np.full(4, 0.5), -2.0, False)
    assert agent.traces.head.any()
    traces_module.fold(agent.traces, True)  # an episode's end clears every trace, the head's too
    assert not agent.traces.head.any() and not agent.traces.head_f64.any()


def test_gradient_uses_traces_of_its_own():
    """``gradient`` leaves the live head traces (a learner's) alone."""
    approx = FreeEnergyQ(6, 3, 4, seed=0)
    agent = SarsaLambda(approx, **HYPER)
    state = np.array([1.0, 0, 1, 0, 0, 1])
    grad = approx.gradient(state, 2)
    assert grad["U"][2].any() and not agent.traces.head.any()
