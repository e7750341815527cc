"""Run configuration: the paper's Table 1 settings, overrides and the errors for bad values."""

import math

import pytest

from ferl.experiments.config import derive_seeds, resolve_config


@pytest.mark.parametrize(
    ("method", "alpha", "scale"),
    [("scaled-ferl", 0.01 * 28.0, 28.0), ("ferl", 0.001, 1.0), ("nnrl", 0.001, None)],
)
def test_gridworld_table1_settings(method, alpha, scale):
    config = resolve_config("gridworld", method)
    assert config.alpha == pytest.approx(alpha)
    assert config.scale == scale
    assert (config.gamma, config.lam, config.hidden) == (0.96, 0.8, 20)
    assert (config.tau0, config.tauk) == (0.5, 0.01)


@pytest.mark.parametrize(("method", "tauk"), [("scaled-ferl", 0.01), ("ferl", 0.002), ("nnrl", 0.002)])
def test_robot_settings(method, tauk):
    config = resolve_config("robot", method, env_kwargs={"n_goals": 4})
    assert config.gamma == 0.98
    assert config.tau0 == 0.5
    assert config.tauk == tauk
    if method == "scaled-ferl":
        assert config.scale == pytest.approx(math.sqrt(6645))
        assert config.alpha == pytest.approx(0.01 * math.sqrt(6645))


def test_overrides_win_over_the_paper():
    config = resolve_config(
        "gridworld", "scaled-ferl", alpha=0.5, gamma=0.9, lam=0.5, hidden=7, scale=4.0, tau0=2, tauk=0.0005
    )
    assert (config.alpha, config.gamma, config.lam, config.hidden, config.scale) == (0.5, 0.9, 0.5, 7, 4.0)
    assert (config.tau0, config.tauk) == (2.0, 0.0005)
    # the scaled-FERL learning rate follows an overridden scale: alpha = 0.01 * Z
    assert resolve_config("gridworld", "scaled-ferl", scale=10.0).alpha == pytest.approx(0.1)


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"method": "sarsa"}, "method"),
        ({"task": "maze"}, "task"),
        ({"episodes": -5}, "episodes"),
        ({"episodes": 0}, "episodes"),
        ({"episodes": 2.5}, "episodes"),
        ({"tau0": 0.0}, "tau0"),
        ({"tau0": -1.0}, "tau0"),
        ({"tauk": -0.1}, "tauk"),
        ({"gamma": 1.5}, "gamma"),
        ({"lam": -0.1}, "lam"),
        ({"alpha": 0.0}, "alpha"),
        ({"alpha": math.nan}, "alpha"),
        ({"hidden": 0}, "hidden"),
        ({"scale": -2.0}, "scale"),
        ({"seed": -1}, "seed"),
        ({"dtype": "float16"}, "dtype"),
        ({"method": "nnrl", "scale": 3.0}, "scale"),
    ],
)
def test_bad_values_name_the_parameter(kwargs, name):
    args = {"task": "gridworld", "method": "scaled-ferl"}
    args.update(kwargs)
    with pytest.raises(ValueError, match=name):
        resolve_config(args.pop("task"), args.pop("method"), **args)


def test_derived_seeds_are_stable_and_distinct():
    assert derive_seeds(3) == derive_seeds(3)
    assert derive_seeds(3) != derive_seeds(4)
    assert len(set(derive_seeds(3))) == 3
