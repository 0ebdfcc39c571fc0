"""The core of planning: the forecast-only planning scenario, the survey a policy runs over it, the plan.

Part of :mod:`sb3_ocean.planning` (which exports these names; its docstring describes the approach).
:func:`make_plan` plans the whole window from the starts (open loop); re-planning is in
:mod:`sb3_ocean.planning.replan`, speeds and starts in :mod:`sb3_ocean.planning.vessels`.
"""

from __future__ import annotations

import dataclasses
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from sb3_ocean.assimilation import AssimilationConfig, analysis
from sb3_ocean.envs import BoxedInWarning
from sb3_ocean.envs.assimilation_reward import assimilation_config_for
from sb3_ocean.envs.config import SurveyConfig, default_config
from sb3_ocean.ocean.grid import Grid, bilinear_weights
from sb3_ocean.ocean.preprocessing import interpolate_frames
from sb3_ocean.ocean.scenario import TRUTH_FRAMES, Scenario
from sb3_ocean.planning.vessels import VesselStart, paper_speed_kmh, speed_cells, start_cells

#: The planner used when neither a planner nor a model is named.
DEFAULT_PLANNER = "greedy_variance"

#: Steps of a plan's survey: one move of every vessel per 6-hour frame after the start sample.
SURVEY_STEPS = TRUTH_FRAMES - 1


# -- the planning scenario -----------------------------------------------------------------------------


def planning_scenario(forecast: Scenario, seed: int = 0) -> Scenario:
    """The scenario a plan is made on: the forecast as background and, as the truth, the forecast on the
    sampling frames (interpolated in time as the env and the assimilation interpolate it).

    :param forecast: a scenario whose background is the forecast (its truth is ignored)
    :param seed: the scenario's seed (ensemble members drawn from the background use it)
    """
    if not isinstance(forecast, Scenario):
        raise ValueError(f"forecast must be a Scenario, got {type(forecast).__name__}")
    truth = interpolate_frames(forecast.background, forecast.background_times_h, forecast.truth_times_h)
    return dataclasses.replace(
        forecast,
        truth=truth,
        seed=int(seed),
        provenance=f"planning scenario (forecast only): {forecast.provenance}",
    )


def load_forecast(
    path: str | Path,
    *,
    variable: str | None = None,
    box: tuple[float, float, float, float] | None = None,
    resolution: float | None = None,
    window_start: str | np.datetime64 | None = None,
    season: str | None = None,
) -> tuple[Scenario, np.datetime64]:
    """Read a forecast file (any shape :mod:`sb3_ocean.ocean.netcdf` reads) and its window start.

    :param path: the forecast netCDF file
    :param variable: its SST variable, or None to search the known names
    :param box: ``(lon_min, lon_max, lat_min, lat_max)``, degrees (cell edges), or None: the file's extent
    :param resolution: target cell size, degrees, or None: the file's
    :param window_start: calendar time of hour 0 (ISO), or None: the file's first time
    :param season: season, or None: from the start month
    :return: the forecast scenario (truth = forecast) and the calendar time of hour 0
    """
    from sb3_ocean.ocean.netcdf import first_time, read_forecast

    scenario = read_forecast(
        path, variable=variable, box=box, resolution=resolution, start=window_start, season=season
    )
    parsed = as_time(window_start)
    start = first_time(path) if parsed is None else parsed
    return scenario, start


def load_members(
    path: str | Path, forecast: Scenario, start_time: np.datetime64, variable: str | None = None
) -> np.ndarray:
    """Read an ensemble file (a member dimension) onto the forecast's grid and frames.

    :param path: the ensemble netCDF file
    :param forecast: the forecast scenario (its grid and background frames)
    :param start_time: calendar time of hour 0 of the window
    :param variable: the SST variable, or None to search the known names
    :return: members, degC, (N, Tb, ny, nx)
    """
    from sb3_ocean.ocean.netcdf import read_members

    times = forecast.background_times_h
    steps = np.diff(times)
    if not np.allclose(steps, steps[0]):
        raise ValueError("the forecast's frames must be evenly spaced to read an ensemble onto them")
    return read_members(
        path,
        forecast.grid,
        start=start_time,
        variable=variable,
        step_h=float(steps[0]),
        n_frames=int(times.size),
    )


