"""SB3 vector env over a survey fleet: one slot per vessel, so one policy trains every vessel.

This lives in ``common/`` (not ``envs/``) because it builds an SB3 VecEnv; ``envs/`` stays free of SB3
and torch. SuperSuit turns the PettingZoo fleet into a vector env whose slots are the vessels
(``pettingzoo_env_to_vec_env_v1``) and stacks ``n_envs`` copies of it (``concat_vec_envs_v1``), so any
SB3 off-policy algorithm trains the fleet with shared parameters.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper
from stable_baselines3.common.vec_env.base_vec_env import VecEnvObs, VecEnvStepReturn

from sb3_ocean.envs.config import SurveyConfig
from sb3_ocean.envs.fleet import USVFleetEnv
from sb3_ocean.ocean.scenario import Scenario


class FleetVecEnv(VecEnvWrapper):
    """SuperSuit's SB3 wrapper plus SB3's seeding contract (``seed()`` applies at the next ``reset()``).

    SuperSuit's ``SB3VecEnvWrapper.seed`` calls a ``seed`` its inner ``ConcatVecEnv`` does not have, so
    ``DQN(..., seed=0)`` would fail on it; here the seed is kept and handed to the inner
    ``reset(seed=...)``, which seeds fleet copy c with ``seed + c``.

    :param venv: the ``SB3VecEnvWrapper`` from ``concat_vec_envs_v1(..., base_class="stable_baselines3")``
    :param config: the fleet's survey configuration, answered for ``get_attr("config")`` (SuperSuit's
        vector env cannot reach its copies' attributes)
    """

    def __init__(self, venv: VecEnv, config: SurveyConfig | None = None) -> None:
        super().__init__(venv)
        self.config = config
        self._pending_seed: int | None = None

    def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
        """Attributes of the slots; ``render_mode`` comes from the fleet (SuperSuit has no per-slot one).

        :param attr_name: attribute name
        :param indices: slots (ignored for ``render_mode``)
        :return: one value per slot
        """
        if attr_name == "render_mode":
            return [getattr(self.venv, "render_mode", None)] * self.venv.num_envs
        if attr_name == "config" and self.config is not None:
            return [self.config] * len(list(self._get_indices(indices)))
        return self.venv.get_attr(attr_name, indices)

    def seed(self, seed: int | None = None) -> list[int | None]:  # type: ignore[override]
        """Seed the next reset: fleet copy c gets ``seed + c``.

        :param seed: the seed, or None to leave the generators as they are
        """
        self._pending_seed = seed
        n_copies = self.num_envs
        return [None if seed is None else seed + i for i in range(n_copies)]

    def reset(self) -> VecEnvObs:
        """Reset every fleet copy (seeded if :meth:`seed` was called since the last reset)."""
        inner: Any = self.venv
        if self._pending_seed is None:
            obs = inner.reset()
        else:
            obs, inner.reset_infos = inner.venv.reset(seed=self._pending_seed)
            self._pending_seed = None
        self.reset_infos = list(inner.reset_infos)
        return obs

    def step_wait(self) -> VecEnvStepReturn:
        """Step every slot (SuperSuit resets a fleet copy when its episode ends)."""
        obs, rewards, dones, infos = self.venv.step_wait()
        return obs, np.asarray(rewards, dtype=np.float32), dones, infos


def make_fleet_vec_env(
    n_vessels: int,
    config: SurveyConfig | None = None,
    *,
    n_envs: int = 1,
    seed: int | None = None,
    setting: str | None = None,
    scenarios: Sequence[Scenario] | None = None,
    **overrides: Any,
) -> VecEnv:
    """An SB3 VecEnv with ``n_vessels * n_envs`` slots: vessel v of fleet copy c is slot ``c * n + v``.

    Every copy draws its own scenarios from the same pool; all vessels of a copy end their episode
    together (after 20 steps) and are reset together.

    :param n_vessels: vessels per fleet (the paper: 1, 2, 5)
    :param config: full configuration (its ``n_vessels`` is replaced), exclusive with ``setting``
    :param n_envs: fleet copies stepped side by side
    :param seed: seed of the copies' generators (copy c gets ``seed + c``), None to leave them unseeded
    :param setting: setting name or YAML path, exclusive with ``config``
    :param scenarios: user scenarios, or None for the generator pool
    :param overrides: other SurveyConfig fields to change
    :return: the VecEnv (:class:`FleetVecEnv` around SuperSuit's ``SB3VecEnvWrapper``)
    """
    import supersuit

    if isinstance(n_envs, bool) or not isinstance(n_envs, int) or n_envs < 1:
        raise ValueError(f"n_envs must be an int >= 1, got {n_envs!r}")
    fleet = USVFleetEnv(config, setting=setting, scenarios=scenarios, n_vessels=n_vessels, **overrides)
    vec = supersuit.pettingzoo_env_to_vec_env_v1(fleet)
    vec_env = FleetVecEnv(
        supersuit.concat_vec_envs_v1(vec, n_envs, num_cpus=0, base_class="stable_baselines3"),
        config=fleet.config,
    )
    if seed is not None:
        vec_env.seed(seed)
    return vec_env
