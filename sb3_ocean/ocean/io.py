"""Read CF netCDF SST products into a scenario and write one back: the public names, kept here.

The code lives in :mod:`sb3_ocean.ocean.netcdf` (reading, writing, CF discovery) and
:mod:`sb3_ocean.ocean.regrid` (regridding, pure numpy); this module re-exports their public names so
that ``from sb3_ocean.ocean.io import read_scenario`` keeps working.
"""

from sb3_ocean.ocean.netcdf import (
    CELSIUS_UNITS,
    KELVIN_OFFSET,
    KELVIN_UNITS,
    NOMINAL_START,
    SCENARIO_FORMAT,
    SCENARIO_FORMAT_ATTR,
    SCENARIO_FORMAT_VERSION,
    SST_ALIASES,
    SST_RANGE_C,
    SST_STANDARD_NAMES,
    Box,
    ReadOptions,
    Source,
    convert,
    infer_season,
    read_scenario,
    write_scenario,
)

__all__ = [
    "CELSIUS_UNITS",
    "KELVIN_OFFSET",
    "KELVIN_UNITS",
    "NOMINAL_START",
    "SCENARIO_FORMAT",
    "SCENARIO_FORMAT_ATTR",
    "SCENARIO_FORMAT_VERSION",
    "SST_ALIASES",
    "SST_RANGE_C",
    "SST_STANDARD_NAMES",
    "Box",
    "ReadOptions",
    "Source",
    "convert",
    "infer_season",
    "read_scenario",
    "write_scenario",
]
