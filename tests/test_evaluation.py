"""evaluate_assimilation and AssimilationEvalCallback: scores value by value, determinism, fleets,
recurrent state threading, bad inputs, and the callback inside a tiny DQN learn()."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from stable_baselines3.common.vec_env import DummyVecEnv

from sb3_ocean.assimilation import assimilate, rmse
from sb3_ocean.envs import USVSamplingEnv, default_config
from sb3_ocean.envs.assimilation_reward import assimilation_config_for
from sb3_ocean.envs.survey import obs_layout
from sb3_ocean.evaluation import (
    METRICS,
    AssimilationEvaluation,
    AssimilationEvaluator,
    MetricSummary,
    ScenarioScore,
    episode_seed,
    eval_scenarios,
    evaluate_assimilation,
)
from sb3_ocean.ocean.generator import scenario_seed
from sb3_ocean.ocean.grid import Grid
from sb3_ocean.ocean.preprocessing import interpolate_frames
from sb3_ocean.ocean.scenario import TRUTH_FRAMES, Scenario

th.set_num_threads(1)
LAYOUT = obs_layout(TRUTH_FRAMES, 1)


class UniformPolicy:
    """The paper's random baseline, written here so these tests do not depend on sb3_ocean.planners."""

    def __init__(self, seed: int = 0) -> None:
        self.rng = np.random.default_rng(seed)
        self.batch_shapes: list[tuple[int, ...]] = []

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        obs = np.asarray(observation)
        self.batch_shapes.append(obs.shape)
        return self.rng.integers(7, size=obs.shape[0]), state


class GreedyEtaPolicy:
    """Deterministic: the legal move with the largest eta ahead (reads only the observation)."""

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        obs = np.asarray(observation)
        eta = obs[:, LAYOUT["eta_ahead"]] + 10.0 * obs[:, LAYOUT["legal"]]
        return eta.argmax(axis=1), state


class StatefulPolicy:
    """Counts steps in its state; records every (state, episode_start) it is given."""

    def __init__(self) -> None:
        self.calls: list[tuple[object, np.ndarray]] = []

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        self.calls.append((state, np.asarray(episode_start).copy()))
        n = np.asarray(observation).shape[0]
        count = 0 if state is None or np.any(episode_start) else state
        return np.full(n, 3), count + 1


@pytest.fixture(scope="module")
def winter3() -> list[Scenario]:
    return eval_scenarios("winter", 3)


def test_rows_match_assimilate_value_by_value(winter3):
    result = evaluate_assimilation(UniformPolicy(), winter3, keep_tracks=True)
    assert len(result) == 3 and result.tracks is not None
    for i, (row, tracks) in enumerate(zip(result.rows, result.tracks, strict=True)):
        scenario = winter3[i]
        # The evaluator's B is the twin's (hybrid for the default paper twin), R the sensor noise.
        ref = assimilate(scenario, tracks, assimilation_config_for(default_config()))
        xb = interpolate_frames(scenario.background, scenario.background_times_h, scenario.truth_times_h)
        assert row.background_rmse == pytest.approx(rmse(xb, scenario.truth, scenario.sea), rel=1e-12)
        assert row.analysis_rmse == ref.analysis_rmse
        assert row.analysis_rmse_last == ref.analysis_rmse_last
        assert row.reduction_percent == pytest.approx(
            100 * (row.background_rmse - row.analysis_rmse) / row.background_rmse, rel=1e-12
        )
        assert row.trace_ratio == ref.trace_ratio and 0 < row.trace_ratio < 1
        assert row.dfs == ref.dfs and 0 < row.dfs < 21
        assert row.n_samples == 21 == tracks.size
        assert row.scenario_seed == scenario_seed("eval", "winter", i)
        # The tracks are what the env sampled: truth + noise, so innovations are not all zero.
        assert np.all(np.isfinite(tracks["value"])) and np.std(tracks["value"] - tracks["background"]) > 0


