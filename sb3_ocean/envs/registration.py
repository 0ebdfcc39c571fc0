"""Namespaced, idempotent registration of the survey env ids with gymnasium."""

from __future__ import annotations

import gymnasium as gym

#: env id -> constructor kwargs. The fleet is a PettingZoo env and is not registered with gymnasium.
ENV_IDS: dict[str, dict[str, object]] = {
    "sb3_ocean/USVSampling-v0": {"setting": "single_barrier_free"},
    "sb3_ocean/USVSamplingBarrier-v0": {"setting": "single_barrier"},
}


def register_envs() -> None:
    """Register every id of :data:`ENV_IDS`; calling it again changes nothing."""
    for env_id, kwargs in ENV_IDS.items():
        if env_id in gym.registry:
            continue
        gym.register(id=env_id, entry_point="sb3_ocean.envs.usv_env:USVSamplingEnv", kwargs=dict(kwargs))
