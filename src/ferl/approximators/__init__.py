"""Action-value functions: the scaled free-energy RBM (eq. 4-10), the expected-energy RBM (Elfwing et al.
2016) and the NNRL network (eq. 15) with sigmoid, SiLU or dSiLU hidden nodes (Elfwing et al. 2018)."""

from ferl.approximators.base import ActionValueFunction, load_approximator
from ferl.approximators.expected_energy import ExpectedEnergyQ
from ferl.approximators.free_energy import FreeEnergyQ
from ferl.approximators.neural_net import NeuralNetQ

__all__ = ["ActionValueFunction", "ExpectedEnergyQ", "FreeEnergyQ", "NeuralNetQ", "load_approximator"]