def ensemble_assimilation(scenario: Scenario) -> AssimilationConfig:
    """The plan's error model with a user ensemble: B is the members' localized sample covariance
    (``covariance="ensemble"``), R the default's."""
    return dataclasses.replace(default_assimilation(scenario), covariance="ensemble")


# -- plans ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Plan:
    """Waypoints of a survey plan: one row per planned sample.

    :param samples: SAMPLE_DTYPE rows ordered by frame then vessel; ``background`` is the forecast
        there, degC (also after a re-plan, which plans on the analysis: ``value`` holds the field planned
        on); ``time_h`` hours since the window start
    :param posterior_std: expected analysis error standard deviation at each sample, K, shape (m,)
    :param prior_std: background error standard deviation of the assimilation's B, K: its
        root-mean-square over the window's sea cells and frames (a hybrid B's varies from cell to cell)
    :param speed_kmh: the vessels' speed, km/h
    :param speed_cells: the same in cells per 6-hour step
    :param policy: the planner name or model that made the plan
    :param start_time: calendar time of hour 0 of the window, or None when unknown
    :param grid: the planning grid
    """

    samples: np.ndarray
    posterior_std: np.ndarray
    prior_std: float
    speed_kmh: float
    speed_cells: float
    policy: str
    start_time: np.datetime64 | None
    grid: Grid

    @property
    def n_vessels(self) -> int:
        """Vessels in the plan."""
        return int(np.unique(self.samples["vessel"]).size)

    def times(self) -> np.ndarray:
        """Calendar time of each sample, datetime64[s], (m,); raises without a ``start_time``."""
        if self.start_time is None:
            raise ValueError("Plan.start_time is None: the calendar times of the samples are unknown")
        seconds = np.rint(self.samples["time_h"] * 3600.0).astype("timedelta64[s]")
        return self.start_time + seconds

    def vessel(self, v: int) -> np.ndarray:
        """Vessel ``v``'s rows, in time order."""
        return self.samples[self.samples["vessel"] == v]


def survey_config(
    scenario: Scenario, xy: np.ndarray, headings: tuple[float, ...], cells: float
) -> SurveyConfig:
    """The survey configuration of a plan: the given starts and speed, a noise-free sensor."""
    return default_config(
        n_vessels=len(xy),
        season=scenario.season,
        split="eval",
        scenario_pool_size=1,
        start_cells=tuple(map(tuple, xy)),
        start_headings_deg=headings,
        speed_cells=cells,
        obs_error_std=0.0,
    )


def check_policy(planner: str | None, model: Any) -> str:
    """The policy's name; refuses truth-aware planners and two policies at once."""
    from sb3_ocean.planners import PLANNERS, TRUTH_AWARE_PLANNERS

    if planner is not None and model is not None:
        raise ValueError("give a planner or a model, not both")
    if model is not None:
        return type(model).__name__
    name = DEFAULT_PLANNER if planner is None else planner
    if name in TRUTH_AWARE_PLANNERS:
        raise ValueError(
            f"planner {name!r} reads the truth, which a plan does not have; allowed: "
            f"{', '.join(p for p in PLANNERS if p not in TRUTH_AWARE_PLANNERS)}"
        )
    if name not in PLANNERS:
        raise ValueError(f"planner must be one of {', '.join(PLANNERS)}, got {name!r}")
    return name


