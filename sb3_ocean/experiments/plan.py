"""From a forecast to a plan a vessel can follow: waypoints in lon/lat and time, and daily re-planning.

A plan is the survey a policy (a classical planner or a trained model) would run over the forecast
alone. Nothing else is known at sea, so the planning scenario holds the forecast twice: as the
background and, in the truth slot the survey env requires, the forecast itself on the six-hourly
sampling frames (:func:`planning_scenario`). The innovation a vessel "sees" while planning is therefore
0, its expectation before sampling, and the sensor noise is switched off. Planners that read the truth
(:data:`~sb3_ocean.planners.base.TRUTH_AWARE_PLANNERS`, the oracle) are refused.

Each planned sample carries its expected posterior standard deviation: the analysis error the survey
would leave at that place and time once every planned sample (and, when re-planning, every sample
already taken) is assimilated under the assimilation's B. It depends on positions only, not on values.

Kinematics are the env's (eq. 1): one sample every 6 h, a move of ``speed_cells`` cells along one of 24
headings on a 15-degree lattice, turns of at most 45 degrees per step. A speed in knots or km/h is
converted with the grid's largest cell side (:func:`speed_cells`), so no leg asks more than that speed of
the vessel; on cells that are not square in km, legs along the shorter side are correspondingly shorter.

Re-planning (:func:`replan`) assimilates the samples taken so far into the forecast by optimal
interpolation (:mod:`sb3_ocean.assimilation`) and plans the rest of the window from each vessel's
reported position over the analysis.
"""

from __future__ import annotations

import csv
import dataclasses
import math
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from sb3_ocean.assimilation import AssimilationConfig, analysis
from sb3_ocean.envs.assimilation_reward import assimilation_config_for
from sb3_ocean.envs.config import HEADING_STEP_DEG, SurveyConfig, default_config, paper_grid
from sb3_ocean.envs.survey import obs_layout
from sb3_ocean.ocean.grid import KM_PER_DEG_LAT, Grid, bilinear_weights
from sb3_ocean.ocean.preprocessing import interpolate_frames
from sb3_ocean.ocean.samples import SAMPLE_DTYPE, empty_samples
from sb3_ocean.ocean.scenario import TRUTH_FRAMES, TRUTH_STEP_H, Scenario

#: Hours between planned samples (the env's step).
STEP_H = TRUTH_STEP_H
#: The paper's speed: 5 cells per 6-hour step on its 1/10-degree grid.
PAPER_SPEED_CELLS = 5.0
#: Speed units accepted by :func:`parse_speed`, in km/h per unit.
SPEED_UNITS: dict[str, float] = {
    "kn": 1.852,
    "kt": 1.852,
    "knots": 1.852,
    "km/h": 1.0,
    "kmh": 1.0,
    "m/s": 3.6,
}
#: The planner used when neither a planner nor a model is named.
DEFAULT_PLANNER = "greedy_variance"

_SPEED = re.compile(r"^\s*([0-9]*\.?[0-9]+(?:[eE][-+]?[0-9]+)?)\s*([a-zA-Z/]+)\s*$")


# -- speeds ------------------------------------------------------------------------------------------


def cell_size_km(grid: Grid) -> float:
    """The grid's largest cell side anywhere in the box, km: the height, or the width at the latitude
    nearest the equator (where a degree of longitude is longest)."""
    widest = float(np.cos(np.deg2rad(np.min(np.abs(grid.lat)))))
    return max(grid.dlat * KM_PER_DEG_LAT, grid.dlon * KM_PER_DEG_LAT * widest)


def paper_speed_kmh() -> float:
    """The paper's vessel speed, km/h: 5 cells per 6 h on the paper's grid (about 9.3 km/h, 5.0 kn)."""
    return PAPER_SPEED_CELLS * cell_size_km(paper_grid()) / STEP_H


def parse_speed(text: str) -> float:
    """A speed with its unit (``"10kn"``, ``"18km/h"``, ``"2.5 m/s"``) in km/h.

    :param text: a positive number followed by one of :data:`SPEED_UNITS`
    :raises ValueError: naming the accepted units
    """
    match = _SPEED.match(str(text))
    unit = match.group(2).lower() if match else ""
    if match is None or unit not in SPEED_UNITS:
        raise ValueError(
            f"speed must be a number with a unit ({', '.join(SPEED_UNITS)}), e.g. 10kn or 18km/h, "
            f"got {text!r}"
        )
    value = float(match.group(1)) * SPEED_UNITS[unit]
    if not 0 < value < 200:
        raise ValueError(f"speed must be in (0, 200) km/h, got {text!r}")
    return value


