"""excavator_dynamics: a hydraulic excavator after Šalinić, Bošković, Nikolić (2014), and its ROS 2 node.

The dynamics (this package's model, integrators, simulator, soil) never import ROS.
"""
from .config import ConfigError
from .model import ExcavatorModel, load_model

__all__ = ['ConfigError', 'ExcavatorModel', 'load_model']
