"""sb3-ocean: Stable-Baselines3 algorithms and environments for planning ocean survey paths.

Importing the package registers the environment ids ``sb3_ocean/USVSampling-v0`` and
``sb3_ocean/USVSamplingBarrier-v0`` with gymnasium, and the four fleet ids (``sb3_ocean/USVFleet2-v0``,
... ``sb3_ocean/USVFleet5Barrier-v0``), which ``make_fleet_env`` builds (``gym.make`` refuses them).
The algorithms are imported on first access (``from sb3_ocean import D3RQN``), so that users of the
ocean, assimilation and env layers alone do not pay for torch.
"""

from __future__ import annotations

import importlib
from pathlib import Path
from typing import TYPE_CHECKING, Any

from sb3_ocean import envs as _envs  # noqa: F401  (registers the env ids)
from sb3_ocean.registry import ALGORITHMS

if TYPE_CHECKING:
    from sb3_ocean.d3qn import D3QN
    from sb3_ocean.d3rqn import D3RQN
    from sb3_ocean.drqn import DRQN

__version__ = (Path(__file__).parent / "version.txt").read_text(encoding="utf-8").strip()

_ALGORITHMS = {spec.class_name: spec.module for spec in ALGORITHMS.values() if spec.ours}

__all__ = ["D3QN", "D3RQN", "DRQN", "__version__"]


def __getattr__(name: str) -> Any:
    if name in _ALGORITHMS:
        value = getattr(importlib.import_module(_ALGORITHMS[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'sb3_ocean' has no attribute {name!r}")
