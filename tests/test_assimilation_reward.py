"""The assimilation-aware reward: value by value against batch analyses, redundancy, credit, check_env."""

from __future__ import annotations

import time
import warnings

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import sb3_ocean.envs.assimilation_reward as ar
from sb3_ocean.assimilation import SequentialAnalysis, analysis, assimilate
from sb3_ocean.envs import USVFleetEnv, USVSamplingEnv, registered_rewards
from sb3_ocean.envs.rewards import StepOutcome
from sb3_ocean.ocean.generator import GeneratorConfig

#: The homogeneous twin's static B, under which the incremental reward is exact against the batch
#: analysis; under a flow twin's hybrid B it is the verification-lattice estimate (test_ensemble.py).
STATIC = GeneratorConfig(twin="homogeneous")


def _outcome(samples: np.ndarray, refused: bool = False) -> StepOutcome:
    n = samples.size
    return StepOutcome(
        frame=int(samples["frame"][0]),
        interval_h=6.0,
        heading_change_deg=np.zeros(n),
        eta=np.zeros(n),
        refused=np.full(n, refused),
        collided=np.zeros(n, dtype=bool),
        samples=samples,
    )


def _batch(env: USVSamplingEnv | USVFleetEnv, samples: np.ndarray) -> float:
    sc = env.scenario
    return analysis(env.survey.data.pre.forecast, sc.grid, sc.truth_times_h, samples, sea=sc.sea,
                    compute_variance=False).posterior_trace


def _straight_episode(env: USVFleetEnv, seed: int) -> list[dict[str, np.ndarray]]:
    """Fly the fleet straight (refusals included) and collect each step's reward terms."""
    env.reset(seed=seed)
    terms = []
    while env.agents:
        _, rewards, *_, infos = env.step({a: 3 for a in env.agents})
        terms.append({k: np.array([infos[a]["reward_terms"][k] for a in env.possible_agents])
                      for k in infos[env.possible_agents[0]]["reward_terms"]})
        assert np.allclose([rewards[a] for a in env.possible_agents], sum(terms[-1].values()))
    return terms


def test_registered() -> None:
    assert {"assimilation", "assimilation_rmse"} <= set(registered_rewards())


@pytest.mark.parametrize("n_vessels", [1, 5])
def test_episode_variance_sum_equals_batch_analysis(n_vessels: int) -> None:
    env = USVFleetEnv(n_vessels=n_vessels, scenario_pool_size=1, reward="assimilation", generator=STATIC)
    terms = _straight_episode(env, seed=3)
    reward = env._runtime.reward
    assert isinstance(reward, ar.AssimilationReward)
    tracks = env.tracks
    start, end = _batch(env, tracks[:n_vessels]), _batch(env, tracks)
    gain = np.array([t["assimilation"] for t in terms])  # (20, n)
    assert gain.sum() * reward.norm == pytest.approx(start - end, rel=1e-9)
    assert np.all(gain > 0)
    # The per-step fleet total is the joint drop of that step's samples, by a separate joint analysis.
    sc = env.scenario
    joint = SequentialAnalysis(sc.grid, sc.truth_times_h, env.survey.data.pre.forecast, sea=sc.sea)
    joint.add(tracks[:n_vessels])
    for k in range(1, 21):
        drop = joint.add(tracks[k * n_vessels : (k + 1) * n_vessels])["variance_drop"]
        assert gain[k - 1].sum() * reward.norm == pytest.approx(drop, rel=1e-9)
    # Penalties are the paper's, unchanged: -50 exactly where a move was refused.
    obst = np.array([t["obst"] for t in terms])
    assert set(np.unique(obst)) <= {0.0, -50.0}


def test_episode_rmse_sum_equals_batch_rmse() -> None:
    env = USVFleetEnv(n_vessels=2, scenario_pool_size=1, reward="assimilation_rmse", generator=STATIC)
    terms = _straight_episode(env, seed=5)
    reward = env._runtime.reward
    tracks = env.tracks
    first = assimilate(env.scenario, tracks[:2]).analysis_rmse
    last = assimilate(env.scenario, tracks).analysis_rmse
    total = sum(t["assimilation"].sum() for t in terms)
    assert total * reward.norm == pytest.approx(first - last, abs=1e-12)
    # norm is the expected-RMSE drop of the reference sample: sigma_b - sqrt(sigma_b^2 - v_ref / N).
    assert 0 < reward.norm < reward.assimilation.sigma_b


def test_scale_is_order_one_and_reference_earns_one() -> None:
    env = USVSamplingEnv(scenario_pool_size=1, reward="assimilation", start_cells=((3.0, 3.0),),
                         generator=STATIC)
    env.reset(seed=0)
    reward = env._runtime.reward
    fresh = ar.AssimilationReward(env.config)
    fresh.reset(env.survey)
    ref = ar.reference_sample(env.survey)
    assert (ref["x"][0], ref["y"][0], ref["frame"][0]) == (24.0, 24.0, 10)
    # With only the frame-0 sample taken, 30 cells and 60 h away, the reference sample earns nearly 1.
    gain = fresh(env.survey, _outcome(ref))[0]
    assert 0.95 < gain <= 1.0 + 1e-12
    assert reward.norm == pytest.approx(fresh.norm)
    # The same sample at the box corner removes less (half its neighbourhood is outside the box).
    corner = ar.AssimilationReward(env.config)
    corner.reset(env.survey)
    far = env.survey.hypothetical_samples(np.array([[49.0, 49.0]]), 10)
    assert corner(env.survey, _outcome(far))[0] < 0.5


