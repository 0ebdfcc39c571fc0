"""CF discovery in a netCDF Dataset: the SST variable, its time axis, units, surface level and coordinates.

:func:`locate_field` turns one variable of an :class:`xarray.Dataset` into a :class:`SourceField`: lazy
data with dims (time, y, x) after the surface level is taken, the decoded times, the longitudes and
latitudes, and whether the values are Kelvin. It checks what the CF conventions promise and corrupted
files break (a time axis that is not a CF time or not increasing, units that cannot be read, coordinates
of the wrong shape or range) and names the variable or attribute in a one-line ValueError.

This module also holds the names of the package's own scenario-file format, which the reader and the
writer share.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import xarray as xr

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
# Coordinates counted westward or southward would put the field at mirrored positions: refused.
_WEST_SOUTH_UNITS = frozenset(
    {"degrees_west", "degree_west", "degrees_w", "degree_w", "degrees_south", "degree_south", "degrees_s",
     "degree_s"}
)

#: Global attribute that marks a file written by :func:`write_scenario`.
SCENARIO_FORMAT_ATTR = "sb3_ocean_format"
SCENARIO_FORMAT = "scenario"
SCENARIO_FORMAT_VERSION = 1
#: Time origin written when :func:`write_scenario` is given no calendar start (generated scenarios have
#: no date; their season is stored as an attribute, not inferred from this origin).
NOMINAL_START = np.datetime64("2000-01-01T00:00:00", "s")



def is_scenario_file(ds: xr.Dataset) -> bool:
    """Whether ``ds`` was written by :func:`~sb3_ocean.ocean.netcdf.write.write_scenario`."""
    return ds.attrs.get(SCENARIO_FORMAT_ATTR) == SCENARIO_FORMAT


@dataclass
class SourceField:
    """One SST variable located in a Dataset: lazy data plus the axes needed to regrid it.

    ``data`` has dims (time, y, x) after the surface level is taken; ``times`` are datetime64[s],
    strictly increasing, (nt,); ``lon`` degrees east and ``lat`` degrees north, (nx,)/(ny,) or (ny, nx);
    ``kelvin`` says whether the values are Kelvin; ``level_note`` names the level taken.
    """

    label: str
    name: str
    data: xr.DataArray  # dims (time, y, x) after the surface level is taken
    times: np.ndarray  # datetime64[s], shape (nt,), strictly increasing
    lon: np.ndarray  # degrees east, shape (nx,) or (ny, nx)
    lat: np.ndarray  # degrees north, shape (ny,) or (ny, nx)
    kelvin: bool
    level_note: str


def find_variable(ds: xr.Dataset, name: str | None, label: str) -> str:
    """The SST variable of ``ds``: ``name`` if given (it must exist), else the first alias, else a
    standard_name match with at least 3 dimensions.

    :param ds: the Dataset
    :param name: the variable asked for, or None to search
    :param label: the source, for messages
    :return: the variable's name
    :raises ValueError: naming the variables the Dataset has and what was tried
    """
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


def is_decoded_time(var: xr.Variable | xr.DataArray) -> bool:
    """Whether a variable holds decoded times (datetime64 or cftime dates)."""
    values = var.values if var.dtype == object else None
    return np.issubdtype(var.dtype, np.datetime64) or (
        values is not None and values.size > 0 and hasattr(values.flat[0], "isoformat")
    )


def time_axis(ds: xr.Dataset, name: str, label: str) -> tuple[np.ndarray, str]:
    """The decoded times of variable ``name`` and the name of its time dimension.

    :return: ``(times, dim)``: datetime64[s], strictly increasing, (nt,); the dimension's name
    :raises ValueError: if there is no time dimension, or its times are not CF times or not increasing
    """
    da = ds[name]
    for dim in da.dims:
        own = ds[dim] if dim in ds.variables else None
        # NEMO's XIOS output indexes time_counter but puts the dates in time_centered: any decoded
        # time along the dimension will do, the dimension's own coordinate first.
        decoded = [str(k) for k, v in ds.variables.items() if v.dims == (dim,) and is_decoded_time(v)]
        named = str(dim).lower() in _TIME_NAMES or (
            own is not None and (own.attrs.get("axis") == "T" or own.attrs.get("standard_name") == "time")
        )
        if not (named or decoded):
            continue
        if not decoded:
            if own is None:
                raise ValueError(f"{label}: time dimension {dim!r} of {name!r} has no coordinate variable")
            return decode_times(own.values, f"{label}: time coordinate {dim!r}"), str(dim)
        chosen = str(dim) if str(dim) in decoded else decoded[0]
        return decode_times(ds[chosen].values, f"{label}: time coordinate {chosen!r}"), str(dim)
    raise ValueError(
        f"{label}: variable {name!r} has no time dimension (dims {list(map(str, da.dims))}); allowed: a "
        f"dimension with a CF time coordinate, such as {list(_TIME_NAMES)}"
    )


def decode_times(values: np.ndarray, what: str) -> np.ndarray:
    """Decoded times (datetime64 or cftime) as datetime64[s], checked 1-D, complete, strictly increasing.

    :param values: the time coordinate's values
    :param what: the coordinate, for messages
    :return: datetime64[s], (nt,)
    """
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


def is_kelvin(da: xr.DataArray, label: str, name: str) -> bool:
    """True for Kelvin, False for Celsius, from the ``units`` attribute; any other units are refused."""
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


def is_vertical(ds: xr.Dataset, dim: str) -> bool:
    """Whether ``dim`` is a vertical dimension, by its name or its coordinate's CF attributes."""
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


