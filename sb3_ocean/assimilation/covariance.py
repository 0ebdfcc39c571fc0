"""The space-time background covariance, built only where samples touch it.

The state is every sea cell at every truth frame: ``n = T * P`` values, P the number of sea cells (land
is not part of the state). The covariance is separable,

``B[(t, p), (s, q)] = sigma_b**2 * C_t[t, s] * C_s[p, q]``,

``C_t = exp(-|dt| / tau)`` and ``C_s = rho(d) * taper(d)``, so a column of ``B H^T`` for a sample at
frame ``f`` is ``sigma_b**2 * C_t[:, f]`` (T,) times a spatial column ``G[:, j] = C_s H_j^T`` (P,). Only
``G`` (P, m) is stored, never a (n, n) matrix; with localization ``G`` is a sparse matrix whose column
``j`` is non-zero only within the cut-off of sample ``j``.

Distances are chord lengths between cell centres on a sphere of radius 6371 km: a Euclidean distance in
3-D, so every correlation used here (Gaussian, SOAR, Gaspari-Cohn, all positive definite in 3-D) gives a
valid covariance on any grid, and within a few hundred km the chord equals the great-circle distance to
better than 1e-4 relative.
"""

from __future__ import annotations

import hashlib
from collections import OrderedDict
from typing import Any

import numpy as np
import scipy.sparse as sp

from sb3_ocean.assimilation.config import AssimilationConfig
from sb3_ocean.assimilation.localization import gaspari_cohn, window
from sb3_ocean.ocean.grid import EARTH_RADIUS_KM, Grid

#: The largest correlation between sea cells :func:`cell_correlation` builds and caches (8 P^2 bytes):
#: 256 MiB, about 5,800 sea cells; larger grids build their columns directly.
CELL_CORRELATION_BYTES = 256 * 1024**2
_cell_correlation_cache: OrderedDict[tuple[Any, ...], np.ndarray] = OrderedDict()


def cell_xyz_km(grid: Grid) -> np.ndarray:
    """Cartesian positions of the cell centres on the sphere, km, shape (ny * nx, 3), row-major."""
    lat = np.deg2rad(grid.lat)[:, None]
    lon = np.deg2rad(grid.lon)[None, :]
    xyz = np.stack(
        np.broadcast_arrays(np.cos(lat) * np.cos(lon), np.cos(lat) * np.sin(lon), np.sin(lat)), axis=-1
    )
    return EARTH_RADIUS_KM * xyz.reshape(-1, 3)


