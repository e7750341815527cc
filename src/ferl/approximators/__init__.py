"""Action-value functions: the scaled free-energy RBM (eq. 4-10), the expected-energy RBM (Elfwing et al.
2016) and the NNRL network (eq. 15) with sigmoid, SiLU or dSiLU hidden nodes (Elfwing et al. 2018).

Importing a method's module registers it (``ferl.approximators.protocol``: its kernels, and its class for
``load_approximator``); this package imports every one of them, so that any import of ``ferl.approximators``
knows them all."""

from ferl.approximators.base import ActionValueFunction, load_approximator
from ferl.approximators.expected_energy import ExpectedEnergyQ
from ferl.approximators.free_energy import FreeEnergyQ
from ferl.approximators.neural_net import NeuralNetQ

__all__ = ["ActionValueFunction", "ExpectedEnergyQ", "FreeEnergyQ", "NeuralNetQ", "load_approximator"]
