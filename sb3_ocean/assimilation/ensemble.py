"""Ensemble and hybrid background covariances: a flow-dependent B built from the forecast itself.

A static B says the forecast is equally wrong everywhere. Real forecast errors are mostly position and
phase errors of fronts and eddies, largest where the field changes fastest; an ensemble of forecasts
that differ by such errors carries that structure. Here

``B = w_s B_s + w_e (X X^T / (N - 1)) o rho``

with ``B_s`` the separable static covariance (:mod:`~sb3_ocean.assimilation.covariance`), ``X`` the
members' anomalies about their mean over every sea cell and frame (T, P, N), and ``rho`` a Gaspari-Cohn
taper in space (localization: it removes the spurious long-range correlations of a small ensemble). The
taper is applied in space only: the members' own time evolution carries the time correlation.

Members come from a user's ensemble forecast (an array or a netCDF variable with a member dimension), or
are drawn by :func:`displacement_members`: the *background* warped by independent smooth random
displacements with the twin's statistics (never the truth, which a real system does not have).

Everything is computed in factored form: with the samples' stencil cells ``q`` and weights ``w``,
``H B_e H^T = (V V^T) o rho_qq`` contracted with the weights (V: the anomalies at the stencils), and a
column of ``B_e H^T`` is ``X[t, p, :] . A[p, j, :]`` with ``A[p, j] = sum_c w_jc rho[p, q_jc] V[j, c]``,
so nothing of size (T P)^2 is ever formed.
"""

from __future__ import annotations

import contextlib
import hashlib
import math
from collections import OrderedDict
from collections.abc import Iterator
from typing import Any

import numpy as np
from scipy import ndimage

from sb3_ocean.assimilation.config import AssimilationConfig
from sb3_ocean.assimilation.covariance import StateSpace, chord_distance_km
from sb3_ocean.assimilation.localization import gaspari_cohn
from sb3_ocean.deprecation import moved_names
from sb3_ocean.ocean.grid import Grid

#: Bytes of ensembles kept per process by :func:`scenario_ensemble`, least recently used dropped first
#: (about 17.5 MB an ensemble for 40 members on the paper's 50 x 50 x 21 window, so 2 GiB hold about 120:
#: a training pool of 64 scenarios with its validation scenarios, or an evaluation cell of 100). The most
#: recent ensemble is always kept. Lower it on a machine short of memory; each process has its own cache.
MEMBER_CACHE_BYTES = 2 * 1024**3
_member_cache: OrderedDict[tuple[Any, ...], Any] = OrderedDict()
#: Ensembles given for a scenario (:func:`pinned_members`), looked up before drawing members.
_pinned: dict[tuple[Any, ...], Any] = {}
_taper_cache: OrderedDict[tuple[Any, ...], np.ndarray] = OrderedDict()
#: The largest localization taper (sea cells squared, 8 bytes each) an ensemble or hybrid B builds: 8
#: GiB, about 32,000 sea cells (a 180 x 180 grid).
MAX_TAPER_BYTES = 8 * 1024**3
_TAPER_BLOCK = 1024
#: The taper's rows at a verification lattice's cells, shared by every ensemble on one grid.
_lattice_taper_cache: OrderedDict[tuple[Any, ...], np.ndarray] = OrderedDict()


def _fill_land(field: np.ndarray, sea: np.ndarray) -> np.ndarray:
    """Land cells given their nearest sea cell's value, so a warp near the coast reads sea values."""
    if sea.all():
        return field
    _, (rows, cols) = ndimage.distance_transform_edt(~sea, return_indices=True)
    return field[rows, cols]