def speed_cells(speed_kmh: float, grid: Grid) -> float:
    """Cells a vessel at ``speed_kmh`` covers in one 6-hour step on ``grid`` (by :func:`cell_size_km`).

    :param speed_kmh: speed, km/h, > 0
    :param grid: the planning grid
    :raises ValueError: a speed that covers less than 1 cell per step or more than a third of the box
    """
    cells = float(speed_kmh) * STEP_H / cell_size_km(grid)
    ny, nx = grid.shape
    if not 1.0 <= cells <= max(nx, ny) / 3.0:
        raise ValueError(
            f"speed {speed_kmh:g} km/h is {cells:.2f} cells per {STEP_H:g} h on this grid "
            f"({cell_size_km(grid):.2f} km cells); allowed: 1 to {max(nx, ny) / 3.0:.1f} cells per step"
        )
    return cells


# -- starts ------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class VesselStart:
    """Where a vessel is when the plan begins.

    :param lon: longitude, degrees east
    :param lat: latitude, degrees north, in [-90, 90]
    :param heading_deg: compass heading, degrees clockwise from north, or None (towards the box centre);
        rounded to the env's 15-degree lattice
    """

    lon: float
    lat: float
    heading_deg: float | None = None

    def __post_init__(self) -> None:
        for name in ("lon", "lat", "heading_deg"):
            value = getattr(self, name)
            if value is None and name == "heading_deg":
                continue
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ValueError(f"VesselStart.{name} must be a finite number (degrees), got {value!r}")
        if not -90 <= self.lat <= 90:
            raise ValueError(f"VesselStart.lat must lie in [-90, 90] degrees, got {self.lat}")

    @classmethod
    def parse(cls, text: str) -> VesselStart:
        """``"LON,LAT"`` or ``"LON,LAT,HEADING"`` (degrees; heading clockwise from north)."""
        parts = [p.strip() for p in str(text).split(",")]
        try:
            values = [float(p) for p in parts]
        except ValueError:
            values = []
        if len(values) not in (2, 3):
            raise ValueError(f"start must be LON,LAT or LON,LAT,HEADING in degrees, got {text!r}")
        return cls(values[0], values[1], values[2] if len(values) == 3 else None)


def _env_heading(start: VesselStart, x: float, y: float, grid: Grid) -> float:
    """The start heading on the env's lattice: degrees counter-clockwise from east, a multiple of 15."""
    if start.heading_deg is None:
        ny, nx = grid.shape
        dx, dy = (nx - 1) / 2.0 - x, (ny - 1) / 2.0 - y
        ccw = math.degrees(math.atan2(dy, dx)) if math.hypot(dx, dy) > 1e-9 else 0.0
    else:
        ccw = 90.0 - start.heading_deg
    return float((round(ccw / HEADING_STEP_DEG) * HEADING_STEP_DEG) % 360.0)