def test_summary_mean_std_sem_by_hand(winter3):
    result = evaluate_assimilation(UniformPolicy(), winter3)
    for m in METRICS:
        values = np.array([getattr(r, m) for r in result.rows], dtype=float)
        s = result.summary[m]
        assert s.n == 3
        assert s.mean == pytest.approx(values.mean(), rel=1e-12, abs=1e-15)
        assert s.std == pytest.approx(values.std(ddof=1), rel=1e-12, abs=1e-15)
        assert s.sem == pytest.approx(values.std(ddof=1) / math.sqrt(3), rel=1e-12, abs=1e-15)
    assert MetricSummary.of([2.0]) == MetricSummary(mean=2.0, std=0.0, sem=0.0, n=1)


def test_same_scenarios_same_numbers_and_prefix_stable(winter3):
    a = evaluate_assimilation(GreedyEtaPolicy(), winter3)
    b = evaluate_assimilation(GreedyEtaPolicy(), winter3)
    assert a.rows == b.rows
    # The default eval stream gives the same scenarios, and scenario i's episode does not depend on
    # how many are evaluated.
    c = evaluate_assimilation(GreedyEtaPolicy(), season="winter", n_scenarios=2)
    assert c.rows == a.rows[:2]
    # Another seed changes the sensor noise (and random starts), hence the analysis.
    d = evaluate_assimilation(GreedyEtaPolicy(), winter3, seed=1)
    assert [r.background_rmse for r in d.rows] == [r.background_rmse for r in a.rows]
    assert all(x.analysis_rmse != y.analysis_rmse for x, y in zip(a.rows, d.rows, strict=True))
    assert episode_seed(0, 1) != episode_seed(1, 0) != episode_seed(0, 0)


def test_illegal_moves_and_return_counted(winter3):
    # Heading east from x = 40 at 5 cells a step: step 1 reaches x = 45, every later move would pass
    # x = 49 and is refused (eq. 12), so 19 refusals of -50 each.
    config = default_config(start_cells=((40.0, 25.0),), start_headings_deg=(0.0,))

    class Straight:
        def predict(self, observation, state=None, episode_start=None, deterministic=True):
            return np.array([3]), state

    result = evaluate_assimilation(Straight(), winter3[:1], config=config, keep_tracks=True)
    row = result.rows[0]
    assert row.illegal_moves == 19 and row.collisions == 0
    assert result.tracks is not None
    assert np.all(result.tracks[0]["x"][1:] == 45.0)
    # Return by replaying the same episode by hand in a fresh env with the same seed.
    env = USVSamplingEnv(config.replace(split="eval", scenario_pool_size=1), scenarios=winter3[:1])
    env.reset(seed=episode_seed(0, 0), options={"scenario_index": 0})
    total = sum(env.step(3)[1] for _ in range(20))
    assert row.episode_return == pytest.approx(total, rel=1e-12)
    assert np.array_equal(env.tracks, result.tracks[0])
    # The moves are recorded as taken, and one action throughout is flagged.
    assert row.actions == "3" * 20 and row.one_action
    assert result.distinct_paths == 1 and result.one_action_share == 1.0


def test_refused_moves_counted_as_the_env_counts_them(winter3):
    """Per episode, the evaluation's refused moves equal the env's ``info["refused"]`` count, and the
    move string is the sequence of actions the policy returned."""
    config = default_config(start_cells=((45.0, 45.0),), start_headings_deg=(45.0,))
    result = evaluate_assimilation(UniformPolicy(seed=3), winter3, config=config)
    replay = UniformPolicy(seed=3)
    env = USVSamplingEnv(config.replace(split="eval", scenario_pool_size=3), scenarios=winter3)
    for i, row in enumerate(result.rows):
        obs, _ = env.reset(seed=episode_seed(0, i), options={"scenario_index": i})
        refused, moves = 0, []
        for _ in range(20):
            action = int(replay.predict(obs[None])[0][0])
            obs, _, _, _, info = env.step(action)
            refused += info["refused"]
            moves.append(str(action))
        assert row.illegal_moves == refused and row.actions == "".join(moves)
    assert sum(r.illegal_moves for r in result.rows) > 0  # the corner start makes the count non-trivial
    assert result.distinct_paths == 3 and result.one_action_share == 0.0


def test_fleet_moves_one_string_per_vessel(winter3):
    result = evaluate_assimilation(UniformPolicy(), winter3[:1], setting="dual_barrier")
    parts = result.rows[0].actions.split("/")
    assert len(parts) == 2 and all(len(p) == 20 and set(p) <= set("0123456") for p in parts)