def squared_chord_distance_km2(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Squared chord distances between two sets of points on the sphere.

    :param a: positions, km, shape (na, 3), on the sphere of radius 6371 km
    :param b: positions, km, shape (nb, 3)
    :return: squared distances, km**2, shape (na, nb)
    """
    # |a - b|^2 = 2 R^2 - 2 a.b for points on the sphere: one matrix product instead of an (na, nb, 3)
    # difference array; the rounding (about 1e-4 km near zero) is far below any correlation scale.
    return np.maximum(2.0 * EARTH_RADIUS_KM**2 - 2.0 * (a @ b.T), 0.0)


def chord_distance_km(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Chord distances between two sets of points on the sphere: shapes (na, 3), (nb, 3) -> (na, nb), km."""
    return np.sqrt(squared_chord_distance_km2(a, b))


def spatial_correlation(d_km: np.ndarray, config: AssimilationConfig) -> np.ndarray:
    """Spatial background error correlation ``rho(d)`` (without the taper).

    :param d_km: distances, km, any shape
    :param config: gives ``correlation`` and ``length_scale_km``
    :return: correlations in (0, 1], the shape of ``d_km``
    """
    d = np.asarray(d_km, dtype=np.float64)
    return _correlation_of_squared(d * d, config)


def _correlation_of_squared(sq_km2: np.ndarray, config: AssimilationConfig) -> np.ndarray:
    # The Gaussian needs no square root: this is the hot loop of a dense analysis.
    if config.correlation == "gaussian":
        return np.exp(sq_km2 * (-0.5 / config.length_scale_km**2))
    r = np.sqrt(sq_km2) / config.length_scale_km
    return (1.0 + r) * np.exp(-r)


def _correlation_of_dot(work: np.ndarray, config: AssimilationConfig) -> np.ndarray:
    """``rho(d)`` from the dot products ``a.b`` of positions on the sphere, km**2, computed in place."""
    if config.correlation == "gaussian":
        # -|a - b|^2 / (2 L^2) = (a.b - R^2) / L^2 on the sphere
        work -= EARTH_RADIUS_KM**2
        work *= 1.0 / config.length_scale_km**2
        np.minimum(work, 0.0, out=work)
        np.exp(work, out=work)
        return work
    work *= -2.0
    work += 2.0 * EARTH_RADIUS_KM**2
    np.maximum(work, 0.0, out=work)
    return _correlation_of_squared(work, config)


def cell_correlation(space: StateSpace, config: AssimilationConfig) -> np.ndarray | None:
    """The static spatial correlation between every pair of sea cells, (P, P), read-only, cached per
    grid, sea mask, correlation family and length scale (the values :func:`covariance_columns` gives a
    stencil's corners, so that ``G = C_s H^T`` can be gathered from it).

    :param space: the sea cells
    :param config: correlation family, length scale and localization
    :return: None for a localised config (sparse columns) or more sea cells than
        :data:`CELL_CORRELATION_BYTES` holds: build the columns with :func:`covariance_columns` then
    """
    if config.localization_km is not None or space.n_cells**2 * 8 > CELL_CORRELATION_BYTES:
        return None
    key = (
        space.grid.shape,
        float(space.grid.lon[0]),
        float(space.grid.lat[0]),
        float(space.grid.dlon),
        float(space.grid.dlat),
        hashlib.blake2b(space.sea.tobytes(), digest_size=8).hexdigest(),
        config.correlation,
        config.length_scale_km,
    )
    rho = _cell_correlation_cache.get(key)
    if rho is None:
        xyz = space.xyz_km[space.cells]
        rho = _correlation_of_dot(xyz @ xyz.T, config)
        rho.setflags(write=False)
        _cell_correlation_cache[key] = rho
        while len(_cell_correlation_cache) > 4:
            _cell_correlation_cache.popitem(last=False)
    else:
        _cell_correlation_cache.move_to_end(key)
    return rho


def time_correlation(times_h: np.ndarray, config: AssimilationConfig) -> np.ndarray:
    """Temporal correlation ``exp(-|t_i - t_j| / tau)`` between frames.

    :param times_h: frame times, hours, shape (T,)
    :param config: gives ``time_scale_h``
    :return: correlation matrix, shape (T, T)
    """
    t = np.asarray(times_h, dtype=np.float64)
    return np.exp(-np.abs(t[:, None] - t[None, :]) / config.time_scale_h)


class StateSpace:
    """The sea cells of a grid, which are the analysed state at each frame.

    :param grid: the grid, shape (ny, nx)
    :param sea: True on sea cells, shape (ny, nx)
    """

    def __init__(self, grid: Grid, sea: np.ndarray, xyz_km: np.ndarray | None = None) -> None:
        sea = np.asarray(sea, dtype=bool)
        if sea.shape != grid.shape:
            raise ValueError(f"sea must have the grid's shape {grid.shape}, got {sea.shape}")
        if not sea.any():
            raise ValueError("sea has no sea cell: nothing to analyse")
        self.grid = grid
        self.sea = sea
        #: flat (row-major) indices of the sea cells, shape (P,)
        self.cells = np.flatnonzero(sea)
        #: position of each grid cell in the state, -1 on land, shape (ny * nx,)
        self.state_index = np.full(sea.size, -1, dtype=np.int64)
        self.state_index[self.cells] = np.arange(self.cells.size)
        #: cell-centre positions, km, shape (ny * nx, 3)
        self.xyz_km = cell_xyz_km(grid) if xyz_km is None else xyz_km

    def subspace(self, positions: np.ndarray) -> StateSpace:
        """The state of some of these sea cells, in ascending grid order (the cells' positions on the
        sphere are shared, not recomputed).

        :param positions: positions in this state, shape (c,), c >= 1, any order, repeats allowed
        """
        sea = np.zeros(self.sea.size, dtype=bool)
        sea[self.cells[positions]] = True
        return StateSpace(self.grid, sea.reshape(self.sea.shape), xyz_km=self.xyz_km)

    @property
    def n_cells(self) -> int:
        """P, the number of sea cells."""
        return int(self.cells.size)

    def to_state(self, field: np.ndarray) -> np.ndarray:
        """The sea cells of a field.

        :param field: values on the grid, shape (T, ny, nx)
        :return: values on the sea cells, shape (T, P)
        """
        return field.reshape(field.shape[0], -1)[:, self.cells]

    def to_field(self, state: np.ndarray) -> np.ndarray:
        """A field from sea-cell values.

        :param state: values on the sea cells, shape (T, P)
        :return: values on the grid, shape (T, ny, nx), NaN on land
        """
        out = np.full((state.shape[0], self.sea.size), np.nan)
        out[:, self.cells] = state
        return out.reshape(state.shape[0], *self.grid.shape)


def covariance_columns(
    space: StateSpace, cells: np.ndarray, weights: np.ndarray, config: AssimilationConfig
) -> np.ndarray | sp.csc_matrix:
    """Spatial columns ``G = C_s H^T`` of the background correlation at the samples' stencils.

    :param space: the state's sea cells
    :param cells: flat grid indices of each sample's bilinear stencil, shape (m, 4), lower-left first
        (as :func:`sb3_ocean.ocean.grid.bilinear_weights` returns them)
    :param weights: bilinear weights, shape (m, 4), rows summing to 1
    :param config: correlation family, length scale and localization cut-off
    :return: ``G``, shape (P, m), dimensionless: a dense array without localization, a CSC sparse matrix
        holding only cells within the cut-off with it
    """
    m = cells.shape[0]
    if config.localization_km is None:
        # The hot loop of a dense analysis (P x 4m kernel values): in place, one temporary.
        work = space.xyz_km[space.cells] @ space.xyz_km[cells.reshape(-1)].T  # (P, 4m) a.b, km^2
        rho = _correlation_of_dot(work, config)
        return np.einsum("pmk,mk->pm", rho.reshape(space.n_cells, m, 4), weights)
    cutoff = config.localization_km
    nx = space.grid.shape[1]
    rows_out: list[np.ndarray] = []
    vals_out: list[np.ndarray] = []
    indptr = np.zeros(m + 1, dtype=np.int64)
    flat = np.arange(space.sea.size).reshape(space.grid.shape)
    for j in range(m):
        rows, cols = window(space.grid, int(cells[j, 0] // nx), int(cells[j, 0] % nx), cutoff)
        near = space.state_index[flat[rows, cols].reshape(-1)]
        near = near[near >= 0]  # sea cells of the window, ascending: CSC order
        d = chord_distance_km(space.xyz_km[space.cells[near]], space.xyz_km[cells[j]])  # (W, 4)
        values = (spatial_correlation(d, config) * gaspari_cohn(d, cutoff)) @ weights[j]
        keep = values != 0.0
        rows_out.append(near[keep])
        vals_out.append(values[keep])
        indptr[j + 1] = indptr[j] + int(keep.sum())
    return sp.csc_matrix(
        (np.concatenate(vals_out), np.concatenate(rows_out), indptr), shape=(space.n_cells, m)
    )
