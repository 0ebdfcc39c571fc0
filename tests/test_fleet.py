"""The fleet: PettingZoo API, shared core with the single env, collision penalty, SB3 VecEnv training."""

from __future__ import annotations

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test

from sb3_ocean.envs import USVFleetEnv, USVSamplingEnv
from sb3_ocean.envs.config import paper_grid
from sb3_ocean.ocean.samples import SAMPLE_DTYPE
from sb3_ocean.ocean.scenario import Scenario


def make_scenario(seed: int) -> Scenario:
    grid = paper_grid()
    ny, nx = grid.shape
    yy, xx = np.mgrid[0:ny, 0:nx]
    t = np.arange(21)[:, None, None]
    truth = 27.0 + 0.5 * np.sin(xx / 5.0 - t / 6.0 + seed) * np.cos(yy / 7.0 + t / 5.0)
    background = truth[::2] + 0.05 * np.random.default_rng(seed).standard_normal((11, ny, nx))
    sea = np.ones((ny, nx), dtype=bool)
    return Scenario(grid=grid, truth=truth, background=background, sea=sea, barrier=~sea)


@pytest.fixture(scope="module")
def scenarios() -> list[Scenario]:
    return [make_scenario(0), make_scenario(1)]


@pytest.mark.parametrize("n", [1, 2, 5])
def test_parallel_api(scenarios, n):
    env = USVFleetEnv(scenarios=scenarios, n_vessels=n)
    parallel_api_test(env, num_cycles=25)


@pytest.mark.parametrize("setting", ["dual_barrier", "five_barrier_free", "five_barrier"])
def test_paper_fleet_settings_run(scenarios, setting):
    env = USVFleetEnv(scenarios=scenarios, setting=setting)
    obs, _ = env.reset(seed=0)
    n = env.config.n_vessels
    assert len(obs) == n and all(o.shape == (48 + 2 * (n - 1),) for o in obs.values())
    for _ in range(20):
        obs, _, terms, truncs, infos = env.step({a: 3 for a in env.agents})
    assert all(terms.values()) and not any(truncs.values()) and env.agents == []
    tracks = infos["usv_0"]["tracks"]
    assert tracks.dtype == SAMPLE_DTYPE and tracks.shape == (21 * n,)
    np.testing.assert_array_equal(tracks["vessel"], np.tile(np.arange(n), 21))
    np.testing.assert_array_equal(tracks["frame"], np.repeat(np.arange(21), n))


def test_one_vessel_fleet_equals_the_single_env(scenarios):
    cfg = dict(scenarios=scenarios, start_cells=None, obs_error_std=0.2)
    single = USVSamplingEnv(**cfg)
    fleet = USVFleetEnv(**cfg, n_vessels=1)
    o1, _ = single.reset(seed=4)
    o2, _ = fleet.reset(seed=4)
    np.testing.assert_array_equal(o1, o2["usv_0"])
    rng = np.random.default_rng(0)
    for _ in range(20):
        a = int(rng.integers(7))
        o1, r1, _, _, i1 = single.step(a)
        o2, r2, _, _, i2 = fleet.step({"usv_0": a})
        np.testing.assert_array_equal(o1, o2["usv_0"])
        assert r1 == r2["usv_0"] and i1["sample"] == i2["usv_0"]["sample"]
    np.testing.assert_array_equal(single.tracks, fleet.tracks)


def test_collision_penalty(scenarios):
    # 7 cells apart, heading at each other: after one step 3 cells apart, inside the 6-cell safety distance.
    env = USVFleetEnv(
        scenarios=scenarios,
        n_vessels=2,
        start_cells=((10.0, 10.0), (10.0, 17.0)),
        start_headings_deg=(90.0, 270.0),
        safety_distance_cells=6.0,
    )
    env.reset(seed=0)
    _, rewards, _, _, infos = env.step({"usv_0": 3, "usv_1": 3})
    for a in ("usv_0", "usv_1"):
        assert infos[a]["collided"] and infos[a]["reward_terms"]["collision"] == -50.0
        terms = infos[a]["reward_terms"]
        assert rewards[a] == pytest.approx(terms["grad"] + terms["obst"] + terms["meas"] - 50.0)
    s0, s1 = infos["usv_0"]["sample"], infos["usv_1"]["sample"]
    assert (s0["y"], s1["y"]) == (pytest.approx(15.0), pytest.approx(12.0))
    # Turning away (both east): 3 cells apart still, so still penalised; a larger gap is not.
    env = USVFleetEnv(
        scenarios=scenarios,
        n_vessels=2,
        start_cells=((10.0, 10.0), (10.0, 17.0)),
        start_headings_deg=(0.0, 0.0),
        safety_distance_cells=6.0,
    )
    env.reset(seed=0)
    _, _, _, _, infos = env.step({"usv_0": 3, "usv_1": 3})
    assert not infos["usv_0"]["collided"] and infos["usv_0"]["reward_terms"]["collision"] == 0.0


