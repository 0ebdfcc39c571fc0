"""Property-based tests (hypothesis): random env configurations and action sequences never break an
invariant of the survey. 300 cases here (hypothesis profile ``ci``); ``python benchmarks/fuzz_env.py
--examples 10000`` runs the same properties at scale (profile ``fuzz``).

Invariants per step: the observation lies in its space, the reward is finite, the episode ends after
exactly 20 steps; every sample lies in the box and off blocked cells, at 6-hour frames in order, with
the lon/lat its fractional cell index gives; the tracks are what the assimilation reads (it accepts
them and returns a finite analysis).
"""

from __future__ import annotations

import os

import numpy as np
import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from sb3_ocean.envs import USVFleetEnv, USVSamplingEnv  # noqa: E402
from sb3_ocean.ocean.samples import check_samples  # noqa: E402

settings.register_profile("ci", max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
settings.register_profile(
    "fuzz",
    max_examples=int(os.environ.get("SB3_OCEAN_FUZZ_EXAMPLES", "10000")),
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))

SETTINGS = ("single_barrier_free", "single_barrier")
FLEET_SETTINGS = ("dual_barrier_free", "dual_barrier")


def env_kwargs() -> st.SearchStrategy[dict]:
    return st.fixed_dictionaries(
        {
            "season": st.sampled_from(("spring", "summer", "autumn", "winter")),
            "speed_cells": st.floats(1.0, 8.0),
            "sensor_radius_cells": st.floats(2.0, 15.0),
            "sensor_angle_deg": st.floats(30.0, 360.0),
            "obs_error_std": st.floats(0.0, 0.5),
            "scenario_pool_size": st.just(2),
        }
    )


def check_tracks(tracks: np.ndarray, survey, n_vessels: int) -> None:
    check_samples(tracks)
    grid, blocked = survey.data.scenario.grid, survey.data.blocked
    ny, nx = grid.shape
    assert len(tracks) == (survey.frame + 1) * n_vessels
    assert np.all(np.diff(tracks["frame"]) >= 0)
    np.testing.assert_array_equal(tracks["time_h"], 6.0 * tracks["frame"])
    assert np.all((tracks["x"] >= 0) & (tracks["x"] <= nx - 1) & (tracks["y"] >= 0) & (tracks["y"] <= ny - 1))
    assert not blocked[np.rint(tracks["y"]).astype(int), np.rint(tracks["x"]).astype(int)].any()
    np.testing.assert_allclose(tracks["lon"], np.interp(tracks["x"], np.arange(nx), grid.lon), atol=1e-9)
    np.testing.assert_allclose(tracks["lat"], np.interp(tracks["y"], np.arange(ny), grid.lat), atol=1e-9)
    assert np.isfinite(tracks["value"]).all() and np.isfinite(tracks["background"]).all()


@given(
    setting=st.sampled_from(SETTINGS),
    kwargs=env_kwargs(),
    seed=st.integers(0, 2**31 - 1),
    actions=st.lists(st.integers(0, 6), min_size=20, max_size=20),
)
def test_single_vessel_invariants(setting: str, kwargs: dict, seed: int, actions: list[int]) -> None:
    env = USVSamplingEnv(setting=setting, **kwargs)
    obs, _ = env.reset(seed=seed)
    assert env.observation_space.contains(obs)
    for k, action in enumerate(actions):
        obs, reward, terminated, truncated, info = env.step(action)
        assert env.observation_space.contains(obs), f"step {k}"
        assert np.isfinite(reward)
        assert terminated == (k == 19) and not truncated
        check_tracks(env.tracks, env.survey, 1)
        if terminated:
            np.testing.assert_array_equal(info["tracks"], env.tracks)
    env.close()


@given(
    setting=st.sampled_from(FLEET_SETTINGS),
    kwargs=env_kwargs(),
    seed=st.integers(0, 2**31 - 1),
    actions=st.lists(st.tuples(st.integers(0, 6), st.integers(0, 6)), min_size=20, max_size=20),
)
@settings(max_examples=max(1, settings().max_examples // 2))
def test_fleet_invariants(setting: str, kwargs: dict, seed: int, actions: list[tuple[int, int]]) -> None:
    from sb3_ocean.assimilation.metrics import assimilate

    env = USVFleetEnv(setting=setting, **kwargs)
    observations, _ = env.reset(seed=seed)
    for agent, obs in observations.items():
        assert env.observation_space(agent).contains(obs)
    for k, pair in enumerate(actions):
        observations, rewards, terminations, truncations, _ = env.step(
            dict(zip(env.possible_agents, pair, strict=True))
        )
        for agent in env.possible_agents:
            assert env.observation_space(agent).contains(observations[agent])
            assert np.isfinite(rewards[agent])
            assert terminations[agent] == (k == 19) and not truncations[agent]
        check_tracks(env.tracks, env.survey, 2)
    scores = assimilate(env.survey.data.scenario, env.tracks)
    assert np.isfinite(scores.analysis_rmse) and scores.analysis_rmse > 0
    env.close()