def start_cells(starts: Sequence[VesselStart], scenario: Scenario) -> tuple[np.ndarray, tuple[float, ...]]:
    """Cell coordinates (n, 2) and env headings of the starts, each checked against the scenario.

    :raises ValueError: a start outside the box, on land or in a barrier cell (naming the vessel)
    """
    grid = scenario.grid
    if not starts:
        raise ValueError("starts must hold at least one vessel start")
    xy = np.empty((len(starts), 2))
    headings = []
    for v, start in enumerate(starts):
        if not isinstance(start, VesselStart):
            raise ValueError(f"starts[{v}] must be a VesselStart, got {type(start).__name__}")
        x, y = (float(c) for c in grid.lonlat_to_xy(start.lon, start.lat))
        where = f"the start of vessel {v} ({start.lon:g}, {start.lat:g})"
        if not bool(grid.contains_xy(x, y)):
            raise ValueError(
                f"{where} lies outside the box (lon {grid.lon[0]:g}..{grid.lon[-1]:g}, lat "
                f"{grid.lat[0]:g}..{grid.lat[-1]:g} degrees, cell centres)"
            )
        index, weight = bilinear_weights(grid, np.array([x]), np.array([y]))
        wet = scenario.sea.reshape(-1)[index[weight > 0]].all()
        if scenario.barrier[round(y), round(x)] or not wet:
            kind = "land" if not wet or not scenario.sea[round(y), round(x)] else "a barrier cell"
            raise ValueError(f"{where} lies on {kind}: allowed: a water cell of the forecast")
        xy[v] = (x, y)
        headings.append(_env_heading(start, x, y, grid))
    return xy, tuple(headings)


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
    """Read a forecast file (any shape :mod:`sb3_ocean.ocean.io` reads) and its window start.

    :param path: the forecast netCDF file
    :param variable: its SST variable, or None to search the known names
    :param box: ``(lon_min, lon_max, lat_min, lat_max)``, degrees (cell edges), or None: the file's extent
    :param resolution: target cell size, degrees, or None: the file's
    :param window_start: calendar time of hour 0 (ISO), or None: the file's first time
    :param season: season, or None: from the start month
    :return: the forecast scenario (truth = forecast) and the calendar time of hour 0
    """
    from sb3_ocean.ocean.io import first_time, read_forecast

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
    from sb3_ocean.ocean.io import read_members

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

    :param samples: SAMPLE_DTYPE rows ordered by frame then vessel; ``value`` and ``background`` are the
        forecast (or analysis) there, degC; ``time_h`` hours since the window start
    :param posterior_std: expected analysis error standard deviation at each sample, K, shape (m,)
    :param prior_std: background error standard deviation of the assimilation's B, K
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


def _check_mobile(
    evaluator: Any, scenario: Scenario, xy: np.ndarray, headings: tuple[float, ...], cells: float, seed: int
) -> None:
    """Raise if a vessel cannot make its first move on any of the 24 headings (boxed in)."""
    from sb3_ocean.experiments.evaluation import AssimilationEvaluator

    legal = obs_layout(TRUTH_FRAMES, len(xy))["legal"]
    free = np.zeros(len(xy), dtype=bool)
    # The 7 moves of a heading span +-45 degrees: headings 0, 105, 210 and 315 degrees cover all 24.
    for turn in (0.0, 105.0, 210.0, 315.0):
        rotated = tuple((h + turn) % 360.0 for h in headings)
        probe = (
            evaluator
            if turn == 0.0
            else AssimilationEvaluator(
                [scenario], config=survey_config(scenario, xy, rotated, cells), seed=seed
            )
        )
        obs, _ = probe.env.reset(seed=seed, options={"scenario_index": 0})
        batch = np.atleast_2d(np.stack(list(obs.values())) if isinstance(obs, dict) else obs)
        free |= batch[:, legal].any(axis=1)
        if free.all():
            return
    v = int(np.flatnonzero(~free)[0])
    raise ValueError(
        f"the start of vessel {v} is boxed in: no move of {cells:.2f} cells on any heading stays in the "
        "box and off land and barriers; allowed: a start with open water around it"
    )


