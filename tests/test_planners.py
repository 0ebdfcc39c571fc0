"""Classical planners: SB3 predict contract, legality, determinism, the core's kinematics, ordering."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from sb3_ocean.assimilation import SequentialAnalysis, assimilate
from sb3_ocean.envs import USVFleetEnv, USVSamplingEnv, gradient_reward
from sb3_ocean.envs.kinematics import N_ACTIONS, FleetState
from sb3_ocean.ocean.generator import GeneratorConfig
from sb3_ocean.planners import (
    PLANNERS,
    TRUTH_AWARE_PLANNERS,
    GeneticPlanner,
    GreedyVariancePlanner,
    Planner,
    RandomPlanner,
    make_planner,
    planner_class,
    planner_parameters,
    register_planner,
)
from sb3_ocean.planners.moves import MoveProbe, ranked_moves

#: The homogeneous twin: a static B, under which tr(Pa) is exact and a plan depends only on the geometry.
STATIC = GeneratorConfig(twin="homogeneous")

SMALL_GA = {"population": 8, "generations": 3, "parents": 4, "seed": 0}


def _kwargs(name: str) -> dict[str, Any]:
    return {"random": {"seed": 0}, "genetic": SMALL_GA}.get(name, {})


def _run_fleet(env: USVFleetEnv, planner: Planner, seed: int, options: dict | None = None) -> dict[str, Any]:
    """One episode; counts refusals, avoidable refusals (a legal move existed), collisions, returns."""
    obs, _ = env.reset(seed=seed, options=options)
    out = {"return": 0.0, "refused": 0, "avoidable": 0, "collided": 0, "actions": []}
    while env.agents:
        legal_any = env.survey.moves.legal.any(axis=1)
        actions, state = planner.predict(np.stack([obs[a] for a in env.agents]), deterministic=True)
        assert state is None and actions.shape == (env.survey.n,) and actions.dtype == np.int64
        out["actions"].append(actions.copy())
        obs, rewards, _, _, infos = env.step({a: int(actions[v]) for v, a in enumerate(env.agents)})
        out["return"] += sum(rewards.values())
        for v, a in enumerate(infos):
            out["refused"] += infos[a]["refused"]
            out["avoidable"] += infos[a]["refused"] and bool(legal_any[v])
            out["collided"] += infos[a]["collided"]
    out["tracks"] = env.tracks
    return out


def test_make_planner_names_and_errors() -> None:
    env = USVSamplingEnv(scenario_pool_size=1)
    for name in PLANNERS:
        planner = make_planner(name, env, **_kwargs(name))
        assert isinstance(planner, Planner)
    with pytest.raises(ValueError, match="planner name must be one of"):
        make_planner("cma_es", env)
    with pytest.raises(ValueError, match="needs the env"):
        GreedyVariancePlanner(None)
    with pytest.raises(ValueError, match="USVSamplingEnv or USVFleetEnv"):
        make_planner("lawnmower", object())
    with pytest.raises(ValueError, match="population"):
        GeneticPlanner(env, population=1)
    with pytest.raises(ValueError, match="parents"):
        GeneticPlanner(env, population=4, parents=5)
    with pytest.raises(ValueError, match="mutation_probability"):
        GeneticPlanner(env, mutation_probability=1.5)
    with pytest.raises(ValueError, match="spacing_cells"):
        make_planner("lawnmower", env, spacing_cells=-1.0)
    with pytest.raises(ValueError, match="lookahead"):
        make_planner("greedy_eta", env, lookahead=-1)
    with pytest.raises(ValueError, match="seed"):
        RandomPlanner(seed=-3)


def test_registry_declares_capabilities_and_rejects_bad_kwargs() -> None:
    env = USVSamplingEnv(scenario_pool_size=1)
    assert PLANNERS == ("random", "lawnmower", "greedy_eta", "greedy_variance", "genetic", "oracle")
    assert TRUTH_AWARE_PLANNERS == ("oracle",)
    assert {n for n in PLANNERS if planner_class(n).accepts_seed} == {"random", "genetic"}
    assert [planner_class(n).name for n in PLANNERS] == list(PLANNERS)
    # A seed reaches the planners that take one, and only those.
    assert make_planner("random", env, seed=7).seed == 7
    assert make_planner("genetic", env, seed=5, population=4, generations=1, parents=2).seed == 5
    with pytest.raises(ValueError, match=r"planner 'lawnmower' is deterministic and takes no seed"):
        make_planner("lawnmower", env, seed=0)
    with pytest.raises(ValueError, match=r"planner 'greedy_eta' takes no parameter\(s\) \['population'\]; "
                       r"allowed: \['lookahead'\]"):
        make_planner("greedy_eta", env, population=4)
    assert planner_parameters("lawnmower") == ("spacing_cells", "lookahead")
    # A real error inside a seeded planner's constructor surfaces (it is not read as "takes no seed").
    with pytest.raises(ValueError, match="population"):
        make_planner("genetic", env, seed=0, population=1)
    with pytest.raises(ValueError, match="already registered"):

        @register_planner
        class Impostor(RandomPlanner):
            name = "lawnmower"


@pytest.mark.parametrize("name", PLANNERS)
def test_predict_shapes_like_sb3(name: str) -> None:
    single = USVSamplingEnv(scenario_pool_size=1)
    planner = make_planner(name, single, **_kwargs(name))
    obs, _ = single.reset(seed=0)
    action, state = planner.predict(obs)
    assert action.shape == () and 0 <= int(action) < N_ACTIONS and state is None
    marker = (np.zeros(1),)
    assert planner.predict(obs, state=marker, episode_start=np.array([True]))[1] is marker
    single.step(int(action))
    fleet = USVFleetEnv(n_vessels=5, scenario_pool_size=1)
    planner = make_planner(name, fleet, **_kwargs(name))
    obs5, _ = fleet.reset(seed=0)
    batch = np.stack([obs5[a] for a in fleet.agents])
    actions, _ = planner.predict(batch)
    assert actions.shape == (5,) and np.all((actions >= 0) & (actions < N_ACTIONS))
    if name != "random":
        with pytest.raises(ValueError, match="bound env"):
            planner.predict(batch[:2])
        with pytest.raises(ValueError, match="bound env"):
            planner.predict(batch[0])
    with pytest.raises(ValueError, match="observation must have shape"):
        planner.predict(np.zeros((2, 3, 4)))


def test_dict_observation_is_read_through_vector() -> None:
    env = USVSamplingEnv(scenario_pool_size=1, observation="dict")
    obs, _ = env.reset(seed=0)
    action, _ = make_planner("greedy_eta", env).predict(obs)
    assert action.shape == ()


@pytest.mark.parametrize("setting", ["single_barrier", "five_barrier", "five_barrier_free"])
@pytest.mark.parametrize("name", ["lawnmower", "greedy_eta", "greedy_variance", "genetic"])
def test_full_episodes_without_illegal_moves(name: str, setting: str) -> None:
    env = USVFleetEnv(setting=setting, scenario_pool_size=2)
    planner = make_planner(name, env, **_kwargs(name))
    for seed in range(2):
        result = _run_fleet(env, planner, seed)
        assert result["tracks"].size == 21 * env.survey.n
        # The GA repairs every gene to a legal move; the others choose among legal moves only.
        assert result["avoidable"] == 0
        if name != "genetic":
            assert result["refused"] == 0


def test_random_runs_and_may_be_illegal() -> None:
    env = USVFleetEnv(setting="five_barrier", scenario_pool_size=1)
    result = _run_fleet(env, RandomPlanner(env, seed=1), seed=0)
    assert result["tracks"].size == 105
    assert result["refused"] > 0  # blind to legality, as the paper's baseline


@pytest.mark.parametrize("name", PLANNERS)
def test_determinism_with_seed(name: str) -> None:
    runs = []
    for _ in range(2):
        env = USVFleetEnv(n_vessels=2, scenario_pool_size=1)
        runs.append(np.array(_run_fleet(env, make_planner(name, env, **_kwargs(name)), seed=4)["actions"]))
    np.testing.assert_array_equal(runs[0], runs[1])
    if name == "random":
        env = USVFleetEnv(n_vessels=2, scenario_pool_size=1)
        other = np.array(_run_fleet(env, RandomPlanner(env, seed=99), seed=4)["actions"])
        assert not np.array_equal(runs[0], other)


def test_probe_reproduces_the_survey_core() -> None:
    env = USVFleetEnv(setting="five_barrier", scenario_pool_size=1)
    env.reset(seed=2)
    rng = np.random.default_rng(0)
    probe = MoveProbe(env.survey)
    while env.agents:
        state = env.survey.fleet_state()
        now, probed = env.survey.moves, probe.moves(state)
        for field in ("heading", "end", "legal", "eta", "index", "weight"):
            np.testing.assert_array_equal(getattr(now, field), getattr(probed, field))
        # Each state of a batch is tabulated on its own: vessel 3 alone gets vessel 3's row.
        alone = probe.moves(FleetState(state.pos[3:4], state.heading[3:4], state.index[3:4],
                                       state.weight[3:4], state.frame))
        for field in ("heading", "end", "legal", "eta", "index", "weight"):
            np.testing.assert_array_equal(getattr(now, field)[3:4], getattr(alone, field))
        env.step({a: int(rng.integers(N_ACTIONS)) for a in env.agents})
    with pytest.raises(ValueError, match="read-only"):
        env.survey.moves.legal[0, 0] = True


def test_viable_moves_never_trap() -> None:
    """Always taking a viable move keeps a legal move available for the whole episode."""
    env = USVFleetEnv(setting="single_barrier", scenario_pool_size=1, start_cells=((25.0, 5.0),),
                      start_headings_deg=(45.0,))
    env.reset(seed=0)
    probe = MoveProbe(env.survey)
    rng = np.random.default_rng(1)
    while env.agents:
        _, (viable, _, legal, _) = ranked_moves(probe, 2)
        assert np.all(viable <= legal)
        assert viable.any()
        _, _, _, _, infos = env.step({"usv_0": int(rng.choice(np.flatnonzero(viable[0])))})
        assert not infos["usv_0"]["refused"]


def test_genetic_fly_is_the_env_path() -> None:
    env = USVFleetEnv(setting="five_barrier", scenario_pool_size=1)
    env.reset(seed=1)
    planner = GeneticPlanner(env, **SMALL_GA)
    genome = np.random.default_rng(3).integers(N_ACTIONS, size=(1, 20, 5))
    probe = MoveProbe(env.survey)
    actions, pos, refused, _ = planner.fly(genome)
    env_refused = 0
    for t in range(20):
        now = env.survey.moves
        safe = probe.safe(env.survey.fleet_state(), now, 2)
        for v in range(5):
            gene, repaired = genome[0, t, v], actions[0, t, v]
            # Repair keeps a gene that is legal, safe and clear; else the nearest action that is.
            earlier = now.end[np.arange(v), actions[0, t, :v]]
            gap = np.hypot(*(now.end[v][:, None, :] - earlier[None, :, :]).transpose(2, 0, 1))
            clear = gap.min(axis=1) >= 2.0 if v else np.ones(N_ACTIONS, dtype=bool)
            best = safe[v] & clear
            if best[gene] or not now.legal[v].any():
                assert repaired == gene
            else:
                assert now.legal[v, repaired]
                if best.any():
                    assert best[repaired]
                    assert abs(repaired - gene) == np.abs(np.flatnonzero(best) - gene).min()
        _, _, _, _, infos = env.step({a: int(actions[0, t, v]) for v, a in enumerate(env.agents)})
        env_refused += sum(infos[a]["refused"] for a in infos)
    tracks = env.tracks.reshape(21, 5)
    np.testing.assert_array_equal(np.stack([tracks["x"][1:], tracks["y"][1:]], axis=-1), pos[0])
    assert refused[0] == env_refused


def _fitness_path_by_path(planner: GeneticPlanner, genomes: np.ndarray) -> np.ndarray:
    """The GA's fitness with one analysis per genome: the batch analysis under a static B, a copy of
    the incremental ensemble analysis of the samples taken, extended by the path, otherwise."""
    import copy

    from sb3_ocean.assimilation import analysis
    from sb3_ocean.assimilation.ensemble_sequential import sequential_analysis

    survey = planner.survey
    scenario = survey.data.scenario
    _, pos, refused, collided = planner.fly(genomes)
    n_sol, steps, n, _ = pos.shape
    frames = np.repeat(survey.frame + 1 + np.arange(steps), n)
    vessels = np.tile(np.arange(n), steps)
    out = np.empty(n_sol)
    for b in range(n_sol):
        path = survey.hypothetical_samples(pos[b].reshape(-1, 2), frames, vessels)
        if planner.assimilation.uses_ensemble:
            trial = sequential_analysis(scenario, planner.assimilation)
            trial.add(survey.tracks)
            trial = copy.deepcopy(trial)
            trial.add(path)
            posterior, prior = trial.posterior_trace, trial.prior_trace
        else:
            result = analysis(survey.data.pre.forecast, scenario.grid, scenario.truth_times_h,
                              np.concatenate([survey.tracks, path]), planner.assimilation, sea=scenario.sea,
                              compute_variance=False)
            posterior, prior = result.posterior_trace, result.prior_trace
        out[b] = -(posterior + prior * (refused[b] + collided[b]))
    return out


@pytest.mark.parametrize("twin, setting", [("homogeneous", "five_barrier"), ("paper", "single_barrier")])
def test_genetic_fitness_scores_a_population_as_each_path_alone(twin: str, setting: str) -> None:
    """Static and hybrid B: one call for the population gives each genome's own analysis."""
    env = USVFleetEnv(setting=setting, scenario_pool_size=1, generator=GeneratorConfig(twin=twin))
    env.reset(seed=2)
    planner = GeneticPlanner(env, **SMALL_GA)
    assert planner.assimilation.uses_ensemble == (twin == "paper")
    genomes = np.random.default_rng(4).integers(N_ACTIONS, size=(9, 20, env.survey.n))
    genomes[3] = genomes[7]  # a repeated genome
    genomes[5] = 3  # the straight path
    got = planner.fitness(genomes)
    np.testing.assert_allclose(got, _fitness_path_by_path(planner, genomes), rtol=1e-12)
    assert got[3] == got[7]