def displacement_members(
    background: np.ndarray,
    grid: Grid,
    config: AssimilationConfig,
    seed: int,
    sea: np.ndarray | None = None,
    times_h: np.ndarray | None = None,
) -> np.ndarray:
    """Ensemble members drawn from a background: each the background seen through a random displacement.

    Member ``k`` at frame ``i`` is ``background[i](x - d_k,i(x))`` (cubic interpolation; reads beyond
    the grid take the edge value), with ``d_k`` independent smooth displacement fields of rms
    ``config.member_displacement_km`` per component, correlation length
    ``config.member_displacement_length_km`` and AR(1) memory ``config.member_displacement_time_scale_h``
    (the statistics :func:`~sb3_ocean.ocean.twins.displacement_fields` draws), clipped to 9.5 cells.

    :param background: the forecast, degC, shape (Tb, ny, nx), NaN on land only
    :param grid: its grid
    :param config: gives ``n_members`` and the ``member_*`` statistics
    :param seed: seed of the draws (the same seed gives the same members)
    :param sea: sea mask (ny, nx); default: where ``background`` is finite at every frame
    :param times_h: frame times, h, shape (Tb,), evenly spaced; default 12-hourly
    :return: members, degC, shape (N, Tb, ny, nx), NaN on land
    """
    from sb3_ocean.ocean.twins import ErrorModel, displace, displacement_fields

    background = np.asarray(background, dtype=np.float64)
    if background.ndim != 3 or background.shape[1:] != grid.shape:
        raise ValueError(
            f"background must have shape (Tb, {grid.shape[0]}, {grid.shape[1]}), got {background.shape}"
        )
    sea = np.all(np.isfinite(background), axis=0) if sea is None else np.asarray(sea, dtype=bool)
    if not np.all(np.isfinite(background[:, sea])):
        raise ValueError("background has NaN or infinite values over sea cells")
    step_h = 12.0
    if times_h is not None:
        steps = np.diff(np.asarray(times_h, dtype=np.float64))
        if steps.size == 0 or np.ptp(steps) > 1e-6 * max(steps.max(), 1.0):
            raise ValueError("times_h must be evenly spaced to draw AR(1) displacements")
        step_h = float(steps[0])
    model = ErrorModel(
        "flow",
        config.member_displacement_km,
        config.member_displacement_length_km,
        config.member_displacement_time_scale_h,
        0.0,
        1.0,
        1.0,
    )
    rng = np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=(0x6D656D,)))
    d = displacement_fields(
        rng, background.shape[0], grid.shape, grid, model, n=config.n_members, step_h=step_h
    )
    # Each frame's spline coefficients are computed once; one interpolation call warps every member.
    out = np.empty((config.n_members, *background.shape))
    for i, frame in enumerate(background):
        coeffs = ndimage.spline_filter(_fill_land(frame, sea), order=3, mode="nearest")
        out[:, i] = displace(coeffs, d[:, i], prefiltered=True)
    out[:, :, ~sea] = np.nan
    return out


def _background_digest(scenario: Any) -> str:
    return hashlib.blake2b(np.ascontiguousarray(scenario.background).tobytes(), digest_size=16).hexdigest()


def member_seed(scenario: Any, digest: str | None = None) -> int:
    """The seed of the members drawn for a scenario: its own seed, or for a scenario without one (read
    from files) a number taken from its background's values, so the same file gives the same members.

    :param scenario: a :class:`~sb3_ocean.ocean.scenario.Scenario`
    :param digest: its background's digest if already computed (it is hashed otherwise)
    """
    if scenario.seed is not None:
        return int(scenario.seed)
    return int((_background_digest(scenario) if digest is None else digest)[:16], 16)


def _window_digest(scenario: Any) -> str:
    """Digest of what places the members besides the background's values: the grid's coordinates
    (the displacements' km per cell, the taper) and both time axes (the displacements' time steps,
    the frames the members are interpolated onto)."""
    h = hashlib.blake2b(digest_size=16)
    for a in (scenario.grid.lon, scenario.grid.lat, scenario.background_times_h, scenario.truth_times_h):
        a = np.ascontiguousarray(a, dtype=np.float64)
        h.update(np.int64(a.size).tobytes())
        h.update(a.tobytes())
    return h.hexdigest()


def _member_key(scenario: Any, config: AssimilationConfig) -> tuple[Any, ...]:
    """The cache key of a scenario's members; its third entry is their seed (:func:`member_seed`)."""
    digest = _background_digest(scenario)
    return (
        digest,
        _window_digest(scenario),
        member_seed(scenario, digest),
        config.n_members,
        config.member_displacement_km,
        config.member_displacement_length_km,
        config.member_displacement_time_scale_h,
        config.ensemble_localization_km,
    )