def _policy_for(name: str, model: Any, env: Any, seed: int, assimilation: AssimilationConfig) -> Any:
    from sb3_ocean.experiments.evaluation import bind_policy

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
) -> np.ndarray:
    """Expected analysis error std at each sample once all of ``samples`` are assimilated, K, (m,).

    :param scenario: the planning scenario (its background and grid)
    :param samples: SAMPLE_DTYPE rows on the scenario's truth frames
    :param config: the assimilation's error model
    :param ensemble: members on the forecast frames (N, Tb, ny, nx) for an ensemble or hybrid B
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
    return np.sqrt(np.maximum(values, 0.0))


def _run_survey(
    scenario: Scenario, starts: Sequence[VesselStart], opts: PlanOptions, planning: AssimilationConfig
) -> tuple[np.ndarray, float]:
    """Run the policy over ``scenario`` from ``starts``; returns the tracks and the speed in cells."""
    from sb3_ocean.experiments.evaluation import AssimilationEvaluator

    cells = speed_cells(opts.speed, scenario.grid)
    xy, headings = start_cells(starts, scenario)
    config = survey_config(scenario, xy, headings, cells)
    evaluator = AssimilationEvaluator([scenario], config=config, seed=opts.seed)
    _check_mobile(evaluator, scenario, xy, headings, cells, opts.seed)
    policy = _policy_for(opts.policy, opts.model, evaluator.env, opts.seed, planning)
    tracks, _, _, _ = evaluator.run_episode(policy, 0, deterministic=True)
    return tracks, cells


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

    :param planner: a planner name of :data:`~sb3_ocean.planners.base.PLANNERS` except the truth-aware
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

    def error_models(self, scenario: Scenario) -> tuple[AssimilationConfig, AssimilationConfig]:
        """``(B of the posterior std, B the variance planners plan under)`` for ``scenario``."""
        config = default_assimilation(scenario) if self.assimilation is None else self.assimilation
        # The variance planners draw their own members: with a user ensemble they plan under the static B.
        return config, config if self.ensemble is None else default_assimilation(scenario)

    def plan(self, scenario: Scenario, tracks: np.ndarray, std: np.ndarray, cells: float) -> Plan:
        """The :class:`Plan` of planned ``tracks`` with their posterior ``std``."""
        config, _ = self.error_models(scenario)
        return Plan(
            samples=tracks,
            posterior_std=std,
            prior_std=config.sigma_b,
            speed_kmh=self.speed,
            speed_cells=cells,
            policy=self.policy,
            start_time=as_time(self.start_time),
            grid=scenario.grid,
        )


def make_plan(forecast: Scenario, starts: Sequence[VesselStart], **options: Any) -> Plan:
    """Plan a survey over the forecast alone (open loop: the whole window from the starts).

    :param forecast: a scenario whose background is the forecast, e.g. from :func:`load_forecast`
    :param starts: one :class:`VesselStart` per vessel
    :param options: the fields of :class:`PlanOptions` (planner or model, speed_kmh, seed, start_time,
        assimilation, ensemble)
    :return: the :class:`Plan`
    :raises ValueError: one line naming the bad argument (a start on land, outside the box or boxed in, a
        truth-aware planner, a speed the grid cannot express)
    """
    opts = PlanOptions(**options)
    scenario = planning_scenario(forecast, opts.seed)
    config, planning = opts.error_models(scenario)
    tracks, cells = _run_survey(scenario, starts, opts, planning)
    return opts.plan(scenario, tracks, posterior_std(scenario, tracks, config, opts.ensemble), cells)


# -- re-planning -------------------------------------------------------------------------------------


def observation_samples(
    scenario: Scenario, time_h: Any, lon: Any, lat: Any, value: Any, vessel: Any = None
) -> np.ndarray:
    """Samples taken at sea as SAMPLE_DTYPE rows on the scenario's frames (each time snapped to the
    nearest 6-hourly frame, at most 3 h away).

    :param scenario: the forecast scenario
    :param time_h: hours since the window start, (m,), inside the window
    :param lon: degrees east, (m,)
    :param lat: degrees north, (m,)
    :param value: measured SST, degC, (m,)
    :param vessel: vessel index per sample, or None (0)
    :raises ValueError: naming the first sample outside the window, outside the box or next to land
    """
    grid = scenario.grid
    arrays = [np.atleast_1d(np.asarray(a, dtype=np.float64)) for a in (time_h, lon, lat, value)]
    m = arrays[0].size
    if m == 0 or any(a.shape != (m,) for a in arrays):
        raise ValueError("observations must be non-empty 1-D arrays of equal length (time, lon, lat, value)")
    t, lon_, lat_, val = arrays
    if not all(np.all(np.isfinite(a)) for a in arrays):
        raise ValueError("observations contain NaN or infinite values")
    times = scenario.truth_times_h
    frame = np.rint((t - times[0]) / STEP_H).astype(np.int64)
    outside = (frame < 0) | (frame >= times.size) | (t < times[0] - 1e-9) | (t > times[-1] + 1e-9)
    if outside.any():
        k = int(np.flatnonzero(outside)[0])
        raise ValueError(
            f"observations[{k}]: time {t[k]:g} h lies outside the window [{times[0]:g}, {times[-1]:g}] h"
        )
    x, y = grid.lonlat_to_xy(lon_, lat_)
    inside = grid.contains_xy(x, y)
    if not inside.all():
        k = int(np.flatnonzero(~inside)[0])
        raise ValueError(f"observations[{k}] at ({lon_[k]:g}, {lat_[k]:g}) lies outside the box")
    index, weight = bilinear_weights(grid, x, y)
    wet = (scenario.sea.reshape(-1)[index] | (weight == 0)).all(axis=1)
    if not wet.all():
        k = int(np.flatnonzero(~wet)[0])
        raise ValueError(
            f"observations[{k}] at ({lon_[k]:g}, {lat_[k]:g}) lies on or next to land "
            "(its bilinear stencil touches a land cell)"
        )
    rows = empty_samples(m)
    rows["vessel"] = 0 if vessel is None else np.asarray(vessel, dtype=np.int32)
    rows["frame"] = frame
    rows["time_h"] = times[frame]
    rows["lon"], rows["lat"] = grid.xy_to_lonlat(x, y)
    rows["x"], rows["y"] = x, y
    rows["value"] = val
    xb = interpolate_frames(scenario.background, scenario.background_times_h, times)
    rows["background"] = (xb.reshape(times.size, -1)[frame[:, None], index] * weight).sum(axis=1)
    return rows


def read_observations(path: str | Path, scenario: Scenario, start_time: np.datetime64 | None) -> np.ndarray:
    """Read an observations CSV (columns ``time, lon, lat, value``, optional ``vessel``) into samples.

    ``time`` is ISO 8601 (needs ``start_time``) or hours since the window start.

    :param path: the CSV file
    :param scenario: the forecast scenario
    :param start_time: calendar time of hour 0, or None
    :raises ValueError: naming the file, line and column
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"observations file {str(path)!r} does not exist")
    with path.open(newline="", encoding="utf-8") as f:
        reader = csv.DictReader(f)
        fields = [c.strip().lower() for c in reader.fieldnames or []]
        missing = [c for c in ("time", "lon", "lat", "value") if c not in fields]
        if missing:
            raise ValueError(
                f"observations file {str(path)!r}: missing column(s) {missing}; "
                "required: time, lon, lat, value (optional: vessel)"
            )
        columns: dict[str, list[float]] = {c: [] for c in ("time", "lon", "lat", "value", "vessel")}
        for line, raw in enumerate(reader, start=2):
            row = {str(k).strip().lower(): (v or "").strip() for k, v in raw.items()}
            try:
                columns["time"].append(_hours(row["time"], start_time))
                for c in ("lon", "lat", "value"):
                    columns[c].append(float(row[c]))
                columns["vessel"].append(float(row.get("vessel") or 0))
            except ValueError as err:
                raise ValueError(f"observations file {str(path)!r} line {line}: {err}") from None
    if not columns["time"]:
        raise ValueError(f"observations file {str(path)!r} has no rows")
    return observation_samples(
        scenario,
        columns["time"],
        columns["lon"],
        columns["lat"],
        columns["value"],
        np.asarray(columns["vessel"], dtype=np.int64),
    )