def _check_mobile(evaluator: Any, cells: float, seed: int) -> None:
    """Raise if a vessel cannot make its first move on any of the 24 headings (boxed in)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", BoxedInWarning)  # said as the error below
        evaluator.env.reset(seed=seed, options={"scenario_index": 0})
    stuck = evaluator.env.survey.boxed_in()
    if not stuck.any():
        return
    v = int(np.flatnonzero(stuck)[0])
    raise ValueError(
        f"the start of vessel {v} is boxed in: no move of {cells:.2f} cells on any heading stays in the "
        "box and off land and barriers; allowed: a start with open water around it"
    )


def _policy_for(name: str, model: Any, env: Any, seed: int, assimilation: AssimilationConfig) -> Any:
    from sb3_ocean.evaluation import bind_policy

    if model is not None:
        expected = (
            env.observation_space(env.possible_agents[0])
            if hasattr(env, "possible_agents")
            else env.observation_space
        )
        space = getattr(model, "observation_space", None)
        if space is not None and getattr(space, "shape", None) != expected.shape:
            raise ValueError(
                f"model observes shape {space.shape} but this plan's env gives {expected.shape} "
                "(vessel count or observation options differ from training)"
            )
        return model
    from sb3_ocean.planners import planner_class, planner_parameters

    # The registry declares which planners take a seed and which plan by an error model.
    kwargs: dict[str, Any] = {"seed": seed} if planner_class(name).accepts_seed else {}
    if "assimilation" in planner_parameters(name):
        kwargs["assimilation"] = assimilation
    return bind_policy(name, env, kwargs)


def posterior_std(
    scenario: Scenario, samples: np.ndarray, config: AssimilationConfig, ensemble: np.ndarray | None = None
) -> tuple[np.ndarray, float]:
    """Expected analysis error std at each sample once all of ``samples`` are assimilated, and the
    prior's.

    :param scenario: the planning scenario (its background and grid)
    :param samples: SAMPLE_DTYPE rows on the scenario's truth frames
    :param config: the assimilation's error model
    :param ensemble: members on the forecast frames (N, Tb, ny, nx) for an ensemble or hybrid B
    :return: the std at each sample, K, (m,), and B's root-mean-square std over the window's sea cells
        and frames, ``sqrt(tr(B) / state size)``, K (``config.sigma_b`` for a static B)
    """
    from sb3_ocean.assimilation.metrics import analysis_members

    xb = interpolate_frames(scenario.background, scenario.background_times_h, scenario.truth_times_h)
    members = analysis_members(scenario, config, ensemble)
    result = analysis(
        xb,
        scenario.grid,
        scenario.truth_times_h,
        samples,
        config,
        sea=scenario.sea,
        compute_variance=True,
        ensemble=members,
    )
    assert result.variance is not None
    t = result.variance.shape[0]
    index, weight = bilinear_weights(scenario.grid, samples["x"], samples["y"])
    variance = np.nan_to_num(result.variance.reshape(t, -1), nan=0.0)
    values = (variance[samples["frame"][:, None], index] * weight).sum(axis=1)
    state_size = t * int(np.count_nonzero(scenario.sea))
    return np.sqrt(np.maximum(values, 0.0)), float(np.sqrt(result.prior_trace / state_size))


def run_survey(
    scenario: Scenario,
    starts: Sequence[VesselStart],
    opts: PlanOptions,
    planning: AssimilationConfig,
    members: Any = None,
    bar: Any = None,
) -> tuple[np.ndarray, float]:
    """Run the policy over ``scenario`` from ``starts``; returns the tracks and the speed in cells.

    :param members: the ensemble part of ``planning``'s B for ``scenario`` (an
        :class:`~sb3_ocean.assimilation.ensemble.EnsembleCovariance` of the user's members), or None for
        members drawn from the forecast
    :param bar: a progress bar (:func:`~sb3_ocean.evaluation.scenarios.progress_bar`) advanced by one
        at each of the survey's :data:`SURVEY_STEPS` steps, or None
    """
    from sb3_ocean.assimilation.ensemble import pinned_members

    if members is None:
        return _run_survey(scenario, starts, opts, planning, bar)
    with pinned_members(scenario, planning, members):
        return _run_survey(scenario, starts, opts, planning, bar)


class _StepCounter:
    """A policy that advances a progress bar after each ``predict`` (one survey step) of the one it wraps."""

    def __init__(self, policy: Any, bar: Any) -> None:
        self.policy = policy
        self.bar = bar

    def predict(self, *args: Any, **kwargs: Any) -> Any:
        result = self.policy.predict(*args, **kwargs)
        self.bar.update(1)
        return result


def _run_survey(
    scenario: Scenario,
    starts: Sequence[VesselStart],
    opts: PlanOptions,
    planning: AssimilationConfig,
    bar: Any = None,
) -> tuple[np.ndarray, float]:
    from sb3_ocean.evaluation import AssimilationEvaluator

    cells = speed_cells(opts.speed, scenario.grid)
    xy, headings = start_cells(starts, scenario)
    config = survey_config(scenario, xy, headings, cells)
    evaluator = AssimilationEvaluator([scenario], config=config, seed=opts.seed)
    _check_mobile(evaluator, cells, opts.seed)
    policy = _policy_for(opts.policy, opts.model, evaluator.env, opts.seed, planning)
    if bar is not None:
        policy = _StepCounter(policy, bar)
    tracks = evaluator.run_episode(policy, 0, deterministic=True).tracks
    return tracks, cells


def plan_progress(extra: int, enabled: bool) -> Any:
    """The progress bar of :func:`make_plan` and :func:`~sb3_ocean.planning.replan.replan`: the survey's
    :data:`SURVEY_STEPS` steps and ``extra`` steps around it, on stderr once they take over
    :data:`~sb3_ocean.evaluation.scenarios.PROGRESS_DELAY_S` (nothing when not ``enabled``).

    :param extra: steps besides the survey's (the posterior std, a re-plan's analysis), >= 0
    :param enabled: show it
    """
    from sb3_ocean.evaluation.scenarios import progress_bar

    return progress_bar(SURVEY_STEPS + extra, "plan", "step", enabled)


def default_assimilation(scenario: Scenario) -> AssimilationConfig:
    """The B and R a plan's posterior std uses by default: the survey env's for the scenario's season
    (:func:`~sb3_ocean.envs.assimilation_reward.assimilation_config_for`; R = 0.1 K)."""
    return assimilation_config_for(default_config(season=scenario.season, obs_error_std=0.0))


def as_time(value: str | np.datetime64 | None) -> np.datetime64 | None:
    """An ISO 8601 string or datetime64 as datetime64[s] (None stays None).

    :raises ValueError: naming the value when it is not a time
    """
    if value is None:
        return None
    try:
        parsed = np.datetime64(str(value).removesuffix("Z"), "s")
    except ValueError:
        raise ValueError(f"time must be ISO 8601 such as 2021-01-05T00:00, got {value!r}") from None
    if np.isnat(parsed):
        raise ValueError(f"time must be a valid ISO 8601 time, got {value!r}")
    return parsed


@dataclass(frozen=True)
class PlanOptions:
    """How a plan is made, validated on construction (the keywords of :func:`make_plan` and :func:`replan`).

    :param planner: a planner name of :data:`~sb3_ocean.planners.PLANNERS` except the truth-aware
        ones; None with no model: :data:`DEFAULT_PLANNER`
    :param model: a trained model with SB3's ``predict`` (trained for this vessel count), exclusive
        with ``planner``
    :param speed_kmh: vessel speed, km/h, > 0; None: the paper's (:func:`paper_speed_kmh`)
    :param seed: seed of seeded planners and of ensemble members drawn from the forecast, >= 0
    :param start_time: calendar time of hour 0 (for the waypoints' times), or None
    :param assimilation: the plan's error model: B and R of the expected posterior std and of the
        planners that plan by the analysis variance (planners taking an ``assimilation`` parameter); None:
        :func:`default_assimilation`
    :param ensemble: the user's members on the forecast frames (N, Tb, ny, nx) for an ensemble or hybrid
        ``assimilation`` (:func:`load_members`); they set the expected posterior std, while the variance
        planners, which cannot take members, plan under :func:`default_assimilation`
    """

    planner: str | None = None
    model: Any = None
    speed_kmh: float | None = None
    seed: int = 0
    start_time: str | np.datetime64 | None = None
    assimilation: AssimilationConfig | None = None
    ensemble: np.ndarray | None = None

    def __post_init__(self) -> None:
        check_policy(self.planner, self.model)
        seed = self.seed
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ValueError(f"PlanOptions.seed must be an integer >= 0, got {seed!r}")
        speed = self.speed_kmh
        if speed is not None and (isinstance(speed, bool) or not 0 < float(speed) < 200):
            raise ValueError(f"PlanOptions.speed_kmh must be None or in (0, 200) km/h, got {speed!r}")
        if self.assimilation is not None and not isinstance(self.assimilation, AssimilationConfig):
            raise ValueError(
                f"PlanOptions.assimilation must be an AssimilationConfig or None, "
                f"got {type(self.assimilation).__name__}"
            )
        object.__setattr__(self, "seed", int(seed))
        object.__setattr__(self, "start_time", as_time(self.start_time))

    @property
    def policy(self) -> str:
        """The planner's name, or the model's class name."""
        return check_policy(self.planner, self.model)

    @property
    def speed(self) -> float:
        """The speed, km/h (the paper's when none is given)."""
        return paper_speed_kmh() if self.speed_kmh is None else float(self.speed_kmh)

    def error_models(
        self, scenario: Scenario, user_members: bool = True
    ) -> tuple[AssimilationConfig, AssimilationConfig]:
        """``(B of the posterior std, B the variance planners plan under)`` for ``scenario``.

        :param user_members: the planners plan under the user's ensemble (pinned for the survey, as
            :func:`make_plan` does); False: under the default B (the re-plan's shifted window, which the
            members do not cover)
        """
        config = default_assimilation(scenario) if self.assimilation is None else self.assimilation
        if self.ensemble is not None and not user_members:
            return config, default_assimilation(scenario)
        return config, config

    def plan(
        self, scenario: Scenario, tracks: np.ndarray, std: tuple[np.ndarray, float], cells: float
    ) -> Plan:
        """The :class:`Plan` of planned ``tracks`` with their posterior and prior std
        (:func:`posterior_std`)."""
        return Plan(
            samples=tracks,
            posterior_std=std[0],
            prior_std=std[1],
            speed_kmh=self.speed,
            speed_cells=cells,
            policy=self.policy,
            start_time=as_time(self.start_time),
            grid=scenario.grid,
        )


def make_plan(
    forecast: Scenario, starts: Sequence[VesselStart], *, progress: bool = False, **options: Any
) -> Plan:
    """Plan a survey over the forecast alone (open loop: the whole window from the starts).

    :param forecast: a scenario whose background is the forecast, e.g. from :func:`load_forecast`
    :param starts: one :class:`VesselStart` per vessel
    :param progress: show a progress bar on stderr (the survey's steps, then the posterior std) once
        planning takes over 2 s, as SB3's ``learn(progress_bar=True)`` does for training; the plan is
        the same either way
    :param options: the fields of :class:`PlanOptions` (planner or model, speed_kmh, seed, start_time,
        assimilation, ensemble)
    :return: the :class:`Plan`
    :raises ValueError: one line naming the bad argument (a start on land, outside the box or boxed in, a
        truth-aware planner, a speed the grid cannot express)
    """
    opts = PlanOptions(**options)
    scenario = planning_scenario(forecast, opts.seed)
    config, planning = opts.error_models(scenario)
    with plan_progress(1, progress) as bar:
        members = None
        if opts.ensemble is not None and planning.uses_ensemble:
            from sb3_ocean.assimilation.metrics import analysis_members

            # The variance planners plan under the user's members, as the posterior std does.
            members = analysis_members(scenario, planning, opts.ensemble)
        tracks, cells = run_survey(scenario, starts, opts, planning, members, bar)
        std = posterior_std(scenario, tracks, config, opts.ensemble)
        bar.update(1)
    return opts.plan(scenario, tracks, std, cells)