def test_identical_scores_flags_a_collapsed_pair(winter3):
    """Two policies that take the same moves everywhere are flagged together; a third that reads the
    field is not."""
    from sb3_ocean.evaluation import identical_scores

    class Constant:
        def predict(self, observation, state=None, episode_start=None, deterministic=True):
            return np.array([6]), state

    evaluator = AssimilationEvaluator(winter3)
    evaluations = evaluator.evaluate_many({"a": Constant(), "greedy": GreedyEtaPolicy(), "b": Constant()})
    assert identical_scores(evaluations) == [("a", "b")]
    assert evaluations["greedy"].distinct_paths > 1 and evaluations["a"].one_action_share == 1.0
    with pytest.raises(ValueError, match="metric"):
        identical_scores(evaluations, metric="speed")


def test_fleet_predict_sees_the_whole_fleet_batch(winter3):
    policy = UniformPolicy()
    result = evaluate_assimilation(policy, winter3[:2], setting="dual_barrier")
    obs_dim = obs_layout(TRUTH_FRAMES, 2)["others"].stop
    assert set(policy.batch_shapes) == {(2, obs_dim)}
    assert len(policy.batch_shapes) == 2 * 20
    assert all(r.n_vessels == 2 and r.n_samples == 42 for r in result.rows)
    five = evaluate_assimilation(UniformPolicy(), winter3[:1], setting="five_barrier")
    assert five.rows[0].n_samples == 105
    # More samples leave less prior variance than one vessel's 21.
    single = evaluate_assimilation(UniformPolicy(), winter3[:1])
    assert five.rows[0].trace_ratio < single.rows[0].trace_ratio


def test_recurrent_state_and_episode_start_threaded(winter3):
    policy = StatefulPolicy()
    evaluate_assimilation(policy, winter3[:2])
    assert len(policy.calls) == 40
    for episode in (policy.calls[:20], policy.calls[20:]):
        assert episode[0][1].tolist() == [True]
        assert all(start.tolist() == [False] for _, start in episode[1:])
        # The state handed back is the one returned by the previous call: 1, 2, ..., 19.
        assert [s for s, _ in episode[1:]] == list(range(1, 20))


def test_sb3_models_evaluate_deterministically(winter3):
    from stable_baselines3 import DQN

    from sb3_ocean.drqn import DRQN

    env = USVSamplingEnv(scenarios=winter3)
    for cls in (DQN, DRQN):
        model = cls("MlpPolicy", env, buffer_size=100, learning_starts=10, seed=0)
        a = evaluate_assimilation(model, winter3[:2])
        b = evaluate_assimilation(model, winter3[:2])
        assert a.rows == b.rows


def test_explicit_scenarios_with_land_give_finite_scores(winter3):
    base = winter3[0]
    sea = base.sea.copy()
    sea[30:40, 10:20] = False  # an island
    island = dataclasses.replace(base, sea=sea, barrier=~sea, seed=None)
    result = evaluate_assimilation(UniformPolicy(), [island])
    row = result.rows[0]
    assert row.scenario_seed is None
    assert all(math.isfinite(getattr(row, m)) for m in METRICS)


def test_dataframe_and_records(winter3):
    result = evaluate_assimilation(UniformPolicy(), winter3[:2])
    records = result.to_records()
    assert json.loads(json.dumps(records)) == records
    df = result.to_dataframe()
    assert list(df.columns) == [f.name for f in dataclasses.fields(ScenarioScore)]
    assert df["analysis_rmse"].tolist() == [r.analysis_rmse for r in result.rows]


