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

import hashlib
from collections import OrderedDict
from typing import Any

import numpy as np
from scipy import ndimage

from sb3_ocean.assimilation.config import AssimilationConfig
from sb3_ocean.assimilation.covariance import StateSpace, chord_distance_km
from sb3_ocean.assimilation.localization import gaspari_cohn
from sb3_ocean.ocean.grid import Grid

#: Ensembles kept per process by :func:`scenario_ensemble` (17 MB each for 40 members on the paper's
#: 50 x 50 x 21 window).
MEMBER_CACHE_SIZE = 32
_member_cache: OrderedDict[tuple[Any, ...], Any] = OrderedDict()
_taper_cache: OrderedDict[tuple[Any, ...], np.ndarray] = OrderedDict()


def _fill_land(field: np.ndarray, sea: np.ndarray) -> np.ndarray:
    """Land cells given their nearest sea cell's value, so a warp near the coast reads sea values."""
    if sea.all():
        return field
    _, (rows, cols) = ndimage.distance_transform_edt(~sea, return_indices=True)
    return field[rows, cols]


def displacement_members(
    background: np.ndarray, grid: Grid, config: AssimilationConfig, seed: int,
    sea: np.ndarray | None = None, times_h: np.ndarray | None = None,
) -> np.ndarray:
    """Ensemble members drawn from a background: each the background seen through a random displacement.

    Member ``k`` at frame ``i`` is ``background[i](x - d_k,i(x))`` (cubic interpolation; reads beyond
    the grid take the edge value), with ``d_k`` independent smooth displacement fields of rms
    ``config.member_displacement_km`` per component, correlation length
    ``config.member_displacement_length_km`` and AR(1) memory ``config.member_displacement_time_scale_h``
    (the statistics :func:`~sb3_ocean.ocean.generator.displacement_fields` draws), clipped to 9.5 cells.

    :param background: the forecast, degC, shape (Tb, ny, nx), NaN on land only
    :param grid: its grid
    :param config: gives ``n_members`` and the ``member_*`` statistics
    :param seed: seed of the draws (the same seed gives the same members)
    :param sea: sea mask (ny, nx); default: where ``background`` is finite at every frame
    :param times_h: frame times, h, shape (Tb,), evenly spaced; default 12-hourly
    :return: members, degC, shape (N, Tb, ny, nx), NaN on land
    """
    from sb3_ocean.ocean.generator import ErrorModel, displace, displacement_fields

    background = np.asarray(background, dtype=np.float64)
    if background.ndim != 3 or background.shape[1:] != grid.shape:
        raise ValueError(f"background must have shape (Tb, {grid.shape[0]}, {grid.shape[1]}), got {background.shape}")
    sea = np.all(np.isfinite(background), axis=0) if sea is None else np.asarray(sea, dtype=bool)
    if not np.all(np.isfinite(background[:, sea])):
        raise ValueError("background has NaN or infinite values over sea cells")
    step_h = 12.0
    if times_h is not None:
        steps = np.diff(np.asarray(times_h, dtype=np.float64))
        if steps.size == 0 or np.ptp(steps) > 1e-6 * max(steps.max(), 1.0):
            raise ValueError("times_h must be evenly spaced to draw AR(1) displacements")
        step_h = float(steps[0])
    model = ErrorModel("flow", config.member_displacement_km, config.member_displacement_length_km,
                       config.member_displacement_time_scale_h, 0.0, 1.0, 1.0)
    rng = np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=(0x6D656D,)))
    d = displacement_fields(rng, background.shape[0], grid.shape, grid, model, n=config.n_members, step_h=step_h)
    # Each frame's spline coefficients are computed once; one interpolation call warps every member.
    out = np.empty((config.n_members, *background.shape))
    for i, frame in enumerate(background):
        coeffs = ndimage.spline_filter(_fill_land(frame, sea), order=3, mode="nearest")
        out[:, i] = displace(coeffs, d[:, i], prefiltered=True)
    out[:, :, ~sea] = np.nan
    return out


