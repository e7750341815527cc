"""ferl: scaled free-energy based reinforcement learning.

A reference implementation of Elfwing, Uchibe & Doya (2013), "Scaled free-energy based
reinforcement learning for robust and efficient learning in high-dimensional state spaces",
Front. Neurorobot. 7:3. Importing ``ferl`` registers its Gymnasium environments.
"""

from importlib.metadata import PackageNotFoundError, version

from ferl.envs import register_envs

try:
    __version__ = version("ferl")
except PackageNotFoundError:  # running from a source tree that was not installed
    __version__ = "0.0.0+unknown"

register_envs()

__all__ = ["__version__"]