def test_bad_inputs_name_the_argument(winter3):
    with pytest.raises(ValueError, match="scenarios is empty"):
        evaluate_assimilation(UniformPolicy(), [])
    with pytest.raises(ValueError, match="n_scenarios"):
        evaluate_assimilation(UniformPolicy(), n_scenarios=0)
    with pytest.raises(ValueError, match="n_scenarios"):
        evaluate_assimilation(UniformPolicy(), n_scenarios=-3)
    with pytest.raises(ValueError, match=r"scenarios\[1\]"):
        evaluate_assimilation(UniformPolicy(), [winter3[0], "winter"])
    with pytest.raises(ValueError, match="season"):
        evaluate_assimilation(UniformPolicy(), season="monsoon", n_scenarios=1)
    with pytest.raises(ValueError, match="model_or_planner"):
        evaluate_assimilation("no_such_planner", winter3[:1])
    with pytest.raises(ValueError, match="model_or_planner"):
        evaluate_assimilation(42, winter3[:1])
    with pytest.raises(ValueError, match="seed"):
        evaluate_assimilation(UniformPolicy(), winter3[:1], seed=-1)
    # Scenarios on another grid than the first: one env, one grid.
    s = winter3[0]
    shifted = Grid(lon=s.grid.lon + 0.1, lat=s.grid.lat)
    other = dataclasses.replace(s, grid=shifted)
    with pytest.raises(ValueError, match="different grid"):
        evaluate_assimilation(UniformPolicy(), [s, other])
    # Truth frames that are not the survey's 21 six-hourly ones (times disagree with the sampling).
    times = np.arange(21) * 6.0
    times[5] += 1.0
    uneven = dataclasses.replace(s, truth_times_h=times)
    with pytest.raises(ValueError, match="6 h apart"):
        evaluate_assimilation(UniformPolicy(), [uneven])


def test_samples_on_another_grid_or_time_are_rejected_by_the_assimilation(winter3):
    result = evaluate_assimilation(UniformPolicy(), winter3[:1], keep_tracks=True)
    assert result.tracks is not None
    tracks = result.tracks[0].copy()
    s = winter3[0]
    moved = dataclasses.replace(s, grid=Grid(lon=s.grid.lon + 0.5, lat=s.grid.lat))
    with pytest.raises(ValueError, match="different grids"):
        assimilate(moved, tracks)
    tracks["time_h"] += 1.0
    with pytest.raises(ValueError, match="time_h"):
        assimilate(s, tracks)


def test_nan_never_reaches_a_score():
    values = dict.fromkeys(METRICS, 0.1)
    row = ScenarioScore(scenario_index=0, season="winter", scenario_seed=0, n_vessels=1,
                        **{**values, "illegal_moves": 0, "collisions": 0, "n_samples": 21})
    with pytest.raises(ValueError, match="analysis_rmse"):
        dataclasses.replace(row, analysis_rmse=float("nan"))
    with pytest.raises(ValueError, match="rows"):
        AssimilationEvaluation(rows=())
    with pytest.raises(ValueError, match="finite"):
        MetricSummary.of([1.0, float("inf")])


def test_evaluator_reused_across_policies(winter3):
    evaluator = AssimilationEvaluator(winter3[:2])
    a = evaluator.evaluate(GreedyEtaPolicy())
    b = evaluator.evaluate(UniformPolicy())
    c = evaluator.evaluate(GreedyEtaPolicy())
    assert a.rows == c.rows and a.rows != b.rows
    assert set(a.timings_s) == {"scenarios", "episodes", "assimilation"}


def test_evaluate_many_equals_one_policy_at_a_time(winter3):
    """Scenario-major evaluation gives every policy the rows and tracks it gets alone (the default paper
    twin's hybrid B: the members are drawn once per scenario and reused, not redrawn per policy)."""
    evaluator = AssimilationEvaluator(winter3[:2])
    policies = {"eta": GreedyEtaPolicy(), "random": "random", "ga": "genetic"}
    kwargs = {"ga": {"population": 6, "generations": 2, "parents": 2}}
    many = evaluator.evaluate_many(policies, planner_kwargs=kwargs, keep_tracks=True)
    assert list(many) == ["eta", "random", "ga"]
    for name, spec in policies.items():
        alone = evaluator.evaluate(spec, planner_kwargs=kwargs.get(name), keep_tracks=True)
        assert many[name].rows == alone.rows
        for x, y in zip(many[name].tracks, alone.tracks, strict=True):
            assert x.tobytes() == y.tobytes()
    assert many["eta"].rows != many["random"].rows
    with pytest.raises(ValueError, match="at least one policy"):
        evaluator.evaluate_many({})
    with pytest.raises(ValueError, match=r"planner_kwargs names \['other'\]"):
        evaluator.evaluate_many({"random": "random"}, planner_kwargs={"other": {}})


# -- the callback ------------------------------------------------------------------------------------


