"""The paper's baseline: every vessel turns uniformly at random among the 7 heading changes."""

from __future__ import annotations

from typing import Any

import numpy as np

from sb3_ocean.envs.kinematics import N_ACTIONS
from sb3_ocean.planners.base import BasePlanner, register_planner


@register_planner
class RandomPlanner(BasePlanner):
    """Uniform random actions, blind to legality (so it may leave the box or hit barriers, as in the paper).

    Needs no env: the batch size comes from the observation. With an env the observation is checked
    against it like the other planners'. ``deterministic`` is ignored: this baseline has no greedy
    action, it is random by definition.

    :param env: the env it acts in, or None
    :param seed: seed of its own generator (None: fresh entropy)
    """

    name = "random"
    needs_env = False
    accepts_seed = True

    def __init__(self, env: Any = None, seed: int | None = None) -> None:
        super().__init__(env)
        bad = isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0
        if seed is not None and bad:
            raise ValueError(f"RandomPlanner seed must be None or an int >= 0, got {seed!r}")
        self.seed = seed
        self.rng = np.random.default_rng(seed)

    def act(self, n: int, deterministic: bool) -> np.ndarray:
        """Uniform actions 0..6, (n,).

        :param n: vessels in the observation
        :param deterministic: ignored (see the class docstring)
        """
        return self.rng.integers(N_ACTIONS, size=n)
