"""Re-planning at sea: the samples taken so far, read and put on the window's frames, assimilated into
the forecast, and the rest of the window planned from the vessels' reported positions.

Part of :mod:`sb3_ocean.planning` (which exports these names).
"""

from __future__ import annotations

import csv
import math
import re
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from sb3_ocean.assimilation import analysis
from sb3_ocean.ocean.grid import bilinear_weights
from sb3_ocean.ocean.preprocessing import interpolate_frames
from sb3_ocean.ocean.samples import SAMPLE_DTYPE, empty_samples
from sb3_ocean.ocean.scenario import TRUTH_FRAMES, Scenario
from sb3_ocean.planning.plan import (
    Plan,
    PlanOptions,
    plan_progress,
    planning_scenario,
    posterior_std,
    run_survey,
)
from sb3_ocean.planning.vessels import STEP_H, VesselStart, grid_longitude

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
    x, y = grid.lonlat_to_xy(grid_longitude(lon_, grid), lat_)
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


def _forecast_at(scenario: Scenario, samples: np.ndarray) -> np.ndarray:
    """The forecast (``scenario.truth`` of a planning scenario) at samples' frames and positions, degC."""
    index, weight = bilinear_weights(scenario.grid, samples["x"], samples["y"])
    values = scenario.truth.reshape(scenario.truth_times_h.size, -1)[samples["frame"][:, None], index]
    # A land corner has weight 0 and a NaN value: it adds nothing.
    return np.where(weight > 0, values * weight, 0.0).sum(axis=1)


def read_observations(
    path: str | Path, scenario: Scenario, start_time: np.datetime64 | None, n_vessels: int | None = None
) -> np.ndarray:
    """Read an observations CSV (columns ``time, lon, lat, value``, optional ``vessel``) into samples.

    ``time`` is ISO 8601 (needs ``start_time``) or hours since the window start.

    :param path: the CSV file
    :param scenario: the forecast scenario
    :param start_time: calendar time of hour 0, or None
    :param n_vessels: the fleet's size: a ``vessel`` outside ``0..n_vessels - 1`` is refused (None: any
        vessel number >= 0)
    :raises ValueError: naming the file, line and column
    """
    path = Path(path)
    label = f"observations file {str(path)!r}"
    if path.is_dir():
        raise ValueError(f"{label} is a directory, not a CSV file")
    if not path.is_file():
        raise ValueError(f"{label} does not exist")
    columns: dict[str, list[float]] = {c: [] for c in ("time", "lon", "lat", "value", "vessel")}
    line = 1
    try:
        with path.open(newline="", encoding="utf-8") as f:
            reader = csv.DictReader(f)
            fields = [c.strip().lower() for c in reader.fieldnames or []]
            missing = [c for c in ("time", "lon", "lat", "value") if c not in fields]
            if missing:
                raise ValueError(
                    f"{label}: missing column(s) {missing}; "
                    "required: time, lon, lat, value (optional: vessel)"
                )
            for line, raw in enumerate(reader, start=2):
                row = {str(k).strip().lower(): (v or "").strip() for k, v in raw.items()}
                try:
                    columns["time"].append(_hours(row["time"], start_time))
                    for c in ("lon", "lat", "value"):
                        value = float(row[c])
                        if not math.isfinite(value):
                            raise ValueError(f"{c} must be a finite number, got {row[c]!r}")
                        columns[c].append(value)
                    columns["vessel"].append(_vessel(row.get("vessel") or "0", n_vessels))
                except ValueError as err:
                    raise ValueError(f"{label} line {line}: {err}") from None
    except UnicodeDecodeError:
        raise ValueError(f"{label} is not a UTF-8 text CSV file (line {line + 1})") from None
    except csv.Error as err:
        raise ValueError(f"{label} line {line + 1} is not CSV: {err}") from None
    if not columns["time"]:
        raise ValueError(f"observations file {str(path)!r} has no rows")
    try:
        return observation_samples(
            scenario,
            columns["time"],
            columns["lon"],
            columns["lat"],
            columns["value"],
            np.asarray(columns["vessel"], dtype=np.int64),
        )
    except ValueError as err:
        # "observations[k]: ..." names the k-th data row: the file's line k + 2 (after the header).
        found = re.match(r"observations\[(\d+)\](.*)", str(err), flags=re.DOTALL)
        if found is None:
            raise
        line = int(found.group(1)) + 2
        raise ValueError(f"observations file {str(path)!r} line {line}{found.group(2)}") from None


def _vessel(text: str, n_vessels: int | None) -> int:
    try:
        number = float(text)
    except ValueError:
        number = math.nan
    if not (math.isfinite(number) and number.is_integer()):
        raise ValueError(f"vessel must be an integer >= 0, got {text!r}")
    vessel = int(number)
    if vessel < 0 or (n_vessels is not None and vessel >= n_vessels):
        allowed = ">= 0" if n_vessels is None else f"0..{n_vessels - 1} (one per vessel start)"
        raise ValueError(f"vessel {vessel} does not exist; allowed: {allowed}")
    return vessel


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
    progress: bool = False,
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
    :param progress: show a progress bar on stderr (the analysis, the survey's steps, the posterior
        std) once re-planning takes over 2 s; the plan is the same either way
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
    # The planners plan the shifted window under the default B (the user's members cover the whole one).
    config, planning = opts.error_models(base, user_members=False)
    with plan_progress(2, progress) as bar:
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
        bar.update(1)
        rest = remaining_scenario(base, xa, frame, opts.seed)
        tracks, cells = run_survey(rest, positions, opts, planning, bar=bar)
        tracks = tracks[tracks["frame"] <= n - 1 - frame].copy()
        tracks["frame"] += frame
        tracks["time_h"] = base.truth_times_h[tracks["frame"]]
        # The remaining window was planned on the analysis; the waypoints' forecast SST is the forecast's.
        tracks["background"] = _forecast_at(base, tracks)
        with_obs = np.concatenate([observations, tracks]).astype(SAMPLE_DTYPE)
        std, prior = posterior_std(base, with_obs, config, opts.ensemble)
        bar.update(1)
    return opts.plan(base, tracks, (std[observations.size :], prior), cells)
