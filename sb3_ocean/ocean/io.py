"""Read CF netCDF SST products into a :class:`~sb3_ocean.ocean.scenario.Scenario`, write one back.

This is the only module of the package that imports xarray / netCDF4 (the layer rule in DESIGN.md).

Reading (:func:`read_scenario`) turns a truth product (a nature run, an analysis) and a background
product (the forecast the vessels plan on) into the package's scenario:

1. the SST variable is found by name (:data:`SST_ALIASES`: OISST ``sst``, GHRSST ``analysed_sst``,
   CMEMS ``thetao``, ROMS ``temp``, HYCOM ``water_temp``, NEMO ``tos``) or by CF ``standard_name``;
   packed values (``scale_factor``/``add_offset``/``_FillValue``) are decoded by xarray's CF decoder;
2. the units attribute decides Kelvin or Celsius (:data:`KELVIN_UNITS`, :data:`CELSIUS_UNITS`);
3. a vertical dimension is reduced to its surface level: the level whose coordinate is closest to
   zero, i.e. the shallowest z-level (``zlev``, ``depth``) and the last ROMS ``s_rho`` level (s = 0 is
   the free surface);
4. longitudes are normalised to -180..180 (around the box's centre when a box is given, so a box
   east of 180 given in 0-360 degrees works), latitudes sorted south to north;
5. the field is put on a regular grid: a regular source grid is used as it is (no box and no
   resolution) or interpolated bilinearly; a curvilinear source grid (ROMS ``lon_rho``/``lat_rho``,
   NEMO ``nav_lon``/``nav_lat``) is interpolated linearly on triangles of its own mesh (each cell
   of four neighbouring centres split in two), so nothing is invented outside the mesh or across a
   concave coastline or domain corner, as a convex-hull triangulation would;
6. frames are interpolated linearly in time onto the window: 21 six-hourly truth frames and 11
   twelve-hourly background frames by default (the paper's setting).

Interpolation is conservative about land: a target value is NaN as soon as one source value with a
non-zero weight is NaN, so land (NaN / ``_FillValue``) grows by at most one source cell and never
leaks a fill value into the sea. A cell is sea when the truth and the background are both finite in
every frame of the window.

Writing (:func:`write_scenario`) produces a CF-1.8 file that :func:`read_scenario` reads back to an
equal scenario (values, grid, times, masks, season, seed, provenance).
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import xarray as xr
from scipy.spatial import cKDTree

from sb3_ocean.ocean.grid import Grid
from sb3_ocean.ocean.scenario import (
    FORECAST_FRAMES,
    FORECAST_STEP_H,
    SEASONS,
    TRUTH_FRAMES,
    TRUTH_STEP_H,
    Scenario,
    check_season,
)

#: SST variable names tried in order when ``variable`` is not given.
SST_ALIASES: tuple[str, ...] = ("sst", "analysed_sst", "thetao", "temp", "water_temp", "tos")
#: CF standard names accepted when no alias matches.
SST_STANDARD_NAMES: tuple[str, ...] = (
    "sea_surface_temperature",
    "sea_surface_foundation_temperature",
    "sea_surface_subskin_temperature",
    "sea_water_potential_temperature",
    "sea_water_temperature",
    "sea_water_conservative_temperature",
)
#: Unit strings read as Kelvin (converted by subtracting 273.15).
KELVIN_UNITS: frozenset[str] = frozenset({"k", "kelvin", "kelvins", "degk", "deg_k", "degree_k", "degrees_k"})
#: Unit strings read as degrees Celsius.
CELSIUS_UNITS: frozenset[str] = frozenset(
    {
        "c",
        "°c",
        "celsius",
        "degc",
        "deg_c",
        "deg c",
        "degree_c",
        "degrees_c",
        "degree c",
        "degrees c",
        "degree_celsius",
        "degrees_celsius",
        "degree celsius",
        "degrees celsius",
        "deg celsius",
    }
)
KELVIN_OFFSET = 273.15
#: Plausible SST, degC: a value outside this range after unit conversion means a wrong units attribute.
SST_RANGE_C = (-5.0, 45.0)

_TIME_NAMES = ("time", "ocean_time", "time_counter", "valid_time", "t", "mt")
_VERTICAL_NAMES = ("zlev", "depth", "s_rho", "s_w", "deptht", "lev", "level", "z", "depthu", "depthv")
_VERTICAL_STANDARD_NAMES = (
    "depth",
    "altitude",
    "height",
    "ocean_s_coordinate_g1",
    "ocean_s_coordinate_g2",
    "ocean_s_coordinate",
    "ocean_sigma_coordinate",
    "ocean_double_sigma_coordinate",
)
_LON_NAMES = ("lon", "longitude", "nav_lon", "lon_rho", "glamt", "nav_lon_grid_t")
_LAT_NAMES = ("lat", "latitude", "nav_lat", "lat_rho", "gphit", "nav_lat_grid_t")
_LON_UNITS = frozenset({"degrees_east", "degree_east", "degree_e", "degrees_e", "degreee", "degreese"})
_LAT_UNITS = frozenset({"degrees_north", "degree_north", "degree_n", "degrees_n", "degreen", "degreesn"})

#: Global attribute that marks a file written by :func:`write_scenario`.
SCENARIO_FORMAT_ATTR = "sb3_ocean_format"
SCENARIO_FORMAT = "scenario"
SCENARIO_FORMAT_VERSION = 1
#: Time origin written when :func:`write_scenario` is given no calendar start (generated scenarios have
#: no date; their season is stored as an attribute, not inferred from this origin).
NOMINAL_START = np.datetime64("2000-01-01T00:00:00", "s")

_HOUR = np.timedelta64(3600, "s")
_LOCATE_CHUNK = 16384  # target points located at a time on a curvilinear mesh
_SNAP = 1e-9  # interpolation weights this close to 0 or 1 are exactly 0 or 1, so a node is copied bit for bit

Source = str | Path | xr.Dataset
Box = tuple[float, float, float, float]


# --------------------------------------------------------------------------------------------------
# options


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
    :param truth_step_h: hours between truth frames, or None (6 h; a scenario file's own frames)
    :param n_truth_frames: number of truth frames, or None (21; a scenario file's own frames)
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
            object.__setattr__(self, "box", _check_box(self.box))
        if self.resolution is not None:
            resolution = float(self.resolution)
            if not np.isfinite(resolution) or not 0 < resolution <= 10:
                raise ValueError(
                    f"resolution must be a cell size in (0, 10] degrees or None, got {self.resolution}"
                )
            object.__setattr__(self, "resolution", resolution)
        for name in ("start", "background_start"):
            object.__setattr__(self, name, _parse_time(name, getattr(self, name)))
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


def _check_box(box: Any) -> Box:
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


def _parse_time(name: str, value: Any) -> np.datetime64 | None:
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


# --------------------------------------------------------------------------------------------------
# public API


def read_scenario(
    truth: Source,
    background: Source | None = None,
    *,
    variable: str | None = None,
    background_variable: str | None = None,
    box: Box | None = None,
    resolution: float | None = None,
    start: str | np.datetime64 | None = None,
    background_start: str | np.datetime64 | None = None,
    truth_step_h: float | None = None,
    n_truth_frames: int | None = None,
    background_step_h: float | None = None,
    n_background_frames: int | None = None,
    season: str | None = None,
    barrier: np.ndarray | None = None,
) -> Scenario:
    """Read a truth product and a background product into a scenario on a regular grid.

    The background is required: it is the forecast the survey improves, and the score is how much
    closer to the truth the analysis gets. Three ways to give it:

    - a forecast file (``background=``), read like the truth and regridded onto the truth's grid;
    - nothing, when ``truth`` is a file written by :func:`write_scenario` (it holds both);
    - the truth product itself with ``background_start`` earlier than ``start`` (pass it again as
      ``background``, or leave ``background`` None): a time-lagged twin, background(t) =
      truth(t - lag), a common way to build an OSSE from one product.

    :param truth: path of a netCDF file or an open :class:`xarray.Dataset` with the nature run / analysis
    :param background: path or Dataset with the forecast, or None (a scenario file's own background,
        or the truth itself lagged when ``background_start`` is given; see above)
    :param variable: the truth's SST variable; None tries :data:`SST_ALIASES`, then
        :data:`SST_STANDARD_NAMES`
    :param background_variable: the background's SST variable; None tries ``variable``, then the aliases
    :param box: ``(lon_min, lon_max, lat_min, lat_max)`` in degrees, the target grid's cell edges;
        None takes the source's extent (its cell centres)
    :param resolution: target cell size, degrees; None keeps a regular source grid as it is (without a
        box) or uses the median source spacing
    :param start: calendar time of the window start (ISO string or datetime64); None: the truth's first
        time (a scenario file's stored window start)
    :param background_start: calendar time of the first background frame; None: ``start``
    :param truth_step_h: hours between truth frames; None: 6 h (a scenario file: its own frames)
    :param n_truth_frames: truth frames; None: 21 (a scenario file: its own frames)
    :param background_step_h: hours between background frames; None: 12 h (a scenario file: its own)
    :param n_background_frames: background frames; None: 11 (a scenario file: its own)
    :param season: one of :data:`SEASONS`; None: a scenario file's attribute, else inferred from the
        start month (:func:`infer_season`, hemisphere-aware)
    :param barrier: True where a vessel may not enter, shape (ny, nx) of the target grid, or None (land
        only; a scenario file's stored barrier); land is always a barrier
    :return: the scenario; its ``provenance`` names the files, variables, levels and grid operations
    :raises ValueError: naming the file, variable or option and what is allowed; nothing is returned
        or left open on error
    """
    options = ReadOptions(
        variable=variable,
        background_variable=background_variable,
        box=box,
        resolution=resolution,
        start=_parse_time("start", start),
        background_start=_parse_time("background_start", background_start),
        truth_step_h=truth_step_h,
        n_truth_frames=n_truth_frames,
        background_step_h=background_step_h,
        n_background_frames=n_background_frames,
        season=season,
    )
    with _opened(truth, "truth") as (truth_ds, truth_label):
        if background is None:
            if not _is_scenario_file(truth_ds) and options.background_start is None:
                raise ValueError(
                    f"background is required for {truth_label}: pass the forecast as background=, or set "
                    "background_start earlier than start to use the truth product itself, lagged (a "
                    "time-lagged twin); only files written by write_scenario hold their own background"
                )
            return _read(options, barrier, truth_ds, truth_label, truth_ds, truth_label, same_source=True)
        with _opened(background, "background") as (bg_ds, bg_label):
            return _read(
                options,
                barrier,
                truth_ds,
                truth_label,
                bg_ds,
                bg_label,
                same_source=_same_source(truth, background),
            )


def write_scenario(scenario: Scenario, path: str | Path, *, start: str | np.datetime64 | None = None) -> Path:
    """Write a scenario to a CF-1.8 netCDF file, atomically (a temporary file, then ``os.replace``).

    Layout: dimensions ``time`` (truth frames), ``background_time``, ``lat``, ``lon``; variables
    ``truth(time, lat, lon)`` and ``background(background_time, lat, lon)`` in degree_Celsius (float64,
    NaN fill on land, standard_name sea_surface_temperature), ``sea`` and ``barrier`` flag masks
    (int8, 0/1); times in "hours since <start>"; season, seed and provenance as global attributes.

    :param scenario: the scenario to write
    :param path: destination file; its folder must exist; an existing file is replaced only once the
        new one is complete
    :param start: calendar time of hour 0 of the window; None writes :data:`NOMINAL_START`
    :return: the path written
    :raises ValueError: if the folder does not exist, ``start`` is not a time, or writing fails
    """
    if not isinstance(scenario, Scenario):
        raise ValueError(f"scenario must be a Scenario, got {type(scenario).__name__}")
    path = Path(path)
    if not path.parent.is_dir():
        raise ValueError(f"path {str(path)!r}: folder {str(path.parent)!r} does not exist")
    if path.is_dir():
        raise ValueError(f"path {str(path)!r} is a folder; give a file name such as scenario.nc")
    origin = _parse_time("start", start)
    origin = NOMINAL_START if origin is None else origin
    dataset = _scenario_dataset(scenario, origin)
    fd, tmp_name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        dataset.to_netcdf(tmp_name, engine="netcdf4", format="NETCDF4")
        os.replace(tmp_name, path)
    except (OSError, RuntimeError, ValueError) as exc:
        raise ValueError(f"path {str(path)!r}: writing the scenario failed ({exc})") from exc
    finally:
        if os.path.exists(tmp_name):
            os.unlink(tmp_name)
    return path


def convert(in_paths: Sequence[str | Path], out_path: str | Path, **options: Any) -> Scenario:
    """Read products and write the scenario file a survey runs on (``sb3-ocean scenario --truth ...``).

    :param in_paths: ``[truth]`` (a scenario file, or a product with ``background_start`` set) or
        ``[truth, background]``
    :param out_path: the scenario file to write (CF-1.8, see :func:`write_scenario`)
    :param options: keyword options of :func:`read_scenario`; ``start`` also becomes the written time
        origin
    :return: the scenario written
    :raises ValueError: for a wrong number of paths or any error of :func:`read_scenario` /
        :func:`write_scenario`; no output file is created on error
    """
    if isinstance(in_paths, str | Path) or not 1 <= len(in_paths) <= 2:
        raise ValueError(
            f"in_paths must be a list of 1 or 2 paths ([truth] or [truth, background]), got {in_paths!r}"
        )
    paths = [Path(p) for p in in_paths]
    scenario = read_scenario(paths[0], paths[1] if len(paths) == 2 else None, **options)
    origin = options.get("start")
    if origin is None:
        origin = _window_start(paths[0])
    write_scenario(scenario, out_path, start=origin)
    return scenario


def read_forecast(
    forecast: Source,
    *,
    variable: str | None = None,
    box: Box | None = None,
    resolution: float | None = None,
    start: str | np.datetime64 | None = None,
    season: str | None = None,
    barrier: np.ndarray | None = None,
) -> Scenario:
    """Read a forecast alone (no truth) into a scenario, for planning where nothing else is known.

    The forecast is read as :func:`read_scenario` reads a background (same variables, units, grids,
    regridding and time interpolation) onto the window's background frames (11 twelve-hourly ones) *and*
    onto its truth frames (21 six-hourly ones), which stand in the ``truth`` slot: the scenario's
    "truth" is the forecast itself, so it can drive a survey's planning but scores nothing.

    :param forecast: path of a netCDF file or an open :class:`xarray.Dataset`
    :param variable: the SST variable; None tries :data:`SST_ALIASES`, then :data:`SST_STANDARD_NAMES`
    :param box: ``(lon_min, lon_max, lat_min, lat_max)``, degrees, cell edges; None: the source's extent
    :param resolution: target cell size, degrees; None: the source's (see :func:`read_scenario`)
    :param start: calendar time of the window start; None: the forecast's first time
    :param season: one of :data:`SEASONS`; None: inferred from the start month
    :param barrier: cells a vessel may not enter, (ny, nx) of the target grid, or None (land only)
    :return: the scenario (truth = forecast on the truth frames); provenance names the file
    :raises ValueError: as :func:`read_scenario` does
    """
    options = ReadOptions(
        variable=variable, box=box, resolution=resolution, start=_parse_time("start", start), season=season
    )
    with _opened(forecast, "forecast") as (ds, label):
        return _read(options, barrier, ds, label, ds, label, same_source=False)


#: Names of an ensemble file's member dimension, tried in order by :func:`read_members`.
MEMBER_DIMS: tuple[str, ...] = ("member", "realization", "ensemble", "number", "ens", "member_id")


def read_members(
    source: Source,
    grid: Grid,
    *,
    start: str | np.datetime64,
    variable: str | None = None,
    step_h: float | None = None,
    n_frames: int | None = None,
) -> np.ndarray:
    """Read an ensemble forecast (an SST variable with a member dimension) onto a grid's frames.

    Each member is read as a background is (:func:`read_scenario`: units, surface level, regridding onto
    ``grid``, linear time interpolation) at the background frames of the window starting at ``start``.

    :param source: path of a netCDF file or an open Dataset; the member dimension is one of
        :data:`MEMBER_DIMS`
    :param grid: the target grid (the forecast's)
    :param start: calendar time of the window start
    :param variable: the SST variable; None searches the known names
    :param step_h: hours between frames; None: 12 h (the forecast's frames)
    :param n_frames: frames; None: 11
    :return: members, degC, (N, n_frames, ny, nx), NaN on land
    :raises ValueError: no member dimension, fewer than 2 members, or any reading error (naming the file)
    """
    origin = _parse_time("start", start)
    if origin is None:
        raise ValueError("start must be the window's calendar start time, got None")
    opts = ReadOptions(variable=variable, background_step_h=step_h, n_background_frames=n_frames)
    offsets = _frames(
        opts.background_step_h, opts.n_background_frames, FORECAST_STEP_H, FORECAST_FRAMES, None
    )
    with _opened(source, "ensemble") as (ds, label):
        name = _find_variable(ds, opts.variable, label)
        dims = [str(d) for d in ds[name].dims if str(d).lower() in MEMBER_DIMS]
        if not dims:
            raise ValueError(
                f"{label}: {name!r} has no member dimension; dims {list(map(str, ds[name].dims))}, "
                f"allowed member dimension names: {', '.join(MEMBER_DIMS)}"
            )
        n = int(ds.sizes[dims[0]])
        if n < 2:
            raise ValueError(f"{label}: {n} member along {dims[0]!r}; a covariance needs at least 2")
        members = []
        for k in range(n):
            src = _locate(ds.isel({dims[0]: k}), name, f"{label} member {k}")
            regrid = _regridder_onto(_native(src, _grid_box(grid)), grid, label)
            members.append(_resample(src, regrid, origin, offsets, "ensemble window"))
    return np.stack(members)


def window_start(source: str | Path) -> np.datetime64:
    """Calendar time of hour 0 of a file's window when no start is given: a scenario file's stored
    window start, else the first time of its SST variable (what :func:`read_scenario` and
    :func:`read_forecast` use by default).

    :param source: path of a netCDF file
    :raises ValueError: the file is missing, unreadable or has no SST variable with a time axis
    """
    start = _window_start(Path(source))
    if start is None:
        raise ValueError(f"file {str(source)!r}: the scenario file stores no window_start attribute")
    return start


# --------------------------------------------------------------------------------------------------
# opening sources


class _opened:
    """Context manager: a Dataset from a path (closed on exit) or a caller's Dataset (left open)."""

    def __init__(self, source: Source, role: str) -> None:
        self.source, self.role = source, role
        self.owned: xr.Dataset | None = None

    def __enter__(self) -> tuple[xr.Dataset, str]:
        if isinstance(self.source, xr.Dataset):
            return self.source, f"{self.role} Dataset"
        if not isinstance(self.source, str | Path):
            raise ValueError(
                f"{self.role} must be a path or an xarray.Dataset, got {type(self.source).__name__}"
            )
        path = Path(self.source)
        label = f"{self.role} file {str(path)!r}"
        if not path.is_file():
            raise ValueError(f"{label} does not exist")
        try:
            self.owned = xr.open_dataset(path, engine="netcdf4", cache=False, decode_timedelta=False)
        except (OSError, ValueError, RuntimeError) as exc:
            raise ValueError(f"{label} cannot be read as netCDF ({exc})") from exc
        return self.owned, label

    def __exit__(self, *exc: object) -> None:
        if self.owned is not None:
            self.owned.close()


def _same_source(a: Source, b: Source) -> bool:
    if isinstance(a, xr.Dataset) or isinstance(b, xr.Dataset):
        return a is b
    return Path(a).resolve() == Path(b).resolve()


def _is_scenario_file(ds: xr.Dataset) -> bool:
    return ds.attrs.get(SCENARIO_FORMAT_ATTR) == SCENARIO_FORMAT


def _window_start(path: Path) -> np.datetime64 | None:
    with _opened(path, "truth") as (ds, _):
        if _is_scenario_file(ds):
            return _parse_time("window_start", ds.attrs.get("window_start"))
        times, _ = _time_axis(ds, _find_variable(ds, None, "truth"), "truth")
        return np.datetime64(times[0], "s")


# --------------------------------------------------------------------------------------------------
# reading one source


@dataclass
class _Source:
    """One SST variable located in a Dataset: lazy data plus the axes needed to regrid it."""

    label: str
    name: str
    data: xr.DataArray  # dims (time, y, x) after the surface level is taken
    times: np.ndarray  # datetime64[s], shape (nt,), strictly increasing
    lon: np.ndarray  # degrees east, shape (nx,) or (ny, nx)
    lat: np.ndarray  # degrees north, shape (ny,) or (ny, nx)
    kelvin: bool
    level_note: str


def _find_variable(ds: xr.Dataset, name: str | None, label: str) -> str:
    if name is not None:
        if name not in ds.data_vars:
            raise ValueError(
                f"{label} has no variable {name!r}; its data variables are {sorted(map(str, ds.data_vars))}"
            )
        return name
    for alias in SST_ALIASES:
        if alias in ds.data_vars:
            return alias
    for var_name, var in ds.data_vars.items():
        if var.attrs.get("standard_name") in SST_STANDARD_NAMES and var.ndim >= 3:
            return str(var_name)
    raise ValueError(
        f"{label} has no SST variable: tried the names {list(SST_ALIASES)} and the standard_names "
        f"{list(SST_STANDARD_NAMES)}; its data variables are {sorted(map(str, ds.data_vars))}; pass variable="
    )


def _is_decoded_time(var: xr.Variable | xr.DataArray) -> bool:
    values = var.values if var.dtype == object else None
    return np.issubdtype(var.dtype, np.datetime64) or (
        values is not None and values.size > 0 and hasattr(values.flat[0], "isoformat")
    )


def _time_axis(ds: xr.Dataset, name: str, label: str) -> tuple[np.ndarray, str]:
    da = ds[name]
    for dim in da.dims:
        own = ds[dim] if dim in ds.variables else None
        # NEMO's XIOS output indexes time_counter but puts the dates in time_centered: any decoded
        # time along the dimension will do, the dimension's own coordinate first.
        decoded = [str(k) for k, v in ds.variables.items() if v.dims == (dim,) and _is_decoded_time(v)]
        named = str(dim).lower() in _TIME_NAMES or (
            own is not None and (own.attrs.get("axis") == "T" or own.attrs.get("standard_name") == "time")
        )
        if not (named or decoded):
            continue
        if not decoded:
            if own is None:
                raise ValueError(f"{label}: time dimension {dim!r} of {name!r} has no coordinate variable")
            return _decode_times(own.values, f"{label}: time coordinate {dim!r}"), str(dim)
        chosen = str(dim) if str(dim) in decoded else decoded[0]
        return _decode_times(ds[chosen].values, f"{label}: time coordinate {chosen!r}"), str(dim)
    raise ValueError(
        f"{label}: variable {name!r} has no time dimension (dims {list(map(str, da.dims))}); allowed: a "
        f"dimension with a CF time coordinate, such as {list(_TIME_NAMES)}"
    )


def _decode_times(values: np.ndarray, what: str) -> np.ndarray:
    if np.issubdtype(values.dtype, np.datetime64):
        times = values.astype("datetime64[s]")
    elif values.dtype == object and values.size and hasattr(values.flat[0], "isoformat"):
        # cftime dates (non-standard calendars): within a few days the calendar does not matter,
        # but a date the Gregorian calendar lacks (30 February) cannot be placed on the time line.
        try:
            times = np.array([np.datetime64(v.isoformat(), "s") for v in values.ravel()])
        except ValueError as exc:
            raise ValueError(f"{what} holds dates outside the Gregorian calendar ({exc})") from exc
    else:
        raise ValueError(f"{what} is not a CF time (its units must read like 'hours since 2000-01-01')")
    if times.ndim != 1 or np.any(np.isnat(times)):
        raise ValueError(f"{what} must be 1-D without missing times")
    steps = np.diff(times)
    if np.any(steps <= np.timedelta64(0, "s")):
        k = int(np.flatnonzero(steps <= np.timedelta64(0, "s"))[0])
        raise ValueError(
            f"{what} must be strictly increasing; times {k} and {k + 1} are {times[k]} and {times[k + 1]}"
        )
    return times


def _kelvin(da: xr.DataArray, label: str, name: str) -> bool:
    units = da.attrs.get("units", da.encoding.get("units"))
    if units is None:
        raise ValueError(
            f"{label}: variable {name!r} has no units attribute; allowed: Kelvin {sorted(KELVIN_UNITS)} or "
            f"Celsius {sorted(CELSIUS_UNITS)} (set ds[{name!r}].attrs['units'] and pass the Dataset)"
        )
    key = str(units).strip().lower()
    if key in KELVIN_UNITS:
        return True
    if key in CELSIUS_UNITS:
        return False
    raise ValueError(
        f"{label}: variable {name!r} has units {units!r}; allowed: Kelvin {sorted(KELVIN_UNITS)} or "
        f"Celsius {sorted(CELSIUS_UNITS)}"
    )


def _is_vertical(ds: xr.Dataset, dim: str) -> bool:
    if dim.lower() in _VERTICAL_NAMES:
        return True
    if dim not in ds.variables:
        return False
    attrs = ds[dim].attrs
    return (
        attrs.get("axis") == "Z"
        or "positive" in attrs
        or attrs.get("standard_name") in _VERTICAL_STANDARD_NAMES
    )


def _surface(ds: xr.Dataset, da: xr.DataArray, dim: str, label: str, name: str) -> tuple[xr.DataArray, str]:
    size = da.sizes[dim]
    if dim in ds.variables and ds[dim].ndim == 1 and np.issubdtype(ds[dim].dtype, np.number):
        levels = np.asarray(ds[dim].values, dtype=np.float64)
        # Depth (positive down), height (positive up, negative below the surface) and ROMS s
        # (-1 at the bottom, 0 at the surface) all put the surface at the level closest to zero.
        index = int(np.nanargmin(np.abs(levels)))
        note = f"{dim}[{index}] = {levels[index]:g}"
    elif dim.lower().startswith("s_"):
        index = size - 1  # ROMS orders s levels bottom to top
        note = f"{dim}[{index}] (last ROMS level)"
    elif size == 1:
        index, note = 0, f"{dim}[0]"
    else:
        raise ValueError(
            f"{label}: vertical dimension {dim!r} of {name!r} has {size} levels but no coordinate values; "
            "allowed: a numeric coordinate (depth or s) so that the surface level can be found"
        )
    return da.isel({dim: index}), note


def _locate(ds: xr.Dataset, name: str, label: str) -> _Source:
    da = ds[name]
    kelvin = _kelvin(da, label, name)
    times, tdim = _time_axis(ds, name, label)
    level_note = "no vertical dimension"
    rest = [str(d) for d in da.dims if d != tdim]
    for dim in list(rest):
        if _is_vertical(ds, dim):
            da, level_note = _surface(ds, da, dim, label, name)
            rest.remove(dim)
    for dim in list(rest):
        if da.sizes[dim] == 1 and len(rest) > 2:
            da = da.isel({dim: 0})
            rest.remove(dim)
    if len(rest) != 2:
        raise ValueError(
            f"{label}: variable {name!r} must have a time, an optional vertical and two horizontal "
            f"dimensions; got dims {list(map(str, ds[name].dims))}"
        )
    lon_var = _find_coordinate(ds, rest, _LON_NAMES, _LON_UNITS, "longitude", label, name)
    lat_var = _find_coordinate(ds, rest, _LAT_NAMES, _LAT_UNITS, "latitude", label, name)
    if lon_var.ndim == 1 and lat_var.ndim == 1:
        ydim, xdim = str(lat_var.dims[0]), str(lon_var.dims[0])
        if ydim == xdim:
            raise ValueError(f"{label}: longitude and latitude of {name!r} share the dimension {xdim!r}")
        lon, lat = lon_var.values, lat_var.values
    elif lon_var.ndim == 2 and lat_var.ndim == 2:
        ydim, xdim = rest
        lon = lon_var.transpose(ydim, xdim).values
        lat = lat_var.transpose(ydim, xdim).values
    else:
        raise ValueError(
            f"{label}: longitude {lon_var.name!r} and latitude {lat_var.name!r} of {name!r} must both be "
            "1-D or both 2-D"
        )
    data = da.transpose(tdim, ydim, xdim)
    return _Source(
        label, name, data, times, np.asarray(lon, np.float64), np.asarray(lat, np.float64), kelvin, level_note
    )


def _find_coordinate(
    ds: xr.Dataset,
    dims: list[str],
    names: tuple[str, ...],
    units: frozenset[str],
    standard_name: str,
    label: str,
    var: str,
) -> xr.DataArray:
    candidates = []
    for key, candidate in ds.variables.items():
        if not candidate.dims or not set(map(str, candidate.dims)) <= set(dims):
            continue
        named = str(key).lower() in names
        attrs = candidate.attrs
        tagged = attrs.get("standard_name") == standard_name or str(attrs.get("units", "")).lower() in units
        if named or tagged:
            # A dimension coordinate beats a named auxiliary variable, which beats an attribute match.
            rank = 0 if str(key) in dims else (1 if named else 2)
            candidates.append((rank, str(key)))
    if not candidates:
        raise ValueError(
            f"{label}: no {standard_name} found for {var!r} over dims {dims}; allowed: a variable named one "
            f"of {list(names)} or with standard_name {standard_name!r}"
        )
    return ds[min(candidates)[1]]


# --------------------------------------------------------------------------------------------------
# horizontal regridding


def _wrap_lon(lon: np.ndarray, centre: float) -> np.ndarray:
    """Longitudes into [centre - 180, centre + 180); values already there are kept bit for bit."""
    inside = (lon >= centre - 180) & (lon < centre + 180)
    return np.where(inside, lon, (lon - centre + 180) % 360 - 180 + centre)


@dataclass
class _Native:
    """A source's horizontal grid after longitude normalisation (lat/lon in degrees)."""

    curvilinear: bool
    lon: np.ndarray  # (nx,) sorted ascending, or (ny, nx)
    lat: np.ndarray  # (ny,) sorted ascending, or (ny, nx)
    x_order: np.ndarray  # rectilinear: source column of each sorted longitude
    y_order: np.ndarray  # rectilinear: source row of each sorted latitude


def _native(src: _Source, box: Box | None) -> _Native:
    centre = 0.0 if box is None else 0.5 * (box[0] + box[1])
    lon, lat = _wrap_lon(src.lon, centre), src.lat
    if lon.ndim == 2:
        # A 2-D lon/lat pair that is really a product of 1-D axes is regridded exactly as one.
        if np.all(lon == lon[:1]) and np.all(lat == lat[:, :1]):
            lon, lat = lon[0], lat[:, 0]
        else:
            return _Native(True, lon, lat, np.empty(0, np.int64), np.empty(0, np.int64))
    for axis, values in (("longitude", lon), ("latitude", lat)):
        if not np.all(np.isfinite(values)):
            raise ValueError(f"{src.label}: {axis} of {src.name!r} has NaN or infinite values")
    x_order, y_order = np.argsort(lon, kind="stable"), np.argsort(lat, kind="stable")
    lon, lat = lon[x_order], lat[y_order]
    for axis, values in (("longitude", lon), ("latitude", lat)):
        steps = np.diff(values)
        if values.size < 2 or np.any(steps <= 0):
            raise ValueError(f"{src.label}: {axis} of {src.name!r} must hold at least 2 distinct values")
        # Stretched latitudes are legitimate (Mercator grids); a longitude jump means a seam.
        if axis == "longitude" and steps.max() > 2.5 * np.median(steps):
            k = int(np.argmax(steps))
            raise ValueError(
                f"{src.label}: {axis} of {src.name!r} jumps from {values[k]:g} to {values[k + 1]:g}; the "
                "data cross the antimeridian or have a gap: pass a box that lies inside the data on one "
                "side of 180"
            )
    return _Native(False, lon, lat, x_order, y_order)


def _native_resolution(native: _Native) -> float:
    if not native.curvilinear:
        return float(np.median(np.concatenate([np.diff(native.lon), np.diff(native.lat)])))
    steps = np.concatenate(
        [
            np.hypot(np.diff(native.lon, axis=1), np.diff(native.lat, axis=1)).ravel(),
            np.hypot(np.diff(native.lon, axis=0), np.diff(native.lat, axis=0)).ravel(),
        ]
    )
    steps = steps[np.isfinite(steps) & (steps > 0)]
    if steps.size == 0:
        raise ValueError("the curvilinear source grid has no two distinct neighbouring cell centres")
    return float(np.median(steps))


def _extent(native: _Native) -> Box:
    lon, lat = native.lon[np.isfinite(native.lon)], native.lat[np.isfinite(native.lat)]
    return (float(lon.min()), float(lon.max()), float(lat.min()), float(lat.max()))


def _target_grid(native: _Native, opts: ReadOptions, label: str) -> tuple[Grid, str]:
    if opts.box is None and opts.resolution is None and not native.curvilinear:
        try:
            return Grid(lon=native.lon, lat=native.lat), "source grid kept"
        except ValueError:
            pass  # unevenly spaced (HYCOM's Mercator latitudes): regrid at the median spacing below
    resolution = opts.resolution if opts.resolution is not None else _native_resolution(native)
    box = opts.box if opts.box is not None else _extent(native)
    try:
        grid = Grid.from_box(*box, resolution=resolution)
    except ValueError as exc:
        raise ValueError(f"box {box} at resolution {resolution:g} degrees gives no grid ({exc})") from exc
    lon_min, lon_max, lat_min, lat_max = _extent(native)
    tol = 1e-9 * max(1.0, resolution)
    if (
        grid.lon[0] < lon_min - tol
        or grid.lon[-1] > lon_max + tol
        or grid.lat[0] < lat_min - tol
        or grid.lat[-1] > lat_max + tol
    ):
        raise ValueError(
            f"box {tuple(round(b, 6) for b in box)} lies (partly) outside the data of {label}: at resolution "
            f"{resolution:g} its cell centres span lon {grid.lon[0]:g}..{grid.lon[-1]:g}, lat "
            f"{grid.lat[0]:g}..{grid.lat[-1]:g}, but the source's cell centres span lon "
            f"{lon_min:g}..{lon_max:g}, "
            f"lat {lat_min:g}..{lat_max:g} (no extrapolation); allowed: a box inside the data"
        )
    kind = "curvilinear, linear on the source mesh triangles" if native.curvilinear else "bilinear"
    return grid, f"regridded ({kind}) to {resolution:g} deg"


def _axis_weights(source: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Left index and weight of the right neighbour of each target in an ascending source axis."""
    left = np.clip(np.searchsorted(source, target, side="right") - 1, 0, source.size - 2)
    weight = (target - source[left]) / (source[left + 1] - source[left])
    weight = np.clip(weight, 0.0, 1.0)
    weight[weight < _SNAP] = 0.0
    weight[weight > 1 - _SNAP] = 1.0
    return left, weight


def _lerp(a: np.ndarray, b: np.ndarray, w: np.ndarray) -> np.ndarray:
    """(1 - w) a + w b where a value with zero weight never contributes (not even its NaN)."""
    return np.where(w == 0, a, np.where(w == 1, b, (1 - w) * a + w * b))


def _cell_corners(values: np.ndarray) -> np.ndarray:
    """The four corners of every cell of a (ny, nx) mesh of centres, shape (4, ny - 1, nx - 1)."""
    ny, nx = values.shape
    return np.stack([values[dj : ny - 1 + dj, di : nx - 1 + di] for dj in (0, 1) for di in (0, 1)])


def _locate_in_cells(
    target: np.ndarray, lon: np.ndarray, lat: np.ndarray, cells: np.ndarray, ncol: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The triangle holding each target point among candidate cells, and its barycentric weights.

    :param target: target points (lon, lat), degrees, shape (m, 2)
    :param lon: source cell-centre longitudes of the loaded block, raveled row-major, shape (nrow * ncol,)
    :param lat: the same for latitudes
    :param cells: candidate cells per point as the flat index of their lower-left centre, shape (m, c);
        -1 pads unused slots
    :param ncol: columns of the loaded block
    :return: ``(inside, corner, weight)``: whether a candidate holds the point, shape (m,); the
        triangle's corners as flat indices, shape (m, 3); weights summing to 1 (0 outside), shape (m, 3)
    """
    m = len(target)
    used = cells >= 0
    c00 = np.where(used, cells, 0)
    c01, c10 = c00 + 1, c00 + ncol
    c11 = c10 + 1
    tris = np.concatenate([np.stack([c00, c01, c11], axis=-1), np.stack([c00, c11, c10], axis=-1)], axis=1)
    px, py = lon[tris], lat[tris]  # (m, 2c, 3)
    x, y = target[:, 0, None], target[:, 1, None]
    ax, ay = px[..., 0], py[..., 0]
    ux, uy = px[..., 1] - ax, py[..., 1] - ay
    vx, vy = px[..., 2] - ax, py[..., 2] - ay
    det = ux * vy - vx * uy
    with np.errstate(divide="ignore", invalid="ignore"):
        l1 = ((x - ax) * vy - vx * (y - ay)) / det
        l2 = (ux * (y - ay) - (x - ax) * uy) / det
    bary = np.stack([1 - l1 - l2, l1, l2], axis=-1)
    hit = np.concatenate([used, used], axis=1) & (det != 0) & np.all(bary >= -_SNAP, axis=-1)
    first = np.argmax(hit, axis=1)
    rows = np.arange(m)
    inside = hit[rows, first]
    weights = bary[rows, first]
    weights[np.abs(weights) < _SNAP] = 0.0
    return inside, tris[rows, first], np.where(inside[:, None], weights, 0.0)


class _Regridder:
    """Interpolation of one source grid onto the target grid, built once and applied to every frame."""

    def __init__(self, native: _Native, grid: Grid, label: str) -> None:
        self.native, self.grid, self.label = native, grid, label
        if native.curvilinear:
            self._build_curvilinear()
        else:
            self._build_rectilinear()

    def _build_rectilinear(self) -> None:
        native, grid = self.native, self.grid
        xl, self.wx = _axis_weights(native.lon, grid.lon)
        yl, self.wy = _axis_weights(native.lat, grid.lat)
        # Read only the source rows/columns the weights touch, in file order (netCDF reads sorted indices).
        x_sorted = np.unique(np.concatenate([xl, xl + 1]))
        y_sorted = np.unique(np.concatenate([yl, yl + 1]))
        self.x_file = np.sort(native.x_order[x_sorted])
        self.y_file = np.sort(native.y_order[y_sorted])
        # Position of each needed sorted-axis entry inside the loaded (file-ordered) block.
        x_pos = {int(f): i for i, f in enumerate(self.x_file)}
        y_pos = {int(f): i for i, f in enumerate(self.y_file)}
        self.x0 = np.array([x_pos[int(native.x_order[i])] for i in xl])
        self.x1 = np.array([x_pos[int(native.x_order[i + 1])] for i in xl])
        self.y0 = np.array([y_pos[int(native.y_order[j])] for j in yl])
        self.y1 = np.array([y_pos[int(native.y_order[j + 1])] for j in yl])

    def _build_curvilinear(self) -> None:
        native, grid = self.native, self.grid
        # The source mesh itself is triangulated: each cell (quad of neighbouring centres) is split
        # along a diagonal. Interpolation is linear inside a triangle, exact for a field linear in
        # lon/lat, and undefined (NaN) outside the mesh: past its edge, in a concave coastline or a
        # domain corner, where a convex-hull triangulation would invent values.
        corner_lon, corner_lat = _cell_corners(native.lon), _cell_corners(native.lat)
        corner_finite = np.isfinite(corner_lon) & np.isfinite(corner_lat)
        with np.errstate(invalid="ignore"):
            lon_lo, lon_hi = np.min(corner_lon, axis=0), np.max(corner_lon, axis=0)
            lat_lo, lat_hi = np.min(corner_lat, axis=0), np.max(corner_lat, axis=0)
        # A cell on the longitude seam has corners ~360 degrees apart once wrapped: it is not a cell.
        cell_ok = np.all(corner_finite, axis=0) & (lon_hi - lon_lo < 180.0)
        # Only the cells whose lon/lat bounds meet the target grid are read and searched.
        meets = (
            cell_ok
            & (lon_hi >= grid.lon[0])
            & (lon_lo <= grid.lon[-1])
            & (lat_hi >= grid.lat[0])
            & (lat_lo <= grid.lat[-1])
        )
        if not meets.any():
            raise ValueError(f"{self.label}: no cell of the curvilinear source grid overlaps the box")
        rows, cols = np.flatnonzero(meets.any(axis=1)), np.flatnonzero(meets.any(axis=0))
        self.y_file = np.arange(rows[0], rows[-1] + 2)
        self.x_file = np.arange(cols[0], cols[-1] + 2)
        lon = native.lon[np.ix_(self.y_file, self.x_file)].ravel()
        lat = native.lat[np.ix_(self.y_file, self.x_file)].ravel()
        nrow, ncol = self.y_file.size, self.x_file.size
        cell_ok = cell_ok[rows[0] : rows[-1] + 1, cols[0] : cols[-1] + 1].ravel()
        vertices = np.flatnonzero(np.isfinite(lon) & np.isfinite(lat))
        tlon, tlat = np.meshgrid(grid.lon, grid.lat)
        target = np.column_stack([tlon.ravel(), tlat.ravel()])
        tree = cKDTree(np.column_stack([lon[vertices], lat[vertices]]))
        # Cells by the flat index of their lower-left centre in the loaded block; a ball around each
        # usable cell's centroid that reaches its farthest corner is sure to hold any point inside it.
        ok_cells = np.flatnonzero(cell_ok)
        oj, oi = np.divmod(ok_cells, ncol - 1)
        ok_flat = oj * ncol + oi
        quad = np.stack([ok_flat, ok_flat + 1, ok_flat + ncol, ok_flat + ncol + 1])  # (4, cells)
        centroid = np.stack([lon[quad].mean(axis=0), lat[quad].mean(axis=0)], axis=1)
        reach = float(np.max(np.hypot(lon[quad] - centroid[:, 0], lat[quad] - centroid[:, 1]))) * (1 + 1e-9)
        cell_tree = cKDTree(centroid)
        usable = np.zeros(nrow * ncol, dtype=bool)
        usable[ok_flat] = True
        self.inside = np.zeros(len(target), dtype=bool)
        self.corner = np.zeros((len(target), 3), dtype=np.int64)  # indices into the loaded block's ravel
        self.weights = np.zeros((len(target), 3))
        # Chunks bound the (points x candidates x 3) work arrays on large target grids.
        for lo in range(0, len(target), _LOCATE_CHUNK):
            part = target[lo : lo + _LOCATE_CHUNK]
            # The cell holding a point nearly always has the point's nearest centre as a corner: try
            # the four cells around it first, then, for the points missed (outside the mesh, or
            # strongly sheared cells), every cell whose centroid ball holds the point.
            _, nearest = tree.query(part)
            vj, vi = np.divmod(vertices[nearest], ncol)
            qj, qi = vj[:, None] + np.array([-1, -1, 0, 0]), vi[:, None] + np.array([-1, 0, -1, 0])
            flat = np.clip(qj, 0, nrow - 1) * ncol + np.clip(qi, 0, ncol - 1)
            in_block = (qj >= 0) & (qj < nrow - 1) & (qi >= 0) & (qi < ncol - 1)
            cells = np.where(in_block & usable[flat], flat, -1)
            inside, corner, weights = _locate_in_cells(part, lon, lat, cells, ncol)
            miss = np.flatnonzero(~inside)
            if miss.size:
                balls = cell_tree.query_ball_point(part[miss], reach)
                width = max(1, max(len(b) for b in balls))
                padded = np.full((miss.size, width), -1, dtype=np.int64)
                for row, ball in enumerate(balls):
                    padded[row, : len(ball)] = ok_flat[ball]
                inside[miss], corner[miss], weights[miss] = _locate_in_cells(
                    part[miss], lon, lat, padded, ncol
                )
            self.inside[lo : lo + len(part)] = inside
            self.corner[lo : lo + len(part)] = corner
            self.weights[lo : lo + len(part)] = weights

    def __call__(self, block: np.ndarray) -> np.ndarray:
        """Regrid loaded frames (nt, rows, cols) in file order to (nt, ny, nx) on the target grid."""
        nt = block.shape[0]
        ny, nx = self.grid.shape
        if not self.native.curvilinear:
            rows = _lerp(block[:, self.y0, :], block[:, self.y1, :], self.wy[None, :, None])
            return _lerp(rows[:, :, self.x0], rows[:, :, self.x1], self.wx[None, None, :])
        flat = block.reshape(nt, -1)
        values = flat[:, self.corner]  # (nt, m, 3)
        contributes = self.weights > 0
        poisoned = np.any(np.isnan(values) & contributes[None], axis=2)
        out = np.einsum("tmk,mk->tm", np.where(contributes[None], values, 0.0), self.weights)
        out[:, ~self.inside] = np.nan
        out[poisoned] = np.nan
        return out.reshape(nt, ny, nx)


# --------------------------------------------------------------------------------------------------
# time resampling and assembly


def _resample(
    src: _Source, regrid: _Regridder, origin: np.datetime64, offsets_h: np.ndarray, what: str
) -> np.ndarray:
    """Frames of a source at ``origin + offsets_h`` hours, linear in time, on the target grid (nt, ny, nx)."""
    hours = np.asarray((src.times - origin) / _HOUR, dtype=np.float64)
    if src.times.size < 2 or offsets_h[0] < hours[0] - _SNAP or offsets_h[-1] > hours[-1] + _SNAP:
        ends = origin + np.round(offsets_h[[0, -1]] * 3600).astype("timedelta64[s]")
        raise ValueError(
            f"{src.label}: time axis of {src.name!r} covers {src.times[0]}..{src.times[-1]} "
            f"({src.times.size} times) but the {what} needs {ends[0]}..{ends[1]} ({offsets_h.size} frames); "
            "allowed: a start and frame count whose window lies inside the data"
        )
    left, weight = _axis_weights(hours, offsets_h)
    needed = np.unique(np.concatenate([left[weight < 1], left[weight > 0] + 1]))
    tdim, ydim, xdim = src.data.dims
    block = src.data.isel({tdim: needed, ydim: regrid.y_file, xdim: regrid.x_file}).values.astype(np.float64)
    if src.kelvin:
        block = block - KELVIN_OFFSET
    finite = block[np.isfinite(block)]
    if finite.size and (finite.min() < SST_RANGE_C[0] or finite.max() > SST_RANGE_C[1]):
        raise ValueError(
            f"{src.label}: {src.name!r} spans {finite.min():.2f}..{finite.max():.2f} degC after unit "
            f"conversion; allowed: SST in {SST_RANGE_C} degC (is the units attribute "
            f"{src.data.attrs.get('units')!r} right?)"
        )
    fields = regrid(block)
    position = {int(k): i for i, k in enumerate(needed)}
    # A frame that falls on a source time copies it (weight 0 or 1): the neighbour is not even loaded.
    ia = np.array(
        [position[int(k)] if w < 1 else position[int(k) + 1] for k, w in zip(left, weight, strict=True)]
    )
    ib = np.array(
        [position[int(k) + 1] if w > 0 else position[int(k)] for k, w in zip(left, weight, strict=True)]
    )
    return _lerp(fields[ia], fields[ib], weight[:, None, None])


def _frames(
    step: float | None, n: int | None, default_step: float, default_n: int, stored: np.ndarray | None
) -> np.ndarray:
    """Frame offsets from the window start, hours: a scenario file's own when nothing overrides them."""
    if stored is not None and step is None and n is None:
        return stored
    return (default_step if step is None else step) * np.arange(
        default_n if n is None else n, dtype=np.float64
    )


def _background_name(opts: ReadOptions, ds: xr.Dataset, label: str) -> str:
    if opts.background_variable is not None:
        return _find_variable(ds, opts.background_variable, label)
    if _is_scenario_file(ds):
        return _find_variable(ds, "background", label)
    if opts.variable is not None and opts.variable in ds.data_vars:
        return opts.variable
    return _find_variable(ds, None, label)


def _read(
    opts: ReadOptions,
    barrier: np.ndarray | None,
    truth_ds: xr.Dataset,
    truth_label: str,
    bg_ds: xr.Dataset,
    bg_label: str,
    same_source: bool,
) -> Scenario:
    truth_file, bg_file = _is_scenario_file(truth_ds), _is_scenario_file(bg_ds)
    truth_name = _find_variable(truth_ds, opts.variable or ("truth" if truth_file else None), truth_label)
    bg_name = _background_name(opts, bg_ds, bg_label)
    truth_src = _locate(truth_ds, truth_name, truth_label)
    bg_src = _locate(bg_ds, bg_name, bg_label)

    stored_start = _parse_time("window_start", truth_ds.attrs.get("window_start")) if truth_file else None
    if opts.start is not None:
        start = opts.start
    elif stored_start is not None:
        start = stored_start
    else:
        start = np.datetime64(truth_src.times[0], "s")
    bg_origin = opts.background_start if opts.background_start is not None else start
    if same_source and truth_name == bg_name and bg_origin == start:
        raise ValueError(
            f"background is the truth itself ({truth_label}, {truth_name!r}, same start): it would equal the "
            "truth; allowed: background_start earlier than start (a time-lagged twin) or a forecast file"
        )
    own = truth_file and opts.start is None
    truth_offsets = _frames(
        opts.truth_step_h,
        opts.n_truth_frames,
        TRUTH_STEP_H,
        TRUTH_FRAMES,
        _hours_since(truth_src.times, start) if own else None,
    )
    bg_own = own and bg_file and opts.background_start is None
    bg_offsets = _frames(
        opts.background_step_h,
        opts.n_background_frames,
        FORECAST_STEP_H,
        FORECAST_FRAMES,
        _hours_since(bg_src.times, start) if bg_own else None,
    )
    if not (np.isclose(truth_offsets[0], bg_offsets[0]) and np.isclose(truth_offsets[-1], bg_offsets[-1])):
        raise ValueError(
            f"truth frames cover {truth_offsets[0]:g}..{truth_offsets[-1]:g} h of the window but background "
            f"frames {bg_offsets[0]:g}..{bg_offsets[-1]:g} h; allowed: (n_truth_frames - 1) * truth_step_h "
            "== (n_background_frames - 1) * background_step_h"
        )

    truth_native = _native(truth_src, opts.box)
    grid, grid_note = _target_grid(truth_native, opts, truth_label)
    truth_regrid = _Regridder(truth_native, grid, truth_label)
    truth = _resample(truth_src, truth_regrid, start, truth_offsets, "truth window")
    bg_native = _native(bg_src, opts.box if opts.box is not None else _grid_box(grid))
    # A lagged background is read at background_start + offset and stands for start + offset.
    background = _resample(
        bg_src, _regridder_onto(bg_native, grid, bg_label), bg_origin, bg_offsets, "background window"
    )

    truth_sea = np.all(np.isfinite(truth), axis=0)
    if not truth_sea.any():
        raise ValueError(
            f"{truth_label}: {truth_name!r} is NaN (land or _FillValue) in every cell of the window on the "
            "target grid; allowed: a box with sea cells that are valid in every frame"
        )
    sea = truth_sea & np.all(np.isfinite(background), axis=0)
    if not sea.any():
        raise ValueError(
            f"{bg_label}: {bg_name!r} is NaN on every sea cell of the truth; no cell can be scored"
        )
    if truth_file and "sea" in truth_ds.variables:
        sea &= ~_stored_mask(truth_ds, "sea", truth_regrid, blocked_value=0)
    blocked = _barrier(barrier, grid, truth_label)
    if blocked is None:
        blocked = (
            _stored_mask(truth_ds, "barrier", truth_regrid, blocked_value=1)
            if truth_file and "barrier" in truth_ds.variables
            else np.zeros(grid.shape, dtype=bool)
        )

    if opts.season is not None:
        season = opts.season
    elif truth_file and truth_ds.attrs.get("season") in SEASONS:
        season = str(truth_ds.attrs["season"])
    else:
        season = infer_season(start, float(grid.lat.mean()))
    if truth_file:
        seed = None if truth_ds.attrs.get("seed") is None else int(truth_ds.attrs["seed"])
        provenance = str(truth_ds.attrs.get("provenance", ""))
    else:
        seed = None
        provenance = (
            f"read_scenario: truth {truth_label} variable {truth_name!r} ({truth_src.level_note}); "
            f"background {bg_label} variable {bg_name!r} ({bg_src.level_note}) from {bg_origin}; window "
            f"start {start}; grid {grid.shape[0]}x{grid.shape[1]} lon {grid.lon[0]:g}..{grid.lon[-1]:g} lat "
            f"{grid.lat[0]:g}..{grid.lat[-1]:g} ({grid_note}); frames linear in time"
        )
    return Scenario(
        grid=grid,
        truth=truth,
        background=background,
        sea=sea,
        barrier=blocked,
        truth_times_h=truth_offsets,
        background_times_h=bg_offsets,
        season=season,
        seed=seed,
        provenance=provenance,
    )


def _hours_since(times: np.ndarray, start: np.datetime64) -> np.ndarray:
    return np.asarray((times - start) / _HOUR, dtype=np.float64)


def _grid_box(grid: Grid) -> Box:
    return (float(grid.lon[0]), float(grid.lon[-1]), float(grid.lat[0]), float(grid.lat[-1]))


def _regridder_onto(native: _Native, grid: Grid, label: str) -> _Regridder:
    lon_min, lon_max, lat_min, lat_max = _extent(native)
    tol = 1e-9 * max(1.0, grid.dlon)
    if (
        grid.lon[0] < lon_min - tol
        or grid.lon[-1] > lon_max + tol
        or grid.lat[0] < lat_min - tol
        or grid.lat[-1] > lat_max + tol
    ):
        raise ValueError(
            f"{label} does not cover the truth's grid (cell centres lon {grid.lon[0]:g}..{grid.lon[-1]:g}, "
            f"lat {grid.lat[0]:g}..{grid.lat[-1]:g}); its cell centres span lon {lon_min:g}..{lon_max:g}, "
            f"lat {lat_min:g}..{lat_max:g}; allowed: a background that covers the box"
        )
    return _Regridder(native, grid, label)


def _stored_mask(ds: xr.Dataset, name: str, regrid: _Regridder, blocked_value: int) -> np.ndarray:
    """A scenario file's flag mask on the target grid: True where the flag equals ``blocked_value``.

    The mask goes through the truth's regridder with blocked cells as NaN, so on a new grid a cell is
    blocked as soon as it touches a blocked source cell (the same rule as land).
    """
    var = ds[name]
    if var.ndim != 2:
        raise ValueError(
            f"scenario file variable {name!r} must be a 2-D (lat, lon) mask, got dims {var.dims}"
        )
    values = var.transpose("lat", "lon").values[np.ix_(regrid.y_file, regrid.x_file)]
    field = np.where(values == blocked_value, np.nan, 0.0)[None]
    return np.isnan(regrid(field)[0])


def _barrier(barrier: np.ndarray | None, grid: Grid, label: str) -> np.ndarray | None:
    if barrier is None:
        return None
    mask = np.asarray(barrier)
    if mask.dtype != bool:
        raise ValueError(
            f"barrier must be a boolean array (True = a vessel may not enter), got dtype {mask.dtype}"
        )
    if mask.shape != grid.shape:
        raise ValueError(
            f"barrier must have the target grid's shape {grid.shape} (from {label}), got {mask.shape}"
        )
    return mask


# --------------------------------------------------------------------------------------------------
# writing


def _time_attrs(origin: np.datetime64, long_name: str) -> dict[str, str]:
    stamp = str(origin).replace("T", " ")
    return {
        "standard_name": "time",
        "long_name": long_name,
        "units": f"hours since {stamp}",
        "calendar": "proleptic_gregorian",
        "axis": "T",
    }


def _scenario_dataset(scenario: Scenario, origin: np.datetime64) -> xr.Dataset:
    sst = {"units": "degree_Celsius", "standard_name": "sea_surface_temperature"}
    flag = {"flag_values": np.array([0, 1], dtype=np.int8), "valid_range": np.array([0, 1], dtype=np.int8)}
    ds = xr.Dataset(
        data_vars={
            "truth": (
                ("time", "lat", "lon"),
                scenario.truth,
                {**sst, "long_name": "nature run (truth) sea surface temperature"},
            ),
            "background": (
                ("background_time", "lat", "lon"),
                scenario.background,
                {**sst, "long_name": "background forecast of sea surface temperature"},
            ),
            "sea": (
                ("lat", "lon"),
                scenario.sea.astype(np.int8),
                {**flag, "long_name": "sea mask (cells scored and sampled)", "flag_meanings": "land sea"},
            ),
            "barrier": (
                ("lat", "lon"),
                scenario.barrier.astype(np.int8),
                {
                    **flag,
                    "long_name": "cells a vessel may not enter (land, islands, restricted zones)",
                    "flag_meanings": "open blocked",
                },
            ),
        },
        coords={
            "time": ("time", scenario.truth_times_h, _time_attrs(origin, "time of the truth frames")),
            "background_time": (
                "background_time",
                scenario.background_times_h,
                _time_attrs(origin, "time of the background frames"),
            ),
            "lat": (
                "lat",
                scenario.grid.lat,
                {"standard_name": "latitude", "long_name": "latitude", "units": "degrees_north", "axis": "Y"},
            ),
            "lon": (
                "lon",
                scenario.grid.lon,
                {
                    "standard_name": "longitude",
                    "long_name": "longitude",
                    "units": "degrees_east",
                    "axis": "X",
                },
            ),
        },
        attrs={
            "Conventions": "CF-1.8",
            "title": "sb3-ocean survey scenario (OSSE twin pair)",
            "source": "sb3_ocean.ocean.io.write_scenario",
            SCENARIO_FORMAT_ATTR: SCENARIO_FORMAT,
            "sb3_ocean_format_version": np.int32(SCENARIO_FORMAT_VERSION),
            "window_start": str(origin),
            "season": scenario.season,
            "provenance": scenario.provenance,
        },
    )
    if scenario.seed is not None:
        ds.attrs["seed"] = np.int64(scenario.seed)
    encoding: dict[str, dict[str, Any]] = {
        name: {"zlib": True, "complevel": 4, "_FillValue": np.nan, "dtype": "float64"}
        for name in ("truth", "background")
    }
    for name in ("sea", "barrier"):
        encoding[name] = {"zlib": True, "_FillValue": None}
    for name in ("time", "background_time", "lat", "lon"):
        encoding[name] = {"_FillValue": None, "dtype": "float64"}
    ds.encoding["unlimited_dims"] = set()
    for name, enc in encoding.items():
        ds[name].encoding.update(enc)
    return ds
