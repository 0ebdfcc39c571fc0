"""sb3-ocean: Stable-Baselines3 algorithms and environments for planning ocean survey paths.

Importing the package registers the environment ids ``sb3_ocean/USVSampling-v0`` and
``sb3_ocean/USVSamplingBarrier-v0`` with gymnasium.
"""

from pathlib import Path

from sb3_ocean import envs as _envs  # noqa: F401  (registers the env ids)
from sb3_ocean.d3qn import D3QN
from sb3_ocean.d3rqn import D3RQN
from sb3_ocean.drqn import DRQN

__version__ = (Path(__file__).parent / "version.txt").read_text(encoding="utf-8").strip()

__all__ = ["D3QN", "D3RQN", "DRQN", "__version__"]