@contextlib.contextmanager
def pinned_members(scenario: Any, config: AssimilationConfig, ensemble: EnsembleCovariance) -> Iterator[None]:
    """Within the block, the ensemble part of ``config``'s B for ``scenario`` is ``ensemble`` (e.g. a
    real ensemble forecast's members) instead of members drawn from the background: every
    :func:`scenario_ensemble` call for them, so the variance planners and rewards plan under it.

    :param scenario: the scenario (matched by its background values, grid and seed)
    :param config: an ensemble or hybrid error model
    :param ensemble: the members' covariance on the scenario's truth frames
    """
    if not config.uses_ensemble:
        raise ValueError("pinned_members needs config.covariance 'ensemble' or 'hybrid'")
    key = _member_key(scenario, config)
    previous = _pinned.get(key)
    _pinned[key] = ensemble
    try:
        yield
    finally:
        if previous is None:
            _pinned.pop(key, None)
        else:
            _pinned[key] = previous


def scenario_ensemble(scenario: Any, config: AssimilationConfig) -> EnsembleCovariance:
    """The ensemble part of B for a scenario, members drawn from its background (cached per process), or
    the members given for it inside a :func:`pinned_members` block.

    The members (:func:`displacement_members`, seeded by :func:`member_seed`) are interpolated in time
    onto the truth frames, as the background is, and kept as scaled anomalies.

    :param scenario: a :class:`~sb3_ocean.ocean.scenario.Scenario`
    :param config: gives ``n_members``, the ``member_*`` statistics and the localization
    """
    from sb3_ocean.ocean.preprocessing import interpolate_frames

    key = _member_key(scenario, config)
    if key in _pinned:
        return _pinned[key]
    ens = _member_cache.get(key)
    if ens is None:
        members = displacement_members(
            scenario.background,
            scenario.grid,
            config,
            key[2],  # member_seed(scenario), already in the key
            sea=scenario.sea,
            times_h=scenario.background_times_h,
        )
        members = np.stack(
            [interpolate_frames(m, scenario.background_times_h, scenario.truth_times_h) for m in members]
        )
        ens = EnsembleCovariance(StateSpace(scenario.grid, scenario.sea), members, config)
        _member_cache[key] = ens
        _trim_member_cache()
    else:
        _member_cache.move_to_end(key)
    return ens


def _trim_member_cache() -> None:
    """Drop the least recently used ensembles until the cache holds at most MEMBER_CACHE_BYTES (the
    newest is kept whatever its size)."""
    held = sum(ens.nbytes for ens in _member_cache.values())
    while len(_member_cache) > 1 and held > MEMBER_CACHE_BYTES:
        _, dropped = _member_cache.popitem(last=False)
        held -= dropped.nbytes


def check_members(
    members: np.ndarray, n_frames: int, grid: Grid, sea: np.ndarray, name: str = "ensemble"
) -> np.ndarray:
    """Validate an ensemble: (N >= 2, n_frames, ny, nx), finite over sea; returns it as float64.

    :raises ValueError: naming ``name`` for fewer than 2 members, a wrong shape or grid, NaN over sea
    """
    members = np.asarray(members, dtype=np.float64)
    if members.ndim != 4:
        raise ValueError(f"{name} must have shape (members, frames, ny, nx), got {members.shape}")
    if members.shape[0] < 2:
        raise ValueError(f"{name} must have at least 2 members for a covariance, got {members.shape[0]}")
    if members.shape[1:] != (n_frames, *grid.shape):
        raise ValueError(
            f"{name} must have shape (members, {n_frames}, {grid.shape[0]}, {grid.shape[1]}) matching the "
            f"background's frames and grid, got {members.shape}"
        )
    if not np.all(np.isfinite(members[:, :, sea])):
        raise ValueError(f"{name} has NaN or infinite values over sea cells")
    return members