def scenario_ensemble(scenario: Any, config: AssimilationConfig) -> EnsembleCovariance:
    """The ensemble part of B for a scenario, members drawn from its background (cached per process).

    The members (:func:`displacement_members`, seeded by the scenario's seed) are interpolated in time
    onto the truth frames, as the background is, and kept as scaled anomalies.

    :param scenario: a :class:`~sb3_ocean.ocean.scenario.Scenario`
    :param config: gives ``n_members``, the ``member_*`` statistics and the localization
    """
    from sb3_ocean.ocean.preprocessing import interpolate_frames

    digest = hashlib.blake2b(np.ascontiguousarray(scenario.background).tobytes(), digest_size=16).hexdigest()
    key = (digest, scenario.grid.shape, int(scenario.seed), config.n_members, config.member_displacement_km,
           config.member_displacement_length_km, config.member_displacement_time_scale_h,
           config.ensemble_localization_km)
    ens = _member_cache.get(key)
    if ens is None:
        members = displacement_members(scenario.background, scenario.grid, config, scenario.seed,
                                       sea=scenario.sea, times_h=scenario.background_times_h)
        members = np.stack([interpolate_frames(m, scenario.background_times_h, scenario.truth_times_h)
                            for m in members])
        ens = EnsembleCovariance(StateSpace(scenario.grid, scenario.sea), members, config)
        _member_cache[key] = ens
        while len(_member_cache) > MEMBER_CACHE_SIZE:
            _member_cache.popitem(last=False)
    else:
        _member_cache.move_to_end(key)
    return ens


def check_members(members: np.ndarray, n_frames: int, grid: Grid, sea: np.ndarray, name: str = "ensemble") -> np.ndarray:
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


def taper_matrix(space: StateSpace, cutoff_km: float) -> np.ndarray:
    """Gaspari-Cohn taper between every pair of sea cells, (P, P), cached per grid, mask and cut-off."""
    key = (space.grid.shape, float(space.grid.lon[0]), float(space.grid.lat[0]), float(space.grid.dlon),
           float(space.grid.dlat), hashlib.blake2b(space.sea.tobytes(), digest_size=8).hexdigest(), cutoff_km)
    rho = _taper_cache.get(key)
    if rho is None:
        xyz = space.xyz_km[space.cells]
        rho = gaspari_cohn(chord_distance_km(xyz, xyz), cutoff_km)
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
        #: scaled anomalies X / sqrt(N - 1), K, shape (T, P, N): B_e = (X X^T) o rho
        self.x = np.ascontiguousarray(np.moveaxis(anomalies, 0, -1)) / np.sqrt(n - 1.0)
        self.x.setflags(write=False)
        self.rho = taper_matrix(space, config.ensemble_localization_km)
        self.n_members = n
        self.space = space

    @property
    def variance(self) -> np.ndarray:
        """Diagonal of B_e (rho is 1 on the diagonal), K**2, (T, P)."""
        return np.einsum("tpn,tpn->tp", self.x, self.x)

    def stencil_values(self, frame: np.ndarray, state_index: np.ndarray) -> np.ndarray:
        """Scaled anomalies at each sample's stencil, (m, 4, N)."""
        return self.x[frame[:, None], state_index]

    def hbh(self, va: np.ndarray, sa: np.ndarray, wa: np.ndarray, vb: np.ndarray, sb: np.ndarray,
            wb: np.ndarray) -> np.ndarray:
        """``H_a B_e H_b^T``, K**2, (ma, mb), from stencil values (m, 4, N), indices (m, 4), weights (m, 4)."""
        corner = np.einsum("ian,jbn->iajb", va, vb) * self.rho[sa[:, :, None, None], sb[None, None, :, :]]
        return np.einsum("iajb,ia,jb->ij", corner, wa, wb)

    def coefficients(self, v: np.ndarray, s: np.ndarray, w: np.ndarray, rows: np.ndarray | None = None) -> np.ndarray:
        """``A[p, j, :] = sum_c w_jc rho[p, s_jc] V[j, c, :]``, (P or len(rows), m, N)."""
        rho = self.rho if rows is None else self.rho[rows]
        weighted = rho[:, s] * w[None]  # (P, m, 4)
        return np.matmul(weighted.transpose(1, 0, 2), v).transpose(1, 0, 2)  # (m, P, 4) @ (m, 4, N)

    def columns(self, a: np.ndarray, frames: np.ndarray | slice = slice(None),
                rows: np.ndarray | slice = slice(None)) -> np.ndarray:
        """Columns of ``B_e H^T`` at the chosen frames and cells from :meth:`coefficients`, (T', P', m)."""
        x = self.x[frames][:, rows]  # (T', P', N)
        return np.matmul(np.moveaxis(x, 0, 1), np.moveaxis(a, 1, 2)).transpose(1, 0, 2)

    def increment(self, v: np.ndarray, s: np.ndarray, w: np.ndarray, z: np.ndarray) -> np.ndarray:
        """``B_e H^T z`` on the state, (T, P), without forming the columns."""
        coeff = (self.rho[:, s.reshape(-1)] @ (w.reshape(-1, 1) * np.repeat(z, 4)[:, None] * v.reshape(-1, v.shape[-1])))
        return np.einsum("tpn,pn->tp", self.x, coeff)
