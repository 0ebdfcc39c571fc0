"""Options of the netCDF reader, validated on construction (numpy only: no xarray here).

:class:`ReadOptions` holds what :func:`~sb3_ocean.ocean.netcdf.read.read_scenario` takes besides the
sources: which variables, the target box and resolution, the window start, the truth and background
frames (step and count: any source time step is resampled onto them, linearly in time), and the season.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from sb3_ocean.ocean.regrid import Box
from sb3_ocean.ocean.scenario import SEASONS, check_season


@dataclass(frozen=True)
class ReadOptions:
    """Validated options of :func:`read_scenario` (see there for each field's meaning).

    :param variable: SST variable of the truth source, or None to search :data:`SST_ALIASES`
    :param background_variable: SST variable of the background source, or None (``variable``, then aliases)
    :param box: ``(lon_min, lon_max, lat_min, lat_max)``, degrees, cell *edges* of the target grid;
        longitudes in -180..180 or 0..360; stored normalised so that ``lon_min`` lies in [-180, 180)
    :param resolution: target cell size, degrees, or None for the median source spacing
    :param start: calendar time of the window start, or None for the truth's first time
    :param background_start: where the background frames are taken from, or None (= ``start``)
    :param truth_step_h: hours between truth frames, or None (6 h; a scenario file's own frames); the
        source's frames (3-hourly, daily, ...) are interpolated linearly in time onto these
    :param n_truth_frames: number of truth frames, >= 2, or None (21; a scenario file's own frames)
    :param background_step_h: hours between background frames, or None (12 h; a scenario file's own)
    :param n_background_frames: number of background frames, or None (11; a scenario file's own)
    :param season: one of :data:`SEASONS`, or None to infer it from the start month
    """

    variable: str | None = None
    background_variable: str | None = None
    box: Box | None = None
    resolution: float | None = None
    start: np.datetime64 | None = None
    background_start: np.datetime64 | None = None
    truth_step_h: float | None = None
    n_truth_frames: int | None = None
    background_step_h: float | None = None
    n_background_frames: int | None = None
    season: str | None = None

    def __post_init__(self) -> None:
        for name in ("variable", "background_variable"):
            value = getattr(self, name)
            if value is not None and (not isinstance(value, str) or not value):
                raise ValueError(f"{name} must be a non-empty variable name or None, got {value!r}")
        if self.box is not None:
            object.__setattr__(self, "box", check_box(self.box))
        if self.resolution is not None:
            resolution = float(self.resolution)
            if not np.isfinite(resolution) or not 0 < resolution <= 10:
                raise ValueError(
                    f"resolution must be a cell size in (0, 10] degrees or None, got {self.resolution}"
                )
            object.__setattr__(self, "resolution", resolution)
        for name in ("start", "background_start"):
            object.__setattr__(self, name, parse_time(name, getattr(self, name)))
        for name in ("truth_step_h", "background_step_h"):
            value = getattr(self, name)
            if value is not None:
                step = float(value)
                if not np.isfinite(step) or step <= 0:
                    raise ValueError(f"{name} must be a positive number of hours or None, got {value}")
                object.__setattr__(self, name, step)
        for name in ("n_truth_frames", "n_background_frames"):
            value = getattr(self, name)
            if value is not None:
                if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 2:
                    raise ValueError(f"{name} must be an integer >= 2 or None, got {value!r}")
                object.__setattr__(self, name, int(value))
        if self.season is not None:
            check_season(self.season)


def check_box(box: Any) -> Box:
    try:
        values = tuple(float(v) for v in box)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"box must be 4 numbers (lon_min, lon_max, lat_min, lat_max), got {box!r}") from exc
    if len(values) != 4 or not all(np.isfinite(values)):
        raise ValueError(f"box must be 4 finite numbers (lon_min, lon_max, lat_min, lat_max), got {box!r}")
    lon_min, lon_max, lat_min, lat_max = values
    if not lon_min < lon_max <= lon_min + 360:
        raise ValueError(
            f"box must have lon_min < lon_max <= lon_min + 360 degrees, got {lon_min}, {lon_max}"
        )
    if not -90 <= lat_min < lat_max <= 90:
        raise ValueError(f"box must have -90 <= lat_min < lat_max <= 90 degrees, got {lat_min}, {lat_max}")
    if not -180 <= lon_min <= 360:
        raise ValueError(f"box lon_min must lie in [-180, 360] degrees, got {lon_min}")
    # One convention inside the package: the box starts in [-180, 180) and must not cross the
    # antimeridian, because Grid longitudes are increasing values in -180..180.
    shift = 360.0 if lon_min >= 180 else 0.0
    lon_min, lon_max = lon_min - shift, lon_max - shift
    if lon_max > 180:
        raise ValueError(
            f"box crosses the antimeridian (lon {box[0]}..{box[1]}); grids are -180..180 degrees: "
            "split the box or choose one on one side of 180"
        )
    return (lon_min, lon_max, lat_min, lat_max)


def parse_time(name: str, value: Any) -> np.datetime64 | None:
    if value is None:
        return None
    try:
        parsed = np.datetime64(value, "s")
    except (TypeError, ValueError) as exc:
        raise ValueError(
            f"{name} must be an ISO time such as '2021-01-15T00:00' or a datetime64, got {value!r}"
        ) from exc
    if np.isnat(parsed):
        raise ValueError(f"{name} must be a valid time, got {value!r}")
    return parsed


def infer_season(time: np.datetime64, lat: float = 0.0) -> str:
    """Meteorological season of a calendar time (DJF winter, MAM spring, JJA summer, SON autumn).

    :param time: a calendar time
    :param lat: latitude of the region, degrees north; south of the equator the seasons are swapped
        (January is summer there), so the season presets keep their physical meaning
    :return: one of :data:`SEASONS`
    """
    month = int(str(np.asarray(time).astype("datetime64[M]"))[5:7])
    index = (month % 12) // 3  # Dec, Jan, Feb -> 0 (winter); Mar-May -> 1; ...
    if lat < 0:
        index = (index + 2) % 4
    return SEASONS[index]

