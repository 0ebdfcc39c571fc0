"""Gaspari-Cohn localization: a compactly supported taper and the grid windows it lets us skip to.

The taper multiplies the background correlation (a Schur product). Gaspari and Cohn's function is
positive definite in up to three dimensions, so the tapered covariance of cells on the sphere (embedded
in 3-D, see :mod:`sb3_ocean.assimilation.covariance`) stays a covariance. Because it is exactly zero
beyond the cut-off, a covariance column needs only the cells of a window around its sample: the cost
grows with samples x window, not with the grid size.
"""

from __future__ import annotations

import math

import numpy as np

from sb3_ocean.ocean.grid import EARTH_RADIUS_KM, Grid


def gaspari_cohn(d_km: np.ndarray, cutoff_km: float) -> np.ndarray:
    """Gaspari and Cohn (1999, eq. 4.10) fifth-order piecewise rational taper.

    :param d_km: distances, km, any shape, >= 0
    :param cutoff_km: distance at which the taper reaches zero (twice Gaspari-Cohn's ``c``), km, > 0
    :return: taper values in [0, 1], the shape of ``d_km``: 1 at 0, 0 at and beyond ``cutoff_km``
    """
    if not cutoff_km > 0:
        raise ValueError(f"cutoff_km must be > 0 km, got {cutoff_km}")
    r = np.abs(np.asarray(d_km, dtype=np.float64)) / (0.5 * cutoff_km)
    out = np.zeros_like(r)
    inner = r <= 1.0
    outer = (r > 1.0) & (r < 2.0)
    ri = r[inner]
    out[inner] = ((((-0.25 * ri + 0.5) * ri + 0.625) * ri - 5.0 / 3.0) * ri**2) + 1.0
    ro = r[outer]
    # r^5/12 - r^4/2 + 5r^3/8 + 5r^2/3 - 5r + 4 - 2/(3r), factored: the expanded form cancels to
    # rounding near r = 2 (and dips below zero); this one is exactly >= 0 and monotone there.
    out[outer] = (2.0 - ro) ** 4 * (ro * ro + 2.0 * ro - 0.5) / (12.0 * ro)
    return out


def window(grid: Grid, row: int, col: int, cutoff_km: float) -> tuple[slice, slice]:
    """Rows and columns that hold every cell within chord distance ``cutoff_km`` of the 2 x 2 block of
    cells whose lower-left cell is ``(row, col)`` (a bilinear stencil).

    The bound is exact for chord distance: ``(chord / 2R)**2 = sin**2(dlat / 2) + cos(lat1) cos(lat2)
    sin**2(dlon / 2)``, so the latitude term alone bounds the rows, and with the smallest cosine over
    those rows the longitude term bounds the columns. Longitude windows do not wrap; a grid spanning
    the whole circle of longitude gets every column.

    :param grid: the grid
    :param row: lower-left stencil row, 0..ny-2
    :param col: lower-left stencil column, 0..nx-2
    :param cutoff_km: taper cut-off, km
    :return: ``(rows, cols)`` slices into the (ny, nx) grid
    """
    ny, nx = grid.shape
    half = cutoff_km / (2.0 * EARTH_RADIUS_KM)
    if half >= 1.0:
        return slice(0, ny), slice(0, nx)
    dlat = math.degrees(2.0 * math.asin(half))
    h_rows = math.ceil(dlat / grid.dlat) + 1
    r0, r1 = max(row - h_rows, 0), min(row + 1 + h_rows, ny - 1)
    lat_band = grid.lat[r0 : r1 + 1]
    cos_band = float(np.cos(np.deg2rad(np.max(np.abs(lat_band)))))
    cos_here = float(np.cos(np.deg2rad(max(abs(grid.lat[row]), abs(grid.lat[min(row + 1, ny - 1)])))))
    wraps = grid.dlon * nx >= 360.0 - 1e-9
    if wraps or cos_band <= 0 or cos_here <= 0:
        return slice(r0, r1 + 1), slice(0, nx)
    rhs = half / math.sqrt(cos_band * cos_here)
    if rhs >= 1.0:
        return slice(r0, r1 + 1), slice(0, nx)
    dlon = math.degrees(2.0 * math.asin(rhs))
    h_cols = math.ceil(dlon / grid.dlon) + 1
    c0, c1 = max(col - h_cols, 0), min(col + 1 + h_cols, nx - 1)
    return slice(r0, r1 + 1), slice(c0, c1 + 1)
