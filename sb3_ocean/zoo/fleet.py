"""Fleet settings: one env id per (number of vessels, barrier), trained as an SB3 VecEnv with a slot per
vessel, and played by ``sb3-ocean enjoy`` the same way."""

from __future__ import annotations

from typing import Any

import numpy as np
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper

from sb3_ocean.registry import PaperSetting, fleet_settings

#: The paper's dual and five-vessel settings (Sec. 4.1), env id -> setting, from
#: :data:`sb3_ocean.registry.PAPER_SETTINGS`. Their ids are registered with gymnasium by
#: :func:`sb3_ocean.envs.register_envs` (so that rl_zoo3 accepts them as ``--env``).
FLEET_SETTINGS: dict[str, PaperSetting] = fleet_settings()


def make_fleet_env(env_id: str, n_envs: int = 1, seed: int | None = None, **env_kwargs: Any) -> VecEnv:
    """The SB3 VecEnv of a fleet setting: ``n_envs`` fleets, one slot per vessel.

    :param env_id: a key of :data:`FLEET_SETTINGS`
    :param n_envs: number of independent fleets (VecEnv slots = ``n_envs * n_vessels``)
    :param seed: seed of the first fleet (the others get ``seed + i``), ``None`` for a random one
    :param env_kwargs: ``make_fleet_vec_env`` arguments (as ``--env-kwargs``): SurveyConfig fields to
        change, or ``setting`` to replace the id's scenario setting
    :return: the VecEnv
    :raises ValueError: for an id that is not a fleet setting
    """
    if env_id not in FLEET_SETTINGS:
        raise ValueError(f"env_id must be one of the fleet settings {sorted(FLEET_SETTINGS)}, got {env_id!r}")
    fleet = FLEET_SETTINGS[env_id]
    from sb3_ocean.common.vec_env import make_fleet_vec_env

    if "n_vessels" in env_kwargs:
        raise ValueError(
            f"n_vessels is set by the fleet id ({env_id}: {fleet.n_vessels} vessels), not by env kwargs; "
            f"allowed ids: {sorted(FLEET_SETTINGS)}"
        )

    kwargs = {"setting": fleet.setting, **env_kwargs}
    return make_fleet_vec_env(fleet.n_vessels, n_envs=n_envs, seed=seed, **kwargs)


class FleetEpisodeReport(VecEnvWrapper):
    """Print each vessel's episode return while enjoying a fleet.

    rl_zoo3's enjoy prints episodes only when it plays one env slot; a fleet has one per vessel.
    """

    def __init__(self, venv: VecEnv, n_vessels: int) -> None:
        super().__init__(venv)
        self.n_vessels = n_vessels
        self._returns = np.zeros(venv.num_envs)

    def reset(self) -> Any:
        self._returns[:] = 0.0
        return self.venv.reset()

    def step_wait(self) -> Any:
        obs, rewards, dones, infos = self.venv.step_wait()
        self._returns += rewards
        for slot in np.flatnonzero(dones):
            fleet, vessel = divmod(int(slot), self.n_vessels)
            print(f"Fleet {fleet} vessel {vessel}: episode reward {self._returns[slot]:.2f}")
            self._returns[slot] = 0.0
        return obs, rewards, dones, infos
