"""Run a policy on held-out scenarios, assimilate its surveys, score them.

One evaluation is: for every scenario, reset the survey env on it (noise and random starts seeded per
scenario), let the policy act until the 20th step, assimilate the 21 x n_vessels samples into the
scenario's background (:func:`sb3_ocean.assimilation.assimilate`) and score the analysis against the
truth. The result is one :class:`~sb3_ocean.evaluation.scores.ScenarioScore` row per scenario and a
:class:`~sb3_ocean.evaluation.scores.MetricSummary` (mean, standard deviation, standard error) per
metric.

Policies are anything with SB3's ``predict(observation, state, episode_start, deterministic)``: SB3
models (DQN, and the package's D3QN / DRQN / D3RQN; a recurrent model's state is carried with
``episode_start``), planners from :mod:`sb3_ocean.planners` by name, or a factory ``env -> planner``.
The policy sees the whole fleet as one batch, ``(n_vessels, obs_dim)``, and returns one action per
vessel, exactly as an SB3 model trained on the fleet VecEnv acts (one slot per vessel).

This module imports neither torch nor SB3: it only calls ``predict``.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from sb3_ocean.assimilation import AssimilationConfig, assimilate
from sb3_ocean.checks import check_items
from sb3_ocean.envs.assimilation_reward import assimilation_config_for
from sb3_ocean.envs.config import SurveyConfig
from sb3_ocean.envs.runtime import resolve_config
from sb3_ocean.evaluation.scenarios import check_count, eval_scenarios, progress_bar
from sb3_ocean.evaluation.scores import AssimilationEvaluation, ScenarioScore
from sb3_ocean.ocean.scenario import SEASONS, Scenario


def episode_seed(seed: int, scenario_index: int) -> int:
    """The reset seed of one scenario's episode (start draw, headings, sensor noise).

    Derived from ``(seed, scenario_index)`` with a SeedSequence, so scenario i gets the same noise
    whether 10 or 100 scenarios are evaluated, and different scenarios get independent streams.

    :param seed: the evaluation seed, >= 0
    :param scenario_index: position of the scenario in the evaluation (the eval-stream index), >= 0
    :return: a seed in [0, 2**32)
    """
    return int(np.random.SeedSequence([seed, scenario_index]).generate_state(1)[0])


# -- policies -------------------------------------------------------------------------------------

PlannerFactory = Callable[[Any], Any]


def bind_policy(model_or_planner: Any, env: Any, planner_kwargs: Mapping[str, Any] | None = None) -> Any:
    """The object whose ``predict`` drives ``env``: a model as is, or a planner built for ``env``.

    :param model_or_planner: an object with SB3's ``predict`` (an SB3 model or a planner), a planner
        name for :func:`sb3_ocean.planners.make_planner`, or a factory ``env -> planner``
    :param env: the survey env the planner reads its state from
    :param planner_kwargs: keyword arguments for the planner (names and factories only)
    :raises ValueError: an unknown planner name, or a factory that returns no ``predict``
    """
    kwargs = dict(planner_kwargs or {})
    if isinstance(model_or_planner, str):
        from sb3_ocean.planners import make_planner

        try:
            planner = make_planner(model_or_planner, env, **kwargs)
        except ValueError as err:
            raise ValueError(f"model_or_planner={model_or_planner!r}: {err}") from err
        return planner
    if kwargs:
        if hasattr(model_or_planner, "predict") or not callable(model_or_planner):
            raise ValueError("planner_kwargs apply to planner names and factories only, not to a model")
    if hasattr(model_or_planner, "predict"):
        return model_or_planner
    if callable(model_or_planner):
        planner = model_or_planner(env, **kwargs)
        if not hasattr(planner, "predict"):
            raise ValueError(
                f"model_or_planner: the factory returned a {type(planner).__name__}, which has no predict()"
            )
        return planner
    raise ValueError(
        "model_or_planner must have predict(), be a planner name or a factory env -> planner, "
        f"got {type(model_or_planner).__name__}"
    )


# -- the evaluator --------------------------------------------------------------------------------


class Episode(NamedTuple):
    """One episode of a policy on one scenario, before assimilation.

    :param tracks: every sample, SAMPLE_DTYPE, (21 n_vessels,)
    :param episode_return: undiscounted return per vessel (the mean over vessels), reward units
    :param refused: refused moves, summed over vessels and steps
    :param collisions: (vessel, step) pairs closer than the safety distance
    :param actions: the moves, one digit per step, one string per vessel joined by ``"/"``
    """

    tracks: np.ndarray
    episode_return: float
    refused: int
    collisions: int
    actions: str


class AssimilationEvaluator:
    """A survey env over a fixed list of scenarios, ready to evaluate any number of policies on it.

    Build it once and call :meth:`evaluate` for every policy (or at every callback evaluation): the
    scenarios are generated and preprocessed once, here.

    :param scenarios: explicit scenarios (one grid, 21 six-hourly frames; e.g. from netCDF), or None
        for the first ``n_scenarios`` of the ``"eval"`` seed stream of ``season``
    :param config: the survey configuration (fleet size, barriers, starts, sensor); default
        :func:`~sb3_ocean.envs.config.default_config`; exclusive with ``setting``
    :param setting: a setting name from ``envs/`` (e.g. ``"dual_barrier"``) or a YAML path
    :param season: season of the generated scenarios; default the config's
    :param n_scenarios: generated scenarios, > 0 (ignored with explicit ``scenarios``)
    :param scenario_start: index of the first generated scenario in the ``"eval"`` stream, >= 0 (see
        :func:`eval_scenarios`; ignored with explicit ``scenarios``)
    :param assimilation: the analysis error model, default the twin's
        (:func:`~sb3_ocean.envs.assimilation_reward.assimilation_config_for`)
    :param seed: evaluation seed; episode i is reset with :func:`episode_seed` ``(seed, i)``
    :param cache_dir: on-disk cache of generated scenarios (see :func:`eval_scenarios`), or None
    :param progress: show a progress bar on stderr while the scenarios are generated, once that takes
        over 2 s
    """

    def __init__(
        self,
        scenarios: Sequence[Scenario] | None = None,
        *,
        config: SurveyConfig | None = None,
        setting: str | None = None,
        season: str | None = None,
        n_scenarios: int = 100,
        assimilation: AssimilationConfig | None = None,
        seed: int = 0,
        cache_dir: str | Path | None = None,
        progress: bool = False,
        scenario_start: int = 0,
    ) -> None:
        from sb3_ocean.envs.fleet import USVFleetEnv
        from sb3_ocean.envs.usv_env import USVSamplingEnv

        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
        if assimilation is not None and not isinstance(assimilation, AssimilationConfig):
            raise ValueError(f"assimilation must be an AssimilationConfig, got {type(assimilation).__name__}")
        config = resolve_config(config, setting, {})
        if season is not None:
            if season not in SEASONS:
                raise ValueError(f"season must be one of {list(SEASONS)}, got {season!r}")
            config = config.replace(season=season)
        start = time.perf_counter()
        if scenarios is None:
            n = check_count("n_scenarios", n_scenarios)
            scenarios = eval_scenarios(
                config.season, n, config.generator, start=scenario_start, cache_dir=cache_dir,
                progress=progress,
            )
        else:
            if isinstance(scenarios, Scenario):
                raise ValueError("scenarios must be a sequence of Scenario objects, not one Scenario")
            scenarios = check_items(
                "scenarios",
                scenarios,
                Scenario,
                "scenarios is empty: give at least one Scenario, or None for the eval seeds",
            )
        # The env samples the same scenarios the assimilation scores: the "eval" split only labels them.
        self.config = config.replace(split="eval", scenario_pool_size=len(scenarios))
        self.scenarios: tuple[Scenario, ...] = tuple(scenarios)
        self.assimilation = assimilation if assimilation is not None else assimilation_config_for(self.config)
        self.seed = int(seed)
        self.env: Any
        if self.config.n_vessels == 1:
            self.env = USVSamplingEnv(self.config, scenarios=self.scenarios)
        else:
            self.env = USVFleetEnv(self.config, scenarios=self.scenarios)
        self.config = self.env.config  # a setting's default starts may have become random ones
        self.n_vessels = self.config.n_vessels
        #: Seconds spent generating and preprocessing the scenarios (constructor).
        self.setup_time_s = time.perf_counter() - start

    def __len__(self) -> int:
        return len(self.scenarios)

    # One observation batch for the whole fleet, as SB3's VecEnv hands it to predict.
    def _batch(self, obs: Any) -> Any:
        if self.n_vessels == 1:
            if isinstance(obs, dict):
                return {k: v[None] for k, v in obs.items()}
            return np.asarray(obs)[None]
        agents = self.env.possible_agents
        if isinstance(obs[agents[0]], dict):
            return {k: np.stack([obs[a][k] for a in agents]) for k in obs[agents[0]]}
        return np.stack([obs[a] for a in agents])

    def run_episode(
        self, policy: Any, scenario_index: int, deterministic: bool = True
    ) -> Episode:
        """Run one episode of a bound policy on scenario ``scenario_index``.

        :param policy: an object with SB3's ``predict`` (see :func:`bind_policy`)
        :param scenario_index: 0 <= index < len(self)
        :param deterministic: passed to ``predict``
        :return: the tracks, return, refused moves, collisions and moves of the episode
        """
        if not 0 <= scenario_index < len(self):
            raise ValueError(f"scenario_index must be in [0, {len(self)}), got {scenario_index}")
        n = self.n_vessels
        env = self.env
        obs, _ = env.reset(
            seed=episode_seed(self.seed, scenario_index), options={"scenario_index": scenario_index}
        )
        state: Any = None
        episode_start = np.ones(n, dtype=bool)
        total = 0.0
        refused = collided = 0
        moves: list[np.ndarray] = []
        done = False
        while not done:
            actions, state = policy.predict(
                self._batch(obs), state=state, episode_start=episode_start, deterministic=deterministic
            )
            actions = np.asarray(actions).reshape(-1)
            if actions.size != n:
                raise ValueError(f"predict returned {actions.size} actions for {n} vessels")
            episode_start = np.zeros(n, dtype=bool)
            moves.append(actions.astype(np.int64))
            if n == 1:
                obs, reward, done, _, info = env.step(int(actions[0]))
                total += float(reward)
                refused += int(info["refused"])
            else:
                agents = list(env.agents)
                obs, rewards, dones, _, infos = env.step({a: int(actions[v]) for v, a in enumerate(agents)})
                total += sum(rewards.values()) / n
                refused += sum(int(infos[a]["refused"]) for a in agents)
                collided += sum(int(infos[a]["collided"]) for a in agents)
                done = all(dones.values())
        per_vessel = np.stack(moves, axis=1) if moves else np.zeros((n, 0), dtype=np.int64)
        actions_str = "/".join("".join(str(int(a)) for a in row) for row in per_vessel)
        return Episode(env.tracks, total, refused, collided, actions_str)

    def _planner_for(self, planner: Any, planner_kwargs: Mapping[str, Any] | None, index: int) -> Any:
        kwargs = dict(planner_kwargs or {})
        if isinstance(planner, str) and "seed" not in kwargs:
            from sb3_ocean.planners import PLANNERS, planner_class

            if planner in PLANNERS and planner_class(planner).accepts_seed:
                kwargs["seed"] = episode_seed(self.seed, index)
        return bind_policy(planner, self.env, kwargs)

    def tracks_of(
        self, model_or_planner: Any, scenario_index: int, *, deterministic: bool = True
    ) -> np.ndarray:
        """The samples of one scenario's survey, as :meth:`evaluate` takes them (for figures).

        The policy is bound as in :meth:`evaluate` (a named planner built for this scenario with its
        :func:`episode_seed`), and the episode is reset with the same seed, so the tracks are those
        that :meth:`evaluate` scores for scenario ``scenario_index`` (a deterministic policy).

        :param model_or_planner: as for :meth:`evaluate`
        :param scenario_index: 0 <= index < len(self)
        :param deterministic: passed to ``predict``
        :return: the samples, SAMPLE_DTYPE, (21 n_vessels,)
        """
        if hasattr(model_or_planner, "predict"):
            policy = bind_policy(model_or_planner, self.env)
        else:
            policy = self._planner_for(model_or_planner, None, scenario_index)
        return self.run_episode(policy, scenario_index, deterministic).tracks

    def evaluate(
        self,
        model_or_planner: Any,
        *,
        deterministic: bool = True,
        planner_kwargs: Mapping[str, Any] | None = None,
        keep_tracks: bool = False,
        progress: bool = False,
    ) -> AssimilationEvaluation:
        """Run, assimilate and score every scenario.

        :param model_or_planner: a model or planner with ``predict``, a planner name, or a factory
            ``env -> planner`` (see :func:`bind_policy`); a named planner or a factory is built anew
            for every scenario, so scenario i's survey does not depend on the ones before it; a named
            planner that takes a ``seed`` gets :func:`episode_seed` ``(seed, i)`` unless
            ``planner_kwargs`` gives one
        :param deterministic: passed to ``predict``
        :param planner_kwargs: keyword arguments for a planner name or factory
        :param keep_tracks: keep each scenario's samples in the result (for figures)
        :param progress: show a progress bar on stderr (episodes done), once the evaluation takes over 2 s
        :return: the :class:`AssimilationEvaluation`
        """
        kwargs = None if planner_kwargs is None else {"policy": planner_kwargs}
        return self.evaluate_many(
            {"policy": model_or_planner}, deterministic=deterministic, planner_kwargs=kwargs,
            keep_tracks=keep_tracks, progress=progress,
        )["policy"]

    def evaluate_many(
        self,
        policies: Mapping[str, Any],
        *,
        deterministic: bool = True,
        planner_kwargs: Mapping[str, Mapping[str, Any]] | None = None,
        keep_tracks: bool = False,
        progress: bool = False,
    ) -> dict[str, AssimilationEvaluation]:
        """Evaluate several policies on the same scenarios, scenario by scenario.

        Each policy's result equals its own :meth:`evaluate` (every episode is reset with the
        scenario's :func:`episode_seed`, a named planner is built per scenario), but every policy's
        survey of a scenario is assimilated while that scenario's ensemble members (an ensemble or
        hybrid B) are in the per-process cache, so they are drawn once per scenario, not once per
        policy and scenario.

        :param policies: name -> what :meth:`evaluate` takes, at least one
        :param deterministic: passed to ``predict``
        :param planner_kwargs: name -> keyword arguments for that planner name or factory
        :param keep_tracks: keep each scenario's samples in the results (for figures)
        :param progress: show a progress bar on stderr (episodes surveyed and assimilated), once the
            evaluation takes over 2 s
        :return: name -> :class:`AssimilationEvaluation`, in the order of ``policies``
        """
        if not policies:
            raise ValueError("evaluate_many needs at least one policy")
        kwargs_of = dict(planner_kwargs or {})
        unknown = sorted(set(kwargs_of) - set(policies))
        if unknown:
            raise ValueError(
                f"planner_kwargs names {unknown}, which are not among the policies {list(policies)}"
            )
        per_episode = {n: not hasattr(p, "predict") for n, p in policies.items()}
        # Binding validates the names before any episode runs.
        bound = {n: bind_policy(p, self.env, kwargs_of.get(n)) for n, p in policies.items()}
        rows: dict[str, list[ScenarioScore]] = {n: [] for n in policies}
        kept: dict[str, list[np.ndarray]] = {n: [] for n in policies}
        t_episodes = dict.fromkeys(policies, 0.0)
        t_assim = dict.fromkeys(policies, 0.0)
        with progress_bar(len(self.scenarios) * len(policies), "evaluate", "episode", progress) as bar:
            for i, scenario in enumerate(self.scenarios):
                for name, spec in policies.items():
                    t0 = time.perf_counter()
                    policy = (
                        self._planner_for(spec, kwargs_of.get(name), i) if per_episode[name] else bound[name]
                    )
                    episode = self.run_episode(policy, i, deterministic)
                    tracks = episode.tracks
                    t1 = time.perf_counter()
                    result = assimilate(scenario, tracks, self.assimilation)
                    t_assim[name] += time.perf_counter() - t1
                    t_episodes[name] += t1 - t0
                    rows[name].append(
                        ScenarioScore(
                            scenario_index=i,
                            season=scenario.season,
                            scenario_seed=scenario.seed,
                            n_vessels=self.n_vessels,
                            background_rmse=result.background_rmse,
                            analysis_rmse=result.analysis_rmse,
                            reduction_percent=result.reduction_percent,
                            background_rmse_last=result.background_rmse_last,
                            analysis_rmse_last=result.analysis_rmse_last,
                            reduction_percent_last=result.reduction_percent_last,
                            trace_ratio=result.trace_ratio,
                            dfs=result.dfs,
                            episode_return=episode.episode_return,
                            illegal_moves=episode.refused,
                            collisions=episode.collisions,
                            n_samples=int(tracks.size),
                            actions=episode.actions,
                        )
                    )
                    if keep_tracks:
                        kept[name].append(tracks)
                    bar.update(1)
        return {
            name: AssimilationEvaluation(
                rows=tuple(rows[name]),
                tracks=tuple(kept[name]) if keep_tracks else None,
                timings_s={
                    "scenarios": self.setup_time_s,
                    "episodes": t_episodes[name],
                    "assimilation": t_assim[name],
                },
            )
            for name in policies
        }


def evaluate_assimilation(
    model_or_planner: Any,
    scenarios: Sequence[Scenario] | None = None,
    *,
    config: SurveyConfig | None = None,
    setting: str | None = None,
    season: str | None = None,
    n_scenarios: int = 100,
    assimilation: AssimilationConfig | None = None,
    deterministic: bool = True,
    seed: int = 0,
    planner_kwargs: Mapping[str, Any] | None = None,
    keep_tracks: bool = False,
    cache_dir: str | Path | None = None,
    progress: bool = False,
) -> AssimilationEvaluation:
    """Evaluate a policy by the assimilation of its surveys on held-out scenarios.

    The same scenarios, seed and (deterministic) policy give the same numbers: scenario i is reset
    with :func:`episode_seed` ``(seed, i)``, which fixes random starts and the sensor noise.

    :param model_or_planner: an SB3 model (fleets: ``predict`` on the ``(n_vessels, obs_dim)`` batch;
        recurrent models carry their state with ``episode_start``), a planner with ``predict``, a
        planner name (``"random"``, ``"lawnmower"``, ...) or a factory ``env -> planner``
    :param scenarios: explicit scenarios (one grid, 21 six-hourly frames), or None for the first
        ``n_scenarios`` of the ``"eval"`` seed stream of ``season``
    :param config: the survey configuration, exclusive with ``setting``
    :param setting: a setting name (e.g. ``"five_barrier"``) or a YAML path
    :param season: season of generated scenarios, default the config's
    :param n_scenarios: generated scenarios, > 0 (the paper: 100 "groups" per season)
    :param assimilation: the analysis error model, default the twin's
        (:func:`~sb3_ocean.envs.assimilation_reward.assimilation_config_for`)
    :param deterministic: passed to ``predict``
    :param seed: evaluation seed, >= 0
    :param planner_kwargs: keyword arguments for a planner name or factory
    :param keep_tracks: keep each scenario's samples in the result
    :param cache_dir: on-disk cache of generated scenarios (see :func:`eval_scenarios`), or None
    :param progress: show progress bars on stderr (scenarios generated, then episodes evaluated), each
        once its step takes over 2 s, as SB3's ``learn(progress_bar=True)`` does for training
    :return: per-scenario rows and their summary
    """
    evaluator = AssimilationEvaluator(
        scenarios,
        config=config,
        setting=setting,
        season=season,
        n_scenarios=n_scenarios,
        assimilation=assimilation,
        seed=seed,
        cache_dir=cache_dir,
        progress=progress,
    )
    return evaluator.evaluate(
        model_or_planner,
        deterministic=deterministic,
        planner_kwargs=planner_kwargs,
        keep_tracks=keep_tracks,
        progress=progress,
    )
