"""Action-value functions: the scaled free-energy RBM (eq. 4-10) and the NNRL network (eq. 15)."""

from ferl.approximators.base import ActionValueFunction, load_approximator
from ferl.approximators.free_energy import FreeEnergyQ
from ferl.approximators.neural_net import NeuralNetQ

__all__ = ["ActionValueFunction", "FreeEnergyQ", "NeuralNetQ", "load_approximator"]