def _read_tensorboard(folder: Path) -> tuple[set[str], set[str]]:
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    (event_file,) = folder.glob("events.out.tfevents.*")
    acc = EventAccumulator(str(event_file))
    acc.Reload()
    return set(acc.Tags()["scalars"]), set(acc.Tags()["images"])


def test_callback_logs_keys_figure_and_best_model(tmp_path, winter3):
    from stable_baselines3 import DQN
    from stable_baselines3.common.logger import configure

    from sb3_ocean.common.callbacks import AssimilationEvalCallback

    env = USVSamplingEnv(scenario_pool_size=2)
    callback = AssimilationEvalCallback(
        env, scenarios=winter3[:2], eval_freq=25, best_model_save_path=str(tmp_path),
        log_path=str(tmp_path), verbose=0,
    )
    model = DQN("MlpPolicy", env, learning_starts=10, buffer_size=200, seed=0)
    model.set_logger(configure(str(tmp_path), ["csv", "json", "tensorboard"]))
    model.learn(75, callback=callback)

    lines = (tmp_path / "progress.json").read_text().splitlines()
    evals = [json.loads(x) for x in lines if "eval/analysis_rmse" in json.loads(x)]
    assert [e["time/total_timesteps"] for e in evals] == [25, 50, 75]
    for key in ("eval/analysis_rmse", "eval/background_rmse", "eval/rmse_reduction", "eval/mean_reward"):
        assert all(math.isfinite(e[key]) for e in evals)
    assert "eval/paths" not in evals[0]  # figures go to TensorBoard only
    scalars, images = _read_tensorboard(tmp_path)
    assert {"eval/analysis_rmse", "eval/background_rmse", "eval/rmse_reduction"} <= scalars
    assert "eval/paths" in images

    # The logged numbers are those of evaluate_assimilation on the same scenarios (same seeds).
    data = np.load(tmp_path / "evaluations.npz")
    assert data["analysis_rmse"].shape == (3, 2)
    assert np.allclose(data["analysis_rmse"].mean(axis=1), [e["eval/analysis_rmse"] for e in evals])
    assert callback.best_analysis_rmse == data["analysis_rmse"].mean(axis=1).min()
    assert (tmp_path / "best_model.zip").is_file()
    best = DQN.load(tmp_path / "best_model.zip")
    again = evaluate_assimilation(best, winter3[:2])
    assert again.mean("analysis_rmse") == pytest.approx(callback.best_analysis_rmse, rel=1e-12)


def test_callback_on_a_fleet_vec_env(tmp_path):
    from stable_baselines3 import DQN
    from stable_baselines3.common.logger import configure

    from sb3_ocean.common.callbacks import AssimilationEvalCallback
    from sb3_ocean.common.vec_env import make_fleet_vec_env

    config = default_config(n_vessels=2, scenario_pool_size=2)
    venv = make_fleet_vec_env(2, config, seed=0)
    callback = AssimilationEvalCallback(
        config=config, n_eval_scenarios=1, eval_freq=10, best_model_save_path=str(tmp_path), verbose=0,
        plot_paths=False,
    )
    model = DQN("MlpPolicy", venv, learning_starts=10, buffer_size=200, seed=0)
    model.set_logger(configure(str(tmp_path), ["csv"]))
    model.learn(40, callback=callback)  # 2 slots: 20 env.step calls, evaluations at 10 and 20
    model.logger.close()
    assert callback.n_calls == 20
    assert callback.last_evaluation is not None
    assert callback.last_evaluation.rows[0].n_samples == 42
    header = (tmp_path / "progress.csv").read_text().splitlines()[0].split(",")
    keys = {"eval/analysis_rmse", "eval/background_rmse", "eval/rmse_reduction", "eval/mean_reward"}
    assert keys <= set(header)
    assert (tmp_path / "best_model.zip").is_file()