def _hours(text: str, start_time: np.datetime64 | None) -> float:
    try:
        return float(text)
    except ValueError:
        pass
    try:
        when = np.datetime64(text.replace("Z", ""), "s")
    except ValueError:
        raise ValueError(f"time {text!r} is neither ISO 8601 nor hours since the window start") from None
    if start_time is None:
        raise ValueError(f"time {text!r} is a calendar time but the window start is unknown")
    return float((when - start_time) / np.timedelta64(1, "h"))


def replan_frame(observations: np.ndarray, every_h: float, n_frames: int = TRUTH_FRAMES) -> int:
    """The frame a re-plan starts at: the first multiple of ``every_h`` after the last sample taken.

    :param observations: the samples so far (SAMPLE_DTYPE)
    :param every_h: re-planning interval, hours, a positive multiple of 6
    :param n_frames: frames of the window
    :raises ValueError: an interval that is not a multiple of 6 h, or no window left to plan
    """
    steps = every_h / STEP_H
    if not every_h > 0 or abs(steps - round(steps)) > 1e-9:
        raise ValueError(f"replan interval must be a positive multiple of {STEP_H:g} h, got {every_h:g} h")
    last = float(np.max(observations["time_h"]))
    frame = (math.floor(last / every_h + 1e-9) + 1) * round(steps)
    if frame >= n_frames - 1:
        raise ValueError(
            f"the samples reach {last:g} h: the next re-plan at {frame * STEP_H:g} h leaves no "
            f"step of the {(n_frames - 1) * STEP_H:g} h window to plan"
        )
    return frame