def test_other_vessels_relative_positions(scenarios):
    env = USVFleetEnv(scenarios=scenarios, n_vessels=3, start_cells=((5.0, 5.0), (20.0, 5.0), (5.0, 40.0)))
    obs, _ = env.reset(seed=0)
    np.testing.assert_allclose(obs["usv_0"][48:], [15 / 49, 0.0, 0.0, 35 / 49], atol=1e-6)
    np.testing.assert_allclose(obs["usv_1"][48:], [-15 / 49, 0.0, -15 / 49, 35 / 49], atol=1e-6)


def test_fleet_that_cannot_fit(scenarios):
    with pytest.raises(ValueError, match="n_vessels=5: the fleet cannot fit"):
        USVFleetEnv(scenarios=scenarios, n_vessels=5, safety_distance_cells=40.0)
    with pytest.raises(ValueError, match="closer than safety_distance_cells"):
        USVFleetEnv(scenarios=scenarios, n_vessels=2, start_cells=((5.0, 5.0), (6.0, 5.0)))


def test_random_starts_keep_the_safety_distance(scenarios):
    env = USVFleetEnv(scenarios=scenarios, n_vessels=5, safety_distance_cells=8.0)
    for seed in range(10):
        env.reset(seed=seed)
        pos = env.survey.pos
        d = np.hypot(*(pos[:, None, :] - pos[None, :, :]).transpose(2, 0, 1))
        assert d[~np.eye(5, dtype=bool)].min() >= 8.0


def test_bad_actions(scenarios):
    env = USVFleetEnv(scenarios=scenarios, n_vessels=2)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="missing"):
        env.step({"usv_0": 1})
    with pytest.raises(ValueError, match="usv_1"):
        env.step({"usv_0": 1, "usv_1": 9})


def test_fleet_vec_env_slots_and_seeding(scenarios):
    from sb3_ocean.common.vec_env import make_fleet_vec_env

    vec = make_fleet_vec_env(2, n_envs=2, seed=3, scenarios=scenarios)
    assert vec.num_envs == 4
    first = vec.reset()
    assert first.shape == (4, 50)
    vec.seed(3)
    np.testing.assert_array_equal(vec.reset(), first)
    for _ in range(20):
        _, rewards, dones, infos = vec.step(np.full(4, 3))
    assert dones.all() and rewards.shape == (4,)
    assert infos[0]["terminal_observation"].shape == (50,)
    assert infos[0]["tracks"].shape == (42,)
    with pytest.raises(ValueError, match="n_envs"):
        make_fleet_vec_env(2, n_envs=0, scenarios=scenarios)


def test_dqn_learns_500_steps_on_a_two_vessel_fleet(scenarios):
    import torch
    from stable_baselines3 import DQN

    from sb3_ocean.common.vec_env import make_fleet_vec_env

    torch.set_num_threads(1)
    vec = make_fleet_vec_env(2, seed=0, scenarios=scenarios)
    model = DQN(
        "MlpPolicy", vec, learning_starts=100, buffer_size=1000, seed=0, policy_kwargs={"net_arch": [32]}
    )
    model.learn(500)
    assert model.num_timesteps >= 500
    assert model.replay_buffer.size() > 0


def test_fleet_vec_env_answers_config_for_every_slot():
    from sb3_ocean.common.vec_env import make_fleet_vec_env

    vec = make_fleet_vec_env(2, n_envs=2)
    configs = vec.get_attr("config")
    assert len(configs) == vec.num_envs == 4
    assert all(c.n_vessels == 2 for c in configs)
    assert len(vec.get_attr("config", [1])) == 1
    vec.close()