def test_callback_chooses_the_best_model_on_validation_scenarios_not_test_ones():
    """Without explicit scenarios the callback scores the validation stream, never the test scenarios."""
    from sb3_ocean.common.callbacks import AssimilationEvalCallback
    from sb3_ocean.evaluation import eval_scenarios, validation_scenarios
    from sb3_ocean.ocean.generator import VALIDATION_START, scenario_seed

    config = default_config(scenario_pool_size=1)
    callback = AssimilationEvalCallback(config=config, n_eval_scenarios=2, season="spring", verbose=0)
    callback._init_callback()
    assert callback.evaluator is not None
    seeds = [s.seed for s in callback.evaluator.scenarios]
    assert seeds == [scenario_seed("eval", "spring", VALIDATION_START + i) for i in range(2)]
    assert seeds == [s.seed for s in validation_scenarios("spring", 2, config.generator)]
    test = {s.seed for s in eval_scenarios("spring", 3, config.generator)}
    assert not test & set(seeds)
    # A test range may not run into the validation stream (one line, naming the fields).
    with pytest.raises(ValueError, match="start \\+ n_scenarios must be at most 10,000"):
        eval_scenarios("spring", 2, config.generator, start=VALIDATION_START - 1)


def test_callback_bad_inputs():
    from sb3_ocean.common.callbacks import AssimilationEvalCallback
    from sb3_ocean.common.vec_env import make_fleet_vec_env

    with pytest.raises(ValueError, match="eval_env or config"):
        AssimilationEvalCallback()
    with pytest.raises(ValueError, match="n_eval_scenarios"):
        AssimilationEvalCallback(config=default_config(), n_eval_scenarios=0)
    with pytest.raises(ValueError, match="config="):
        AssimilationEvalCallback(DummyVecEnv([lambda: gym.make("CartPole-v1")]))
    # A fleet VecEnv answers its config, so no config= is needed there.
    fleet = AssimilationEvalCallback(make_fleet_vec_env(2, default_config(n_vessels=2, scenario_pool_size=1)))
    assert fleet.survey_config.n_vessels == 2
    # Given a config alone, the callback builds no env of its own: only its evaluator's env is stepped.
    plain = AssimilationEvalCallback(config=default_config(scenario_pool_size=1), n_eval_scenarios=3)
    assert plain.eval_env is None and plain.evaluator is None and plain.n_eval_episodes == 3


def test_planners_by_name_and_factory_are_deterministic(winter3):
    from sb3_ocean.planners import RandomPlanner

    a = evaluate_assimilation("random", winter3[:2])
    b = evaluate_assimilation("random", winter3[:2])
    assert a.rows == b.rows
    assert evaluate_assimilation("random", winter3[:2], seed=3).rows != a.rows
    fleet = evaluate_assimilation("lawnmower", winter3[:1], setting="dual_barrier_free")
    assert fleet.rows[0].n_samples == 42
    built: list[object] = []

    def factory(env):
        built.append(env)
        return RandomPlanner(env, seed=0)

    first = evaluate_assimilation(factory, winter3[:2])
    # Built once to validate, then once per scenario, always for the evaluation's env.
    assert len(built) == 3 and len({id(e) for e in built}) == 1
    assert evaluate_assimilation(factory, winter3[:2]).rows == first.rows
    with pytest.raises(ValueError, match="model_or_planner='no_such_planner'"):
        evaluate_assimilation("no_such_planner", winter3[:1])


def test_named_planners_get_the_episode_seed_only_where_they_declare_one(winter3):
    # A seeded planner (accepts_seed) gets episode_seed(seed, i) unless planner_kwargs gives a seed.
    default = evaluate_assimilation("random", winter3[:1], seed=4).rows[0]
    same = evaluate_assimilation("random", winter3[:1], seed=4, planner_kwargs={"seed": episode_seed(4, 0)})
    other = evaluate_assimilation("random", winter3[:1], seed=4, planner_kwargs={"seed": episode_seed(4, 1)})
    assert same.rows[0] == default != other.rows[0]
    # A deterministic planner gets none, and a seed given for it is an error naming it, not ignored.
    evaluate_assimilation("lawnmower", winter3[:1], planner_kwargs={"lookahead": 1})
    with pytest.raises(ValueError, match=r"model_or_planner='lawnmower'.*takes no seed"):
        evaluate_assimilation("lawnmower", winter3[:1], planner_kwargs={"seed": 0})
    # A bad parameter of a seeded planner is reported as such (not read as "takes no seed").
    with pytest.raises(ValueError, match=r"model_or_planner='random'.*takes no parameter"):
        evaluate_assimilation("random", winter3[:1], planner_kwargs={"spacing_cells": 3.0})