def _taper_key(space: StateSpace, cutoff_km: float) -> tuple[Any, ...]:
    return (
        space.grid.shape,
        float(space.grid.lon[0]),
        float(space.grid.lat[0]),
        float(space.grid.dlon),
        float(space.grid.dlat),
        hashlib.blake2b(space.sea.tobytes(), digest_size=8).hexdigest(),
        cutoff_km,
    )


def taper_matrix(space: StateSpace, cutoff_km: float) -> np.ndarray:
    """Gaspari-Cohn taper between every pair of sea cells, (P, P), cached per grid, mask and cut-off."""
    key = _taper_key(space, cutoff_km)
    rho = _taper_cache.get(key)
    if rho is None:
        n = int(space.cells.size)
        if n * n * 8 > MAX_TAPER_BYTES:
            raise ValueError(
                f"the ensemble B's localization taper over {n:,} sea cells needs {n * n * 8 / 1e9:.1f} GB, "
                f"more than MAX_TAPER_BYTES ({MAX_TAPER_BYTES / 1e9:.1f} GB): use a coarser resolution or "
                f"a smaller box (at most {math.isqrt(MAX_TAPER_BYTES // 8):,} sea cells)"
            )
        xyz = space.xyz_km[space.cells]
        rho = np.empty((n, n))
        for start in range(0, n, _TAPER_BLOCK):  # in row blocks: no (n, n) temporaries beside the result
            rows = slice(start, start + _TAPER_BLOCK)
            rho[rows] = gaspari_cohn(chord_distance_km(xyz[rows], xyz), cutoff_km)
        rho.setflags(write=False)
        _taper_cache[key] = rho
        while len(_taper_cache) > 4:
            _taper_cache.popitem(last=False)
    return rho