def test_repeated_sample_earns_less_than_a_fresh_one() -> None:
    env = USVSamplingEnv(scenario_pool_size=1, reward="assimilation", start_cells=((20.0, 25.0),),
                         start_headings_deg=(0.0,), generator=STATIC)
    env.reset(seed=0)
    survey = env.survey
    gains = {}
    for name, pos in {"repeat": (20.0, 25.0), "near": (22.0, 25.0), "far": (35.0, 25.0)}.items():
        reward = ar.AssimilationReward(env.config)
        reward.reset(survey)
        gains[name] = reward(survey, _outcome(survey.hypothetical_samples(np.array([pos]), 1)))[0]
    assert gains["repeat"] < gains["near"] < gains["far"]
    assert gains["repeat"] < 0.5 * gains["far"]


def test_two_vessels_at_one_point_share() -> None:
    env = USVFleetEnv(n_vessels=2, scenario_pool_size=1, reward="assimilation",
                      start_cells=((10.0, 10.0), (40.0, 40.0)))
    env.reset(seed=0)
    survey = env.survey
    point = np.array([[25.0, 25.0], [25.0, 25.0]])
    reward = ar.AssimilationReward(env.config)
    reward.reset(survey)
    lone = survey.hypothetical_samples(point[:1], 1)
    single = reward.analysis.candidate_variance_drops(lone)[0] / reward.norm
    both = reward(survey, _outcome(survey.hypothetical_samples(point, 1, np.arange(2))))
    assert both.sum() < 2 * single
    # Frame 1 credits vessel 1 first (rotating order): it earns the solo drop, vessel 0 the remainder.
    assert both[1] == pytest.approx(single, rel=1e-9)
    assert both[0] < 0.5 * both[1]


def test_refused_move_is_penalised_and_still_scored() -> None:
    env = USVSamplingEnv(scenario_pool_size=1, reward="assimilation", start_cells=((49.0, 25.0),),
                         start_headings_deg=(0.0,))
    env.reset(seed=0)
    _, r, _, _, info = env.step(3)  # straight east, out of the box: refused, samples in place
    assert info["refused"]
    terms = info["reward_terms"]
    assert terms["obst"] == -50.0 and terms["meas"] == 0.0 and terms["collision"] == 0.0
    assert 0 < terms["assimilation"] < 1
    assert r == pytest.approx(sum(terms.values()))


@pytest.mark.parametrize("reward", ["assimilation", "assimilation_rmse"])
def test_check_env(reward: str) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env = USVSamplingEnv(scenario_pool_size=2, reward=reward)
        gym_check_env(env, skip_render_check=True)
        sb3_check_env(USVSamplingEnv(scenario_pool_size=2, reward=reward), warn=True)


def test_bad_inputs() -> None:
    env = USVSamplingEnv(scenario_pool_size=1)
    with pytest.raises(ValueError, match="metric"):
        ar.AssimilationReward(env.config, metric="dfs")
    with pytest.raises(ValueError, match="AssimilationConfig"):
        ar.AssimilationReward(env.config, assimilation={"sigma_b": 0.2})  # type: ignore[arg-type]
    with pytest.raises(RuntimeError, match="before reset"):
        _ = ar.AssimilationReward(env.config).analysis
    # A noiseless sensor keeps the analysis' default R (a zero R would make S singular at repeats).
    assert ar.assimilation_config_for(env.config.replace(obs_error_std=0.0)).obs_error_std == 0.1
    assert ar.assimilation_config_for(env.config.replace(obs_error_std=0.2)).obs_error_std == 0.2


def test_step_cost_five_vessels() -> None:
    """Per-step cost of the reward with 5 vessels on 50 x 50 x 21 under the static B (printed, as
    docs/planners.md quotes it; bound generous for CI)."""
    env = USVFleetEnv(n_vessels=5, scenario_pool_size=1, reward="assimilation", generator=STATIC)
    env.reset(seed=0)
    reward = env._runtime.reward
    survey = env.survey
    costs = []
    while env.agents:
        t0 = time.perf_counter()
        env.step({a: 3 for a in env.agents})
        costs.append(time.perf_counter() - t0)
    print(f"assimilation reward, 5 vessels, 50x50x21: {1e3 * np.median(costs):.2f} ms/env step (median)")
    assert reward.analysis.n_obs == survey.tracks.size == 105
    assert np.median(costs) < 0.25


def test_fleet_parallel_api() -> None:
    from pettingzoo.test import parallel_api_test

    parallel_api_test(USVFleetEnv(n_vessels=2, scenario_pool_size=1, reward="assimilation"), num_cycles=25)