def surface_level(
    ds: xr.Dataset, da: xr.DataArray, dim: str, label: str, name: str
) -> tuple[xr.DataArray, str]:
    """The surface level of ``da`` along the vertical dimension ``dim``, and a note naming the level."""
    size = da.sizes[dim]
    if dim in ds.variables and ds[dim].ndim == 1 and np.issubdtype(ds[dim].dtype, np.number):
        levels = np.asarray(ds[dim].values, dtype=np.float64)
        if not np.isfinite(levels).any():
            raise ValueError(
                f"{label}: vertical coordinate {dim!r} of {name!r} has no finite value; allowed: numeric "
                "depths or s levels so that the surface level can be found"
            )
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


def locate_field(ds: xr.Dataset, name: str, label: str) -> SourceField:
    """Variable ``name`` of ``ds`` as a :class:`SourceField`: units, time axis, surface level, lon/lat.

    :raises ValueError: naming the variable, dimension or coordinate that does not fit
    """
    da = ds[name]
    kelvin = is_kelvin(da, label, name)
    times, tdim = time_axis(ds, name, label)
    level_note = "no vertical dimension"
    rest = [str(d) for d in da.dims if d != tdim]
    for dim in list(rest):
        if is_vertical(ds, dim):
            da, level_note = surface_level(ds, da, dim, label, name)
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
    lon_var = find_coordinate(ds, rest, _LON_NAMES, _LON_UNITS, "longitude", label, name)
    lat_var = find_coordinate(ds, rest, _LAT_NAMES, _LAT_UNITS, "latitude", label, name)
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
    return SourceField(
        label, name, data, times, np.asarray(lon, np.float64), np.asarray(lat, np.float64), kelvin, level_note
    )


def find_coordinate(
    ds: xr.Dataset,
    dims: list[str],
    names: tuple[str, ...],
    units: frozenset[str],
    standard_name: str,
    label: str,
    var: str,
) -> xr.DataArray:
    """The longitude or latitude variable of ``var`` over its horizontal ``dims``, by name or CF attributes.

    :raises ValueError: if none is found, or its units count west or south
    """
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
    found = ds[min(candidates)[1]]
    found_units = str(found.attrs.get("units", "")).strip().lower().replace(" ", "_")
    if found_units in _WEST_SOUTH_UNITS:
        raise ValueError(
            f"{label}: {standard_name} {found.name!r} of {var!r} has units {found.attrs['units']!r}; "
            "allowed: degrees_east / degrees_north (negate the values and fix the units attribute)"
        )
    return found