class EnsembleCovariance:
    """The localized ensemble part of B over a state space, in factored form.

    :param space: the sea cells
    :param members: members on the analysis frames, degC, (N, T, ny, nx)
    :param config: gives ``ensemble_localization_km`` (the weight is applied by the caller)
    """

    def __init__(self, space: StateSpace, members: np.ndarray, config: AssimilationConfig) -> None:
        n = members.shape[0]
        state = members.reshape(n, members.shape[1], -1)[:, :, space.cells]  # (N, T, P)
        anomalies = state - state.mean(axis=0, keepdims=True)
        # Stored cell-major, (P, T, N): the columns of B_e H^T are one (T, N) @ (N, m) product per cell.
        self._x_cells = np.ascontiguousarray(anomalies.transpose(2, 1, 0)) / np.sqrt(n - 1.0)
        self._x_cells.setflags(write=False)
        self.rho = taper_matrix(space, config.ensemble_localization_km)
        self._taper_key = _taper_key(space, config.ensemble_localization_km)
        self.n_members = n
        self.space = space
        self._lattices: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = {}
        self._variance: np.ndarray | None = None

    @property
    def x(self) -> np.ndarray:
        """Scaled anomalies X / sqrt(N - 1), K, shape (T, P, N), read-only: B_e = (X X^T) o rho."""
        return self._x_cells.transpose(1, 0, 2)

    @property
    def variance(self) -> np.ndarray:
        """Diagonal of B_e (rho is 1 on the diagonal), K**2, (T, P), read-only (computed once)."""
        if self._variance is None:
            self._variance = np.einsum("ptn,ptn->tp", self._x_cells, self._x_cells)
            self._variance.setflags(write=False)
        return self._variance

    def stencil_values(self, frame: np.ndarray, state_index: np.ndarray) -> np.ndarray:
        """Scaled anomalies at each sample's stencil, (m, 4, N)."""
        return self._x_cells[state_index, frame[:, None]]

    def hbh(
        self, va: np.ndarray, sa: np.ndarray, wa: np.ndarray, vb: np.ndarray, sb: np.ndarray, wb: np.ndarray
    ) -> np.ndarray:
        """``H_a B_e H_b^T``, K**2, (ma, mb), from stencil values (m, 4, N), indices and weights (m, 4)."""
        n = va.shape[-1]
        corner = va.reshape(-1, n) @ vb.reshape(-1, n).T  # (4 ma, 4 mb): one matrix product
        corner *= self.rho[np.ix_(sa.reshape(-1), sb.reshape(-1))]
        corner *= wa.reshape(-1, 1) * wb.reshape(1, -1)
        return corner.reshape(va.shape[0], 4, vb.shape[0], 4).sum(axis=(1, 3))

    def lattice(self, stride: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Every ``stride``-th frame and sea cell (along each grid axis), cached: ``(frames, cells,
        rho[cells], x at them cell-major (P', T', N))``."""
        cached = self._lattices.get(stride)
        if cached is None:
            t = self.x.shape[0]
            frames = np.arange(0, t, stride)
            rows, cols = np.divmod(self.space.cells, self.space.grid.shape[1])
            cells = np.flatnonzero((rows % stride == 0) & (cols % stride == 0))
            x_cells = np.ascontiguousarray(self._x_cells[cells][:, frames])
            rho_key = (*self._taper_key, stride)
            rho = _lattice_taper_cache.get(rho_key)
            if rho is None:
                rho = np.ascontiguousarray(self.rho[cells])
                _lattice_taper_cache[rho_key] = rho
                while len(_lattice_taper_cache) > 4:
                    _lattice_taper_cache.popitem(last=False)
            cached = (frames, cells, rho, x_cells)
            for a in cached:
                a.setflags(write=False)
            self._lattices[stride] = cached
        return cached

    @property
    def nbytes(self) -> int:
        """Bytes this ensemble holds of its own (the anomalies and their lattice copies; the taper is
        shared per grid)."""
        own = self._x_cells.nbytes + (0 if self._variance is None else self._variance.nbytes)
        for frames, cells, _, x_cells in self._lattices.values():
            own += frames.nbytes + cells.nbytes + x_cells.nbytes
        return int(own)

    def coefficients(
        self, v: np.ndarray, s: np.ndarray, w: np.ndarray, rho: np.ndarray | None = None
    ) -> np.ndarray:
        """``A[p, j, :] = sum_c w_jc rho[p, s_jc] V[j, c, :]``, (P, m, N) (over the rows of ``rho``)."""
        rho = self.rho if rho is None else rho
        weighted = rho[:, s] * w[None]  # (P, m, 4)
        return np.matmul(weighted.transpose(1, 0, 2), v).transpose(1, 0, 2)  # (m, P, 4) @ (m, 4, N)

    def columns(self, a: np.ndarray, x_cells: np.ndarray | None = None) -> np.ndarray:
        """Columns of ``B_e H^T`` from :meth:`coefficients`, (T', P', m); over every cell and frame, or
        over the cell-major anomalies ``x_cells`` (P', T', N) of a :meth:`lattice`. The result is the
        transposed view of a C-contiguous (P', T', m) array: ``.transpose(1, 0, 2).reshape(-1, m)``
        gives the cell-major rows without a copy."""
        x = self._x_cells if x_cells is None else x_cells
        return np.matmul(x, np.moveaxis(a, 1, 2)).transpose(1, 0, 2)

    def block_columns(self, v: np.ndarray, s: np.ndarray, w: np.ndarray, cells: slice) -> np.ndarray:
        """Columns of ``B_e H^T`` at a slice of the sea cells over every frame, cell-major (c, T, m),
        C-contiguous, from stencil values (m, 4, N), indices and weights (m, 4)."""
        a = self.coefficients(v, s, w, rho=self.rho[cells])  # (c, m, N)
        return np.matmul(self._x_cells[cells], np.moveaxis(a, 1, 2))

    def increment(self, v: np.ndarray, s: np.ndarray, w: np.ndarray, z: np.ndarray) -> np.ndarray:
        """``B_e H^T z`` on the state, (T, P), without forming the columns."""
        coeff = self.rho[:, s.reshape(-1)] @ (
            w.reshape(-1, 1) * np.repeat(z, 4)[:, None] * v.reshape(-1, v.shape[-1])
        )
        return np.einsum("ptn,pn->tp", self._x_cells, coeff)


moved_names(
    __name__,
    dict.fromkeys(
        ("EnsembleSequentialAnalysis", "sequential_analysis"), "sb3_ocean.assimilation.ensemble_sequential"
    ),
)
