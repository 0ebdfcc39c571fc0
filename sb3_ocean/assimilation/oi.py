"""Optimal interpolation (the BLUE, equal to 3D-Var) of survey samples into a space-time background.

``xa = xb + B H^T (H B H^T + R)^-1 (y - H xb)``

- ``xb`` (T, ny, nx) degC, the background on the truth frames; the state is its sea cells, (T, P);
- ``y`` (m,) degC, the measured values; ``H`` (m, T * P) bilinear in space at each sample's frame, built
  from :func:`sb3_ocean.ocean.grid.bilinear_weights`, the weights the environment samples the truth with;
- ``B`` separable space-time covariance (:mod:`sb3_ocean.assimilation.covariance`), of which only the
  columns ``B H^T`` are built, in factored form, or an ensemble or hybrid B
  (:mod:`sb3_ocean.assimilation.ensemble`); ``R = sigma_o**2 I``;
- the m x m system is solved by Cholesky (``scipy.linalg.cho_factor``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp

from sb3_ocean.assimilation import diagnostics
from sb3_ocean.assimilation.config import AssimilationConfig
from sb3_ocean.assimilation.covariance import (
    StateSpace,
    cell_correlation,
    covariance_columns,
    time_correlation,
)
from sb3_ocean.assimilation.threads import single_blas_thread
from sb3_ocean.ocean.grid import Grid, bilinear_weights
from sb3_ocean.ocean.samples import check_samples

#: Sea cells whose columns of B H^T the ensemble or hybrid analysis builds at once (with their ensemble
#: coefficients, 8 (T + N) m bytes per cell: 1.6 MB for 21 frames, 105 samples and 40 members).
ANALYSIS_CELL_BLOCK = 32
TIME_TOLERANCE_H = 1e-6  #: a sample's time_h must equal its frame's time within this, hours
POSITION_TOLERANCE_DEG = 1e-6  #: a sample's lon/lat must equal the grid position of its x/y within this


@dataclass(frozen=True)
class Observations:
    """Samples resolved against a grid and its frames: the observation operator in stencil form.

    :param frame: truth frame of each sample, shape (m,)
    :param cells: flat grid indices of the bilinear stencil, shape (m, 4)
    :param state_index: the same cells as positions in the sea state (0 where the weight is 0), (m, 4)
    :param weights: bilinear weights, shape (m, 4)
    :param value: measured values y, degC, shape (m,)
    """

    frame: np.ndarray
    cells: np.ndarray
    state_index: np.ndarray
    weights: np.ndarray
    value: np.ndarray

    @property
    def n_obs(self) -> int:
        """m, the number of samples."""
        return int(self.value.size)

    def apply(self, state: np.ndarray) -> np.ndarray:
        """``H x``: the bilinear value of a state at each sample's place and frame.

        :param state: values on the sea cells, shape (T, P)
        :return: shape (m,)
        """
        return np.einsum("mk,mk->m", state[self.frame[:, None], self.state_index], self.weights)

    def spatial_rows(self, g: np.ndarray | sp.spmatrix) -> np.ndarray:
        """``H g``, the spatial part of ``H`` applied to the columns of ``g``, as a dense array.

        A dense ``g`` is read in stencil form (four weighted rows per sample), which costs less than
        building the sparse ``H``; a sparse ``g`` (a localised B's columns) goes through :meth:`matrix`.

        :param g: values on the sea cells per column, shape (P, k), dense or sparse
        :return: shape (m, k)
        """
        if sp.issparse(g):
            return np.asarray((self.matrix(g.shape[0]) @ g).toarray())
        return stencil_rows(np.asarray(g), self.state_index, self.weights)

    def matrix(self, n_cells: int) -> sp.csr_matrix:
        """The spatial part of ``H`` as a sparse matrix (each sample's frame is applied separately).

        :param n_cells: P, the number of sea cells
        :return: CSR matrix, shape (m, P), rows summing to 1
        """
        m = self.n_obs
        rows = np.repeat(np.arange(m), 4)
        return sp.csr_matrix(
            (self.weights.reshape(-1), (rows, self.state_index.reshape(-1))), shape=(m, n_cells)
        )


def stencil_rows(g: np.ndarray, state_index: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """``H g`` for a spatial ``H`` in stencil form.

    :param g: values on the sea cells per column, shape (P, k)
    :param state_index: each row's four stencil cells as positions in the sea state, shape (m, 4)
    :param weights: their bilinear weights, shape (m, 4)
    :return: shape (m, k)
    """
    return np.einsum("ic,icj->ij", weights, g[state_index])


def prepare_observations(
    samples: np.ndarray, grid: Grid, times_h: np.ndarray, space: StateSpace, name: str = "samples"
) -> Observations:
    """Validate samples against the grid, the frames and the sea, and resolve their stencils.

    :param samples: structured array of :data:`sb3_ocean.ocean.samples.SAMPLE_DTYPE`, shape (m,)
    :param grid: the background's grid
    :param times_h: the background's frame times, hours, shape (T,)
    :param space: the sea cells of ``grid``
    :param name: the argument name used in error messages
    :raises ValueError: empty samples, a frame out of range, a time that is not its frame's time, a
        position outside the grid or not on this grid, or a stencil that puts weight on land
    """
    samples = check_samples(samples, name)
    if samples.size == 0:
        raise ValueError(f"{name} is empty: a track needs at least one sample to assimilate")
    n_frames = times_h.size
    frame = samples["frame"].astype(np.int64)
    if np.any((frame < 0) | (frame >= n_frames)):
        bad = int(np.flatnonzero((frame < 0) | (frame >= n_frames))[0])
        raise ValueError(
            f"{name}['frame'][{bad}] = {frame[bad]} is outside the {n_frames} frames 0..{n_frames - 1}"
        )
    dt = np.abs(samples["time_h"] - times_h[frame])
    if np.any(dt > TIME_TOLERANCE_H):
        bad = int(np.argmax(dt))
        raise ValueError(
            f"{name}['time_h'][{bad}] = {samples['time_h'][bad]} h does not match times_h[{frame[bad]}] = "
            f"{times_h[frame[bad]]} h: samples and background disagree on the frame times"
        )
    x, y = samples["x"], samples["y"]
    inside = grid.contains_xy(x, y)
    if not np.all(inside):
        bad = int(np.flatnonzero(~inside)[0])
        ny, nx = grid.shape
        raise ValueError(
            f"{name}[{bad}] at cell coordinates (x={x[bad]:.3f}, y={y[bad]:.3f}) lies outside the grid "
            f"(x in [0, {nx - 1}], y in [0, {ny - 1}])"
        )
    lon, lat = grid.xy_to_lonlat(x, y)
    off = np.maximum(np.abs(lon - samples["lon"]), np.abs(lat - samples["lat"]))
    if np.any(off > POSITION_TOLERANCE_DEG):
        bad = int(np.argmax(off))
        raise ValueError(
            f"{name}[{bad}] lon/lat ({samples['lon'][bad]:.6f}, {samples['lat'][bad]:.6f}) differ from the "
            f"grid position of its x/y ({float(lon[bad]):.6f}, {float(lat[bad]):.6f}): samples and "
            "background are on different grids"
        )
    cells, weights = bilinear_weights(grid, x, y)
    state_index = space.state_index[cells]
    on_land = (state_index < 0) & (weights > 0)
    if np.any(on_land):
        bad = int(np.flatnonzero(on_land.any(axis=1))[0])
        raise ValueError(
            f"{name}[{bad}] at (x={x[bad]:.3f}, y={y[bad]:.3f}) has bilinear weight on a land cell: "
            "samples must lie where all four surrounding cells with non-zero weight are sea"
        )
    # A land corner with weight exactly 0 contributes nothing; point it at any sea cell.
    state_index = np.where(state_index < 0, 0, state_index)
    return Observations(frame=frame, cells=cells, state_index=state_index, weights=weights,
                        value=samples["value"].astype(np.float64))


def check_background(xb: np.ndarray, grid: Grid, times_h: np.ndarray, sea: np.ndarray | None,
                     name: str = "xb") -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Validate a background against its grid and frame times; returns ``(xb, times_h, sea)``.

    :param xb: background, degC, shape (T, ny, nx), finite on sea
    :param grid: its grid
    :param times_h: its frame times, hours, shape (T,), strictly increasing
    :param sea: sea mask (ny, nx), or None for the cells where ``xb`` is finite at every frame
    :param name: the background's argument name in error messages
    """
    xb = np.asarray(xb, dtype=np.float64)
    times_h = np.asarray(times_h, dtype=np.float64)
    if xb.ndim != 3 or xb.shape[1:] != grid.shape:
        raise ValueError(
            f"{name} must have shape (T, {grid.shape[0]}, {grid.shape[1]}) matching grid, got {xb.shape}"
        )
    if times_h.shape != (xb.shape[0],):
        raise ValueError(
            f"times_h must have shape ({xb.shape[0]},), one time per {name} frame, got {times_h.shape}"
        )
    if not np.all(np.isfinite(times_h)) or np.any(np.diff(times_h) <= 0):
        raise ValueError("times_h must be finite and strictly increasing (hours)")
    if sea is None:
        sea = np.all(np.isfinite(xb), axis=0)
    sea = np.asarray(sea, dtype=bool)
    if sea.shape != grid.shape:
        raise ValueError(f"sea must have the grid's shape {grid.shape}, got {sea.shape}")
    if not sea.any():
        raise ValueError("sea has no sea cell: nothing to analyse")
    if not np.all(np.isfinite(xb[:, sea])):
        raise ValueError(f"{name} has NaN or infinite values over sea cells")
    return xb, times_h, sea


def check_frame_cells(frame: int, cells: np.ndarray, n_frames: int, n_cells: int) -> np.ndarray:
    """``cells`` as an int64 array of sea-state positions, after checking them and ``frame``.

    :param frame: a frame index, 0 <= frame < n_frames
    :param cells: positions in the sea state, shape (c,)
    :param n_frames: T
    :param n_cells: P
    :raises ValueError: naming the argument and its allowed range
    """
    if isinstance(frame, bool) or not isinstance(frame, (int, np.integer)) or not 0 <= frame < n_frames:
        raise ValueError(f"frame must be an int in [0, {n_frames - 1}], got {frame!r}")
    cells = np.asarray(cells)
    if cells.ndim != 1 or not np.issubdtype(cells.dtype, np.integer):
        raise ValueError(f"cells must be a 1-d int array of sea-state positions, got {cells.dtype} "
                         f"shape {cells.shape}")
    if cells.size and (cells.min() < 0 or cells.max() >= n_cells):
        raise ValueError(f"cells must be sea-state positions in [0, {n_cells - 1}]")
    return cells.astype(np.int64, copy=False)


@dataclass(frozen=True)
class Analysis:
    """Result of :func:`analysis`. Arrays are read-only.

    :param mean: analysis xa, degC, shape (T, ny, nx), NaN on land
    :param variance: diagonal of Pa, K**2, shape (T, ny, nx), NaN on land; None when not computed
    :param prior_trace: tr(B) over the state (sea cells x frames), K**2
    :param posterior_trace: tr(Pa), K**2
    :param dfs: degrees of freedom for signal tr(HK), dimensionless, in [0, m]
    :param innovation: y - H xb, K, shape (m,)
    :param residual: y - H xa, K, shape (m,)
    """

    mean: np.ndarray
    variance: np.ndarray | None
    prior_trace: float
    posterior_trace: float
    dfs: float
    innovation: np.ndarray
    residual: np.ndarray

    @property
    def trace_ratio(self) -> float:
        """tr(Pa) / tr(B), in (0, 1]: the share of prior error variance left."""
        return self.posterior_trace / self.prior_trace

    @property
    def n_obs(self) -> int:
        """m, the number of samples assimilated."""
        return int(self.innovation.size)


def _frozen(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a


@single_blas_thread
def analysis(
    xb: np.ndarray,
    grid: Grid,
    times_h: np.ndarray,
    samples: np.ndarray,
    config: AssimilationConfig | None = None,
    sea: np.ndarray | None = None,
    compute_variance: bool = True,
    ensemble: Any = None,
) -> Analysis:
    """Optimal interpolation of samples into a background over the window.

    :param xb: background on the sampling frames, degC, shape (T, ny, nx), NaN allowed on land only
    :param grid: the grid of ``xb`` and of the samples' cell coordinates
    :param times_h: frame times, hours, shape (T,)
    :param samples: structured array of :data:`sb3_ocean.ocean.samples.SAMPLE_DTYPE`, shape (m,), m >= 1
    :param config: the error model (default :class:`AssimilationConfig()`)
    :param sea: sea mask (ny, nx); default: where ``xb`` is finite at every frame
    :param compute_variance: also return the posterior variance field (about T * P * m**2 flops)
    :param ensemble: members on the same frames, degC, (N, T, ny, nx), or an
        :class:`~sb3_ocean.assimilation.ensemble.EnsembleCovariance` built on the same grid, sea and
        frames: needed when ``config.covariance`` is ``"ensemble"`` or ``"hybrid"``, refused otherwise
    :return: the :class:`Analysis`
    :raises ValueError: naming the argument for mismatched shapes, times or grids, samples outside the
        grid or on land, or empty samples
    """
    config = AssimilationConfig() if config is None else config
    if not isinstance(config, AssimilationConfig):
        raise ValueError(f"config must be an AssimilationConfig, got {type(config).__name__}")
    xb, times_h, sea = check_background(xb, grid, times_h, sea)
    if config.uses_ensemble != (ensemble is not None):
        raise ValueError(
            f"ensemble must be given exactly when config.covariance is 'ensemble' or 'hybrid' "
            f"(covariance={config.covariance!r}, ensemble {'given' if ensemble is not None else 'None'})"
        )
    space = StateSpace(grid, sea)
    obs = prepare_observations(samples, grid, times_h, space)
    xb_state = space.to_state(xb)  # (T, P)
    if ensemble is not None:
        from sb3_ocean.assimilation.ensemble import EnsembleCovariance, check_members

        if isinstance(ensemble, EnsembleCovariance):
            same_cells = np.array_equal(ensemble.space.cells, space.cells)
            eg = ensemble.space.grid
            same_grid = np.array_equal(eg.lon, grid.lon) and np.array_equal(eg.lat, grid.lat)
            if ensemble.x.shape[:2] != xb_state.shape or not same_cells or not same_grid:
                raise ValueError("ensemble was built for another grid, sea mask or frame count than xb")
            ens = ensemble
        else:
            ens = EnsembleCovariance(space, check_members(ensemble, times_h.size, grid, sea), config)
        return _hybrid_analysis(space, obs, xb_state, times_h, ens, config, compute_variance)

    G = covariance_columns(space, obs.cells, obs.weights, config)  # (P, m)
    ct = config.sigma_b**2 * time_correlation(times_h, config)[:, obs.frame]  # (T, m), K^2
    HBHt = ct[obs.frame] * obs.spatial_rows(G)  # (m, m), K^2
    S = 0.5 * (HBHt + HBHt.T) + config.obs_error_std**2 * np.eye(obs.n_obs)
    factor = sla.cho_factor(S, lower=True)

    d = obs.value - obs.apply(xb_state)  # innovation, (m,)
    xa_state = xb_state + diagnostics.increment(G, ct, sla.cho_solve(factor, d))
    S_inv = sla.cho_solve(factor, np.eye(obs.n_obs))
    prior_trace = config.sigma_b**2 * xb_state.size
    posterior_trace = prior_trace - diagnostics.reduced_trace(S_inv, diagnostics.covariance_gram(G, ct))
    variance = None
    if compute_variance:
        variance = _frozen(space.to_field(diagnostics.posterior_variance(G, ct, S_inv, config.sigma_b)))
    return Analysis(
        mean=_frozen(space.to_field(xa_state)),
        variance=variance,
        prior_trace=float(prior_trace),
        posterior_trace=float(posterior_trace),
        dfs=diagnostics.degrees_of_freedom_for_signal(S_inv, config.obs_error_std),
        innovation=_frozen(d),
        residual=_frozen(obs.value - obs.apply(xa_state)),
    )


def _hybrid_analysis(space: StateSpace, obs: Observations, xb_state: np.ndarray, times_h: np.ndarray,
                     ens: Any, config: AssimilationConfig, compute_variance: bool) -> Analysis:
    """The analysis with ``B = w_s B_s + w_e B_e`` (ensemble or hybrid covariance)."""
    ws, we = config.static_share, config.ensemble_weight
    m = obs.n_obs
    v = ens.stencil_values(obs.frame, obs.state_index)  # (m, 4, N)
    HBHt = we * ens.hbh(v, obs.state_index, obs.weights, v, obs.state_index, obs.weights)
    ct = np.zeros((times_h.size, m))
    G = None  # the static spatial columns, transposed (m, P)
    if ws > 0:
        ct = ws * config.sigma_b**2 * time_correlation(times_h, config)[:, obs.frame]  # (T, m), K^2
        rho = cell_correlation(space, config)
        if rho is not None:
            # Dense columns, gathered from the cached correlation between sea cells (symmetric: its rows
            # at the stencils are its columns there).
            G = np.einsum("mkp,mk->mp", rho[obs.state_index], obs.weights)  # (m, P), G^T
            HBHt = HBHt + ct[obs.frame] * _stencil_gram(rho, obs.state_index, obs.weights)
        else:
            G = diagnostics.dense(covariance_columns(space, obs.cells, obs.weights, config)).T  # (m, P)
            HBHt = HBHt + ct[obs.frame] * stencil_rows(G.T, obs.state_index, obs.weights)
    S = 0.5 * (HBHt + HBHt.T) + config.obs_error_std**2 * np.eye(m)
    factor = sla.cho_factor(S, lower=True)
    d = obs.value - obs.apply(xb_state)
    z = sla.cho_solve(factor, d)
    S_inv = sla.cho_solve(factor, np.eye(m))
    # The columns of B H^T over the whole state, (P, T, m) cell-major, a block of cells at a time so
    # that a block's columns and ensemble coefficients stay in cache and the state-sized (T P, m)
    # array is never held: each block adds its rows' share of the increment B H^T z, of the Gram
    # matrix (B H^T)^T (B H^T) behind tr(Pa) and, for the variance field, of diag(B H^T S^-1 H B).
    n_frames, n_cells = xb_state.shape
    increment = np.empty((n_cells, n_frames))
    explained = np.empty((n_cells, n_frames)) if compute_variance else None
    gram = np.zeros((m, m))
    vw = we * v
    for start in range(0, n_cells, ANALYSIS_CELL_BLOCK):
        block = slice(start, min(start + ANALYSIS_CELL_BLOCK, n_cells))
        cols = ens.block_columns(vw, obs.state_index, obs.weights, block)  # (c, T, m)
        if G is not None:
            cols += G[:, block].T[:, None, :] * ct
        flat = cols.reshape(-1, m)
        increment[block] = (flat @ z).reshape(-1, n_frames)
        if explained is not None:
            explained[block] = np.einsum("ij,ij->i", flat @ S_inv, flat).reshape(-1, n_frames)
        else:
            # C^T C as a symmetric rank-k update: half the multiplications of C S^-1.
            gram += flat.T @ flat
    xa_state = xb_state + increment.T
    prior_var = we * ens.variance + ws * config.sigma_b**2  # (T, P)
    prior_trace = float(prior_var.sum())
    variance = None
    if explained is not None:
        variance = _frozen(space.to_field(np.maximum(prior_var - explained.T, 0.0)))
        reduction = float(explained.sum())
    else:
        reduction = diagnostics.reduced_trace(S_inv, gram)
    return Analysis(
        mean=_frozen(space.to_field(xa_state)),
        variance=variance,
        prior_trace=prior_trace,
        posterior_trace=prior_trace - reduction,
        dfs=diagnostics.degrees_of_freedom_for_signal(S_inv, config.obs_error_std),
        innovation=_frozen(d),
        residual=_frozen(obs.value - obs.apply(xa_state)),
    )


def _stencil_gram(rho: np.ndarray, state_index: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """``H C H^T`` (m, m) of a correlation between sea cells (P, P), from the samples' stencils."""
    flat = state_index.reshape(-1)
    w = weights.reshape(-1)
    corner = rho[np.ix_(flat, flat)] * (w[:, None] * w[None, :])
    return corner.reshape(state_index.shape[0], 4, state_index.shape[0], 4).sum(axis=(1, 3))