@pytest.mark.parametrize("twin", ["homogeneous", "paper"])
def test_genetic_plan_is_the_plan_of_path_by_path_scoring(twin: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """Same seed, same plan, whether the population is scored at once or one path at a time."""
    env = USVFleetEnv(setting="single_barrier", scenario_pool_size=1, generator=GeneratorConfig(twin=twin))
    env.reset(seed=1)
    ga = {**SMALL_GA, "generations": 5}
    plan = GeneticPlanner(env, **ga).plan()
    monkeypatch.setattr(GeneticPlanner, "fitness", _fitness_path_by_path)
    np.testing.assert_array_equal(GeneticPlanner(env, **ga).plan(), plan)


def test_onward_after_is_onward_of_the_move_taken() -> None:
    env = USVFleetEnv(setting="five_barrier", scenario_pool_size=1)
    env.reset(seed=3)
    probe = MoveProbe(env.survey)
    state = env.survey.fleet_state()
    moves = env.survey.moves
    for depth in (0, 1, 2, 3):
        every = probe.onward(state, moves, depth)
        for action in range(N_ACTIONS):
            actions = np.full(state.size, action)
            np.testing.assert_array_equal(probe.onward_after(state, moves, actions, depth), every[:, action])


def test_genetic_replays_its_plan_and_fitness_is_trace() -> None:
    env = USVFleetEnv(n_vessels=1, scenario_pool_size=1, generator=STATIC)
    planner = GeneticPlanner(env, **SMALL_GA)
    result = _run_fleet(env, planner, seed=0)
    plan = planner._plan
    np.testing.assert_array_equal(np.array(result["actions"]), plan)
    trace = assimilate(env.scenario, result["tracks"]).analysis.posterior_trace
    assert planner.best_fitness == pytest.approx(-trace, rel=1e-9)


def test_greedy_choices_are_the_best_legal_moves() -> None:
    env = USVSamplingEnv(scenario_pool_size=1, start_cells=((25.0, 25.0),), start_headings_deg=(90.0,),
                         generator=STATIC)  # static B: the independent check below is exact
    obs, _ = env.reset(seed=0)
    moves = env.survey.moves
    action, _ = make_planner("greedy_eta", env).predict(obs)
    r_grad = gradient_reward(moves.eta[0])
    assert r_grad[int(action)] == r_grad[moves.legal[0]].max()
    action, _ = make_planner("greedy_variance", env).predict(obs)
    sc = env.scenario
    drops = []
    for a in range(N_ACTIONS):  # independent check: add each candidate to a fresh analysis
        seq = SequentialAnalysis(sc.grid, sc.truth_times_h, env.survey.data.pre.forecast, sea=sc.sea)
        seq.add(env.tracks)
        drops.append(seq.add(env.survey.hypothetical_samples(moves.end[0, a][None], 1))["variance_drop"])
    assert drops[int(action)] == pytest.approx(max(drops), rel=1e-9)


def test_lawnmower_flies_legs() -> None:
    env = USVSamplingEnv(scenario_pool_size=1, start_cells=((5.0, 12.0),), start_headings_deg=(0.0,))
    obs, _ = env.reset(seed=0)
    planner = make_planner("lawnmower", env)
    while True:
        action, _ = planner.predict(obs)
        obs, _, done, _, _ = env.step(int(action))
        if done:
            break
    x, y = env.tracks["x"], env.tracks["y"]
    dx, dy = np.diff(x), np.diff(y)
    east_west = np.abs(dx) >= np.abs(dy)
    assert east_west.mean() >= 0.6
    assert (dx > 1).any() and (dx < -1).any()  # it turned at the edge and came back
    # Two legs, 24.5 cells apart by default: the track visits both the south and the north half.
    assert y.min() < 15 and y.max() > 30


def _ordering_scores(name: str, kwargs: dict[str, Any], episodes: int) -> tuple[np.ndarray, np.ndarray]:
    env = USVFleetEnv(n_vessels=1, split="eval", scenario_pool_size=episodes)
    planner = make_planner(name, env, **kwargs)
    trace, paper = [], []
    for i in range(episodes):
        result = _run_fleet(env, planner, seed=100 + i, options={"scenario_index": i})
        trace.append(assimilate(env.scenario, result["tracks"]).trace_ratio)
        paper.append(result["return"])
    return np.array(trace), np.array(paper)


def test_ordering_over_eval_scenarios() -> None:
    episodes = 10
    random_trace, random_paper = _ordering_scores("random", {"seed": 0}, episodes)
    variance_trace, _ = _ordering_scores("greedy_variance", {}, episodes)
    genetic_trace, _ = _ordering_scores("genetic", {"population": 10, "generations": 3, "seed": 0}, episodes)
    _, eta_paper = _ordering_scores("greedy_eta", {}, episodes)
    print(f"tr(Pa)/tr(B) over {episodes} eval scenarios: random {random_trace.mean():.4f}, "
          f"greedy_variance {variance_trace.mean():.4f}, genetic {genetic_trace.mean():.4f}; "
          f"paper return: random {random_paper.mean():.1f}, greedy_eta {eta_paper.mean():.1f}")
    assert variance_trace.mean() < random_trace.mean()
    assert genetic_trace.mean() < random_trace.mean()
    assert eta_paper.mean() > random_paper.mean()


def test_sb3_evaluate_policy_runs_a_planner() -> None:
    """SB3's own evaluation loop drives a bound planner through a DummyVecEnv (auto-reset included)."""
    import warnings

    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv

    vec = DummyVecEnv([lambda: Monitor(USVSamplingEnv(scenario_pool_size=2))])
    planner = make_planner("greedy_eta", vec.envs[0])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        rewards, lengths = evaluate_policy(planner, vec, n_eval_episodes=3, return_episode_rewards=True)
    assert lengths == [20, 20, 20]
    assert all(np.isfinite(rewards))


def test_genetic_plan_is_shared_by_scenarios_of_one_geometry() -> None:
    """tr(Pa) ignores the measured values, so one start on one sea and barrier map needs one GA run."""
    env = USVFleetEnv(setting="single_barrier_free", scenario_pool_size=3, generator=STATIC)
    planner = GeneticPlanner(env, **SMALL_GA)
    runs = [_run_fleet(env, planner, seed=i, options={"scenario_index": i}) for i in range(3)]
    assert len(planner._cache) == 1
    for run in runs[1:]:
        np.testing.assert_array_equal(run["actions"], runs[0]["actions"])
    # The cached plan is the one a fresh planner makes on that scenario.
    fresh = GeneticPlanner(env, **SMALL_GA)
    np.testing.assert_array_equal(_run_fleet(env, fresh, seed=0, options={"scenario_index": 2})["actions"],
                                  runs[0]["actions"])
    other = USVFleetEnv(setting="single_barrier_free", scenario_pool_size=3, start_cells=((20.0, 20.0),),
                        generator=STATIC)
    planner_other = GeneticPlanner(other, **SMALL_GA)
    _run_fleet(other, planner_other, seed=0)
    _run_fleet(other, planner_other, seed=0, options={"scenario_index": 1})
    assert len(planner_other._cache) == 1


@pytest.mark.parametrize("name", ["lawnmower", "greedy_eta", "greedy_variance"])
def test_a_vessel_facing_the_edge_turns_in_place_and_escapes(name: str) -> None:
    """No legal move at the start (facing south at the south edge): refused turns head for open water."""
    env = USVFleetEnv(n_vessels=1, scenario_pool_size=1, start_cells=((39.0, 1.0),),
                      start_headings_deg=(270.0,))
    env.reset(seed=0)
    assert not env.survey.moves.legal.any()
    result = _run_fleet(env, make_planner(name, env), seed=0)
    assert 1 <= result["refused"] <= 2


def test_genetic_plans_under_an_ensemble_b_per_forecast() -> None:
    """Under a flow twin's ensemble B the GA scores paths with the ensemble analysis, and its plan
    depends on the forecast (the members are drawn from it), so scenarios of one geometry do not share
    a plan."""
    from sb3_ocean.assimilation.ensemble_sequential import sequential_analysis

    env = USVFleetEnv(
        setting="single_barrier_free", scenario_pool_size=2, generator=GeneratorConfig(twin="fronts")
    )
    planner = GeneticPlanner(env, **SMALL_GA)
    assert planner.assimilation.uses_ensemble
    runs = [_run_fleet(env, planner, seed=0, options={"scenario_index": i}) for i in range(2)]
    assert len(planner._cache) == 2
    # The replayed plan's fitness is -tr(Pa) of an independent ensemble analysis of its samples.
    independent = sequential_analysis(env.scenario, planner.assimilation)
    independent.add(runs[1]["tracks"])
    assert planner.best_fitness == pytest.approx(-independent.posterior_trace, rel=1e-9)
