"""Compatibility re-export: the evaluation moved to the torch-free :mod:`sb3_ocean.evaluation` layer.

Every public name of :mod:`sb3_ocean.evaluation` is importable from here, as in 0.1.0.
"""

from sb3_ocean.evaluation import *  # noqa: F403
from sb3_ocean.evaluation import __all__  # noqa: F401