def remaining_scenario(forecast: Scenario, fields: np.ndarray, frame: int, seed: int) -> Scenario:
    """The window from ``frame`` on as a planning scenario of the env's 21 frames.

    Frames ``frame .. 20`` of ``fields`` (on the truth frames) become frames ``0 .. 20 - frame``; the
    last is repeated to fill the 21 the env steps through (those steps are cut from the plan).

    :param forecast: the forecast scenario (grid and masks)
    :param fields: the field to plan on, degC, (21, ny, nx) on the truth frames (the analysis)
    :param frame: the frame the re-plan starts at, 1..19
    :param seed: the scenario's seed
    """
    rest = fields[frame:]
    padded = np.concatenate([rest, np.repeat(rest[-1:], frame, axis=0)])
    times = forecast.truth_times_h - forecast.truth_times_h[0]
    return Scenario(
        grid=forecast.grid,
        truth=padded,
        background=padded,
        sea=forecast.sea,
        barrier=forecast.barrier,
        truth_times_h=times,
        background_times_h=times,
        season=forecast.season,
        seed=int(seed),
        provenance=f"re-plan from frame {frame}: {forecast.provenance}",
    )


def replan(
    forecast: Scenario,
    observations: np.ndarray,
    positions: Sequence[VesselStart],
    *,
    frame: int,
    **options: Any,
) -> Plan:
    """Plan the rest of the window from the vessels' reported positions, over the forecast corrected by
    the samples taken so far.

    1. the samples so far are assimilated into the forecast (optimal interpolation over the window,
       :func:`sb3_ocean.assimilation.analysis`): the analysis corrects every frame, the later ones
       through B's time correlation;
    2. the policy plans frames ``frame .. 20`` over the analysis, from ``positions``;
    3. each planned sample gets its expected posterior std given the samples so far *and* the plan.

    The planners see the analysis as a new forecast; their B is the prior again (what the samples so
    far did to the error variance is not passed to them), while the reported posterior std includes it.

    :param forecast: the forecast scenario (background = forecast; its truth is ignored)
    :param observations: samples taken so far, SAMPLE_DTYPE on the forecast's frames (e.g. from
        :func:`read_observations`), all before ``frame``
    :param positions: each vessel's position at the re-plan time (and heading)
    :param frame: the truth frame the re-plan starts at, 1..19 (:func:`replan_frame`)
    :param options: the fields of :class:`PlanOptions`, as for :func:`make_plan`
    :return: the plan of frames ``frame .. 20`` (times and frames those of the whole window)
    """
    from sb3_ocean.assimilation.metrics import analysis_members
    from sb3_ocean.ocean.samples import check_samples

    opts = PlanOptions(**options)
    n = forecast.truth_times_h.size
    if isinstance(frame, bool) or not isinstance(frame, (int, np.integer)) or not 1 <= frame <= n - 2:
        raise ValueError(f"frame must be an integer in [1, {n - 2}], got {frame!r}")
    observations = check_samples(observations, "observations")
    if observations.size == 0:
        raise ValueError("observations is empty: re-planning needs the samples taken so far")
    if observations["frame"].max() >= frame:
        raise ValueError(
            f"observations reach frame {int(observations['frame'].max())}: all must be before "
            f"the re-plan frame {frame}"
        )
    base = planning_scenario(forecast, opts.seed)
    config, planning = opts.error_models(base)
    members = analysis_members(base, config, opts.ensemble)
    xa = analysis(
        base.truth,
        base.grid,
        base.truth_times_h,
        observations,
        config,
        sea=base.sea,
        compute_variance=False,
        ensemble=members,
    ).mean
    tracks, cells = _run_survey(remaining_scenario(base, xa, frame, opts.seed), positions, opts, planning)
    tracks = tracks[tracks["frame"] <= n - 1 - frame].copy()
    tracks["frame"] += frame
    tracks["time_h"] = base.truth_times_h[tracks["frame"]]
    with_obs = np.concatenate([observations, tracks]).astype(SAMPLE_DTYPE)
    std = posterior_std(base, with_obs, config, opts.ensemble)[observations.size :]
    return opts.plan(base, tracks, std, cells)
