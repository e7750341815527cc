"""The package as a library: typed public API (with ``py.typed``), metadata of pyproject.toml."""

import inspect
import tomllib
import typing
from pathlib import Path

import pytest

from ferl.agents import SarsaLambda
from ferl.approximators import FreeEnergyQ, NeuralNetQ
from ferl.approximators.base import load_approximator
from ferl.engine import load_kernels, run
from ferl.envs.digit_floor import DigitFloorEnv
from ferl.envs.visual_navigation import VisualNavigationEnv
from ferl.experiments.config import resolve_config
from ferl.experiments.train import load_run, train

ROOT = Path(__file__).parents[1]


def public_callables():
    """The functions of the README's API and every public method of its classes."""
    functions = [run, load_kernels, train, load_run, resolve_config, load_approximator]
    for cls in (FreeEnergyQ, NeuralNetQ, SarsaLambda, DigitFloorEnv, VisualNavigationEnv):
        for name, member in vars(cls).items():
            if inspect.isfunction(member) and (name == "__init__" or not name.startswith("_")):
                functions.append(member)
    return functions


@pytest.mark.parametrize("function", public_callables(), ids=lambda f: f.__qualname__)
def test_public_api_is_fully_annotated(function):
    hints = typing.get_type_hints(function)  # every annotation resolves
    parameters = [p for p in inspect.signature(function).parameters if p != "self"]
    assert [p for p in parameters if p not in hints] == [], function.__qualname__
    assert "return" in hints, function.__qualname__


def test_the_package_is_marked_typed():
    assert (ROOT / "src" / "ferl" / "py.typed").is_file()
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())
    assert "py.typed" in project["tool"]["setuptools"]["package-data"]["ferl"]
    classifiers = project["project"]["classifiers"]
    assert "Typing :: Typed" in classifiers
    assert f"Programming Language :: Python :: {project['project']['requires-python'][2:]}" in classifiers


def test_readme_signatures_are_the_real_ones():
    readme = (ROOT / "README.md").read_text()
    for name, obj in (("FreeEnergyQ", FreeEnergyQ), ("NeuralNetQ", NeuralNetQ), ("SarsaLambda", SarsaLambda)):
        documented = f"`{name}{signature_text(obj)}`"
        assert documented in readme, documented
    assert f"`ferl.engine.run{signature_text(run)}`" in readme


def signature_text(obj):
    """``(a, b=1, *, c)``: a signature as the README writes it, without annotations."""
    signature = inspect.signature(obj)
    bare = [p.replace(annotation=inspect.Parameter.empty) for p in signature.parameters.values()]
    return str(signature.replace(parameters=bare, return_annotation=inspect.Signature.empty))
