"""The table of methods: each learning method by name, its action-value function and its Table 1 defaults.

A method is an action-value function (one module of ``ferl.approximators``, whose compiled kernels the
learner calls through ``ferl.approximators.protocol``) plus the settings a run of it gets unless told
otherwise. ``ferl train --method``, sweeps, presets, benchmarks and reports all read this table; adding a
method is its module and one line here.

=============  ===================  ========  ============  ==========================
method         action values        Z         alpha         source
=============  ===================  ========  ============  ==========================
scaled-ferl    -F/Z (free energy)   sqrt(Ns)  0.01 * Z      the paper
ferl           -F                   1         0.001         Sallans & Hinton 2004
nnrl           sigmoid network      none      0.001         the paper, eq. 15
eerl           -<E> (expected)      1         0.001         Elfwing et al. 2016
scaled-eerl    -<E>/Z               sqrt(Ns)  0.01 * Z      (the paper's scaling)
nnrl-silu      SiLU network         none      0.001         Elfwing et al. 2018
nnrl-dsilu     dSiLU network        none      0.001         Elfwing et al. 2018
=============  ===================  ========  ============  ==========================

A task's settings that differ by method (the robot task's tauk) are the task's (``ferl.tasks``). The
approximator of a method is named by ``"module:Class"`` and loaded when a method is built, so that this
table sits at the bottom of ferl's layers with the table of tasks.

The new methods take the settings of the paper's method they are closest to (plain FERL's for ``eerl`` and
the networks, scaled FERL's for ``scaled-eerl``), so that a comparison changes one thing at a time; the
2016 and 2018 papers tuned their own settings on other tasks.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from ferl.tasks import load

FREE_ENERGY = "ferl.approximators.free_energy:FreeEnergyQ"
EXPECTED_ENERGY = "ferl.approximators.expected_energy:ExpectedEnergyQ"
NEURAL_NET = "ferl.approximators.neural_net:NeuralNetQ"


@dataclass(frozen=True)
class Method:
    """One learning method: how to build its approximator and its default settings."""

    name: str
    label: str  # for tables and legends
    approximator_ref: str  # "module:Class" of the action-value function (ferl.approximators)
    options: dict = field(default_factory=dict)  # fixed keyword arguments of the approximator
    default_scale: float | str | None = None  # Z unless given; None: the approximator has no scale
    scaled_alpha: bool = False  # alpha = 0.01 * Z (scaled FERL's rule of Table 1) rather than 0.001
    summary: str = ""

    @property
    def approximator(self) -> type:
        """The class of the method's action-value function."""
        return load(self.approximator_ref)

    @property
    def has_scale(self) -> bool:
        return self.default_scale is not None

    def default_alpha(self, scale: float | None) -> float:
        """Table 1's learning rate: 0.01 * Z for the scaled methods, 0.001 otherwise."""
        return 0.01 * scale if self.scaled_alpha else 0.001

    def make(self, n_inputs, n_actions, n_hidden, *, seed, scale=None, bias_init_std=0.0, weight_init_std,
             scale_alpha=0.0):  # fmt: skip
        """A fresh approximator of this method; ``scale_alpha > 0`` learns Z, starting at ``scale``."""
        kwargs = dict(self.options, seed=seed, weight_init_std=weight_init_std)
        if not self.has_scale:
            return self.approximator(n_inputs, n_actions, n_hidden, **kwargs)
        scale = self.default_scale if scale is None else scale
        kwargs["bias_init_std"] = bias_init_std
        if not scale_alpha:  # a fixed Z
            return self.approximator(n_inputs, n_actions, n_hidden, scale=scale, **kwargs)
        model = self.approximator(n_inputs, n_actions, n_hidden, scale="learnable", scale_alpha=scale_alpha,
                                  **kwargs)  # fmt: skip
        model.start_scale_at(scale)  # a number or a rule ("hidden_aware" starts at sqrt(N_s) * K / 20)
        return model


_TABLE = (
    Method("scaled-ferl", "scaled FERL", FREE_ENERGY, default_scale="sqrt_inputs", scaled_alpha=True,
           summary="negative free energy / sqrt(N_s) (the paper's method)"),
    Method("ferl", "FERL", FREE_ENERGY, default_scale=1.0, summary="negative free energy, Z = 1"),
    Method("nnrl", "NNRL", NEURAL_NET, options={"activation": "sigmoid"},
           summary="two-layer network, sigmoid hidden nodes (eq. 15)"),
    Method("eerl", "EERL", EXPECTED_ENERGY, default_scale=1.0,
           summary="negative expected energy of the RBM, Z = 1 (Elfwing et al. 2016)"),
    Method("scaled-eerl", "scaled EERL", EXPECTED_ENERGY, default_scale="sqrt_inputs", scaled_alpha=True,
           summary="negative expected energy / sqrt(N_s)"),
    Method("nnrl-silu", "NNRL SiLU", NEURAL_NET, options={"activation": "silu"},
           summary="two-layer network, SiLU hidden nodes (Elfwing et al. 2018)"),
    Method("nnrl-dsilu", "NNRL dSiLU", NEURAL_NET, options={"activation": "dsilu"},
           summary="two-layer network, dSiLU hidden nodes (Elfwing et al. 2018)"),
)  # fmt: skip

METHODS: dict[str, Method] = {m.name: m for m in _TABLE}
#: The paper's three methods, in its order.
PAPER_METHODS = ("scaled-ferl", "ferl", "nnrl")


def method(name: str) -> Method:
    """The method called ``name``; ``ValueError`` naming the choices otherwise."""
    try:
        return METHODS[name]
    except (KeyError, TypeError):
        raise ValueError(f"method must be one of {', '.join(METHODS)}, got {name!r}") from None


def label(name: str) -> str:
    """The display name of a method (the name itself for one not in the table)."""
    return METHODS[name].label if name in METHODS else name