def test_scenario_disk_cache_is_bit_exact(tmp_path, winter3):
    from sb3_ocean.evaluation import clear_scenario_cache

    first = eval_scenarios("winter", 2, cache_dir=tmp_path)
    files = sorted(tmp_path.glob("winter_*.npz"))
    assert len(files) == 2 and not list(tmp_path.glob(".*"))
    clear_scenario_cache()
    again = eval_scenarios("winter", 2, cache_dir=tmp_path)  # read back from disk
    for a, b, c in zip(first, again, winter3, strict=False):
        assert a is not b
        for name in ("truth", "background", "sea", "barrier", "truth_times_h", "background_times_h"):
            assert np.array_equal(getattr(b, name), getattr(c, name), equal_nan=True)
        assert (b.season, b.seed, b.provenance) == (c.season, c.seed, c.provenance)
        assert np.array_equal(b.grid.lon, c.grid.lon) and np.array_equal(b.grid.lat, c.grid.lat)
    # A damaged file is generated again and rewritten.
    damaged = tmp_path / files[0].name.replace(f"_{winter3[1].seed}_", f"_{winter3[0].seed}_")
    assert damaged in files
    for content in (b"not a zip", damaged.read_bytes()[:5000]):  # garbage, then a truncated archive
        damaged.write_bytes(content)
        clear_scenario_cache()
        repaired = eval_scenarios("winter", 1, cache_dir=tmp_path)[0]
        assert np.array_equal(repaired.truth, winter3[0].truth, equal_nan=True)
        assert damaged.stat().st_size > 100_000
    cached = evaluate_assimilation(GreedyEtaPolicy(), season="winter", n_scenarios=2, cache_dir=tmp_path)
    assert cached.rows == evaluate_assimilation(GreedyEtaPolicy(), winter3[:2]).rows


def test_progress_bars_show_generation_and_episodes_past_the_delay(winter3, capsys, monkeypatch):
    from sb3_ocean.evaluation import scenarios as scenario_module

    monkeypatch.setattr(scenario_module, "PROGRESS_DELAY_S", 1e9)
    quiet = evaluate_assimilation("random", winter3[:2], setting="single_barrier_free", progress=True)
    assert capsys.readouterr().err == ""  # shorter than the delay: nothing
    monkeypatch.setattr(scenario_module, "PROGRESS_DELAY_S", 0.0)
    shown = evaluate_assimilation("random", winter3[:2], setting="single_barrier_free", progress=True)
    err = capsys.readouterr().err
    assert "evaluate" in err and "/2" in err and "episode" in err, err  # tqdm may skip drawing 2/2
    assert [r.analysis_rmse for r in shown.rows] == [r.analysis_rmse for r in quiet.rows]
    evaluate_assimilation("random", setting="single_barrier_free", n_scenarios=2, progress=True)
    err = capsys.readouterr().err
    assert "winter scenarios" in err and "evaluate" in err, err
    evaluate_assimilation("random", winter3[:2], setting="single_barrier_free")
    assert capsys.readouterr().err == ""  # off by default
    with pytest.raises(ValueError, match="progress must be True or False"):
        evaluate_assimilation("random", winter3[:1], setting="single_barrier_free", progress="yes")


def test_a_progress_bar_is_drawn_during_one_long_step_and_erased(capsys, monkeypatch):
    import threading
    import time

    from sb3_ocean.evaluation import scenarios as scenario_module

    monkeypatch.setattr(scenario_module, "PROGRESS_DELAY_S", 0.05)
    monkeypatch.setattr(scenario_module, "PROGRESS_REDRAW_S", 0.02)
    with scenario_module.progress_bar(2, "long", "step", True) as bar:
        time.sleep(0.5)  # one step without update(): tqdm alone draws nothing during it
        drawn = capsys.readouterr().err
        bar.update(2)
    assert "long:" in drawn and "0/2" in drawn, drawn
    assert capsys.readouterr().err.endswith("\r")  # the line is blanked when the bar closes
    assert "sb3-ocean progress" not in [t.name for t in threading.enumerate()]
    with scenario_module.progress_bar(2, "off", "step", False) as bar:
        time.sleep(0.2)
        bar.update(2)
    assert capsys.readouterr().err == ""
