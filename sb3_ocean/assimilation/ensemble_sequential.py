"""The incremental analysis under an ensemble or hybrid B, step by step, and the dispatch between it
and the static B's :class:`~sb3_ocean.assimilation.sequential.SequentialAnalysis`
(:func:`sequential_analysis`), for the rewards, the information features and the greedy and genetic
planners. The ensemble part of B is :mod:`sb3_ocean.assimilation.ensemble`'s.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from sb3_ocean.assimilation.config import AssimilationConfig
from sb3_ocean.assimilation.covariance import StateSpace
from sb3_ocean.assimilation.ensemble import EnsembleCovariance, scenario_ensemble
from sb3_ocean.assimilation.threads import single_blas_thread

__all__ = ["LATTICE_CELL_BLOCK", "EnsembleSequentialAnalysis", "sequential_analysis"]

#: Lattice cells whose columns :meth:`EnsembleSequentialAnalysis.candidate_set_variance_drops` builds at
#: once (with their ensemble coefficients, 8 N bytes per cell and sample).
LATTICE_CELL_BLOCK = 32


class EnsembleSequentialAnalysis:
    """The analysis of a growing set of samples under an ensemble or hybrid B, step by step.

    The incremental counterpart of :class:`~sb3_ocean.assimilation.sequential.SequentialAnalysis` (which
    is exact for the separable static B) for the rewards and greedy planners. The innovation system
    ``S = H B H^T + R`` is exact; the error variance, whose drop rewards a sample, is summed over a
    *verification lattice* of every ``config.lattice_stride``-th cell along each axis and frame and
    scaled to the whole state (``lattice_stride=1``: exact, equal to the batch analysis), because the
    columns of an ensemble B cannot be factored as the static ones are. The RMSE against a truth is
    taken over the same lattice.

    :param scenario: the survey window (its background interpolated onto the truth frames)
    :param config: an ensemble or hybrid error model
    :param ensemble: the :class:`EnsembleCovariance` to use; None draws it (:func:`scenario_ensemble`)
    :param with_truth: also report each step's RMSE drop against the truth (the OSSE reward)
    """

    def __init__(
        self,
        scenario: Any,
        config: AssimilationConfig,
        ensemble: EnsembleCovariance | None = None,
        with_truth: bool = False,
    ) -> None:
        from sb3_ocean.assimilation.covariance import time_correlation
        from sb3_ocean.ocean.preprocessing import interpolate_frames

        if not config.uses_ensemble:
            raise ValueError("EnsembleSequentialAnalysis needs config.covariance 'ensemble' or 'hybrid'")
        self.config = config
        self.grid = scenario.grid
        self.times_h = np.asarray(scenario.truth_times_h, dtype=np.float64)
        self.ens = scenario_ensemble(scenario, config) if ensemble is None else ensemble
        space = self.ens.space
        self._space = space
        self._ws, self._we = config.static_share, config.ensemble_weight
        self._ct = self._ws * config.sigma_b**2 * time_correlation(self.times_h, config)  # (T, T), K^2
        t, p = self.ens.x.shape[:2]
        self._frames, self._cells, self._rho_lat, self._x_lat = self.ens.lattice(config.lattice_stride)
        self._scale = (t * p) / (self._frames.size * self._cells.size)
        self._static_lattice: np.ndarray | None = None  # the lattice's static correlation, when first needed
        prior = self._we * self.ens.variance[np.ix_(self._frames, self._cells)] + self._ws * config.sigma_b**2
        self.prior_trace = float(prior.sum() * self._scale)
        self._reduced = 0.0
        xb = interpolate_frames(scenario.background, scenario.background_times_h, scenario.truth_times_h)
        self._xb = space.to_state(xb)  # (T, P)
        self._xb_lat = self._xb[np.ix_(self._frames, self._cells)].reshape(-1)
        self._truth_lat = None
        if with_truth:
            self._truth_lat = space.to_state(scenario.truth)[np.ix_(self._frames, self._cells)].reshape(-1)
            self._rmse = float(np.sqrt(np.mean((self._xb_lat - self._truth_lat) ** 2)))
        m0 = 0
        n_lat = self._frames.size * self._cells.size
        self._frame = np.zeros(m0, dtype=np.int64)
        self._sidx = np.zeros((m0, 4), dtype=np.int64)
        self._stencil = np.zeros((m0, 4), dtype=np.int64)  # the same stencils as flat grid cells
        self._w = np.zeros((m0, 4))
        self._v = np.zeros((m0, 4, self.ens.n_members))
        self._C = np.zeros((n_lat, m0))  # lattice columns of B H^T, K^2
        self._S = np.zeros((m0, m0))
        self._d = np.zeros(m0)

    def __deepcopy__(self, memo: dict[int, Any]) -> EnsembleSequentialAnalysis:
        # Every array is replaced, never written in place, by add(): a copy may share them, and the
        # ensemble (17 MB) is read-only.
        new = object.__new__(EnsembleSequentialAnalysis)
        new.__dict__.update(self.__dict__)
        return new

    @property
    def n_obs(self) -> int:
        """m, the samples assimilated so far."""
        return int(self._frame.size)

    @property
    def space(self) -> StateSpace:
        """The analysed sea cells."""
        return self._space

    @property
    def posterior_trace(self) -> float:
        """tr(Pa) after the samples so far (lattice estimate), K**2."""
        return self.prior_trace - self._reduced

    @property
    def trace_ratio(self) -> float:
        """tr(Pa) / tr(B)."""
        return self.posterior_trace / self.prior_trace

    @property
    def analysis_rmse(self) -> float:
        """RMSE of the analysis so far against the truth over the lattice, K; needs ``with_truth``."""
        if self._truth_lat is None:
            raise ValueError(
                "with_truth=False: EnsembleSequentialAnalysis(..., with_truth=True) is needed for RMSE"
            )
        return self._rmse

    def _blocks(self, obs: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``S12`` (m1, k), ``S22`` (k, k) incl. R, lattice columns (n_lat, k), stencil values."""
        from sb3_ocean.assimilation import diagnostics
        from sb3_ocean.assimilation.covariance import covariance_columns
        from sb3_ocean.assimilation.oi import stencil_rows

        ens, we, ws = self.ens, self._we, self._ws
        v2 = ens.stencil_values(obs.frame, obs.state_index)
        s2, w2 = obs.state_index, obs.weights
        S22 = we * ens.hbh(v2, s2, w2, v2, s2, w2)
        S12 = we * ens.hbh(self._v, self._sidx, self._w, v2, s2, w2)
        a = ens.coefficients(v2, s2, w2, rho=self._rho_lat)
        cols = we * ens.columns(a, self._x_lat)  # (F, P', k)
        if ws > 0:
            G2 = diagnostics.dense(
                covariance_columns(self._space, obs.cells, obs.weights, self.config)
            )  # (P, k)
            S22 = S22 + self._ct[np.ix_(obs.frame, obs.frame)] * obs.spatial_rows(G2)
            if self.n_obs:
                S12 = S12 + self._ct[np.ix_(self._frame, obs.frame)] * stencil_rows(G2, self._sidx, self._w)
            cols = cols + self._ct[self._frames][:, obs.frame][:, None, :] * G2[self._cells][None]
        S22 = 0.5 * (S22 + S22.T) + self.config.obs_error_std**2 * np.eye(obs.n_obs)
        return S12, S22, cols.reshape(-1, obs.n_obs), v2

    def _posterior_columns(self, S12: np.ndarray, cols: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``Pa_before H2^T`` on the lattice (n_lat, k) and ``S11^-1 S12`` (m1, k)."""
        import scipy.linalg as sla

        if self.n_obs == 0:
            return cols, np.zeros((0, cols.shape[1]))
        x = sla.cho_solve(sla.cho_factor(self._S, lower=True), S12)
        return cols - self._C @ x, x

    @single_blas_thread
    def candidate_variance_drops(self, samples: np.ndarray) -> np.ndarray:
        """The variance drop each candidate sample would bring on its own if added next, K**2, (k,)."""
        from sb3_ocean.assimilation.oi import prepare_observations

        obs = prepare_observations(samples, self.grid, self.times_h, self._space)
        S12, S22, cols, _ = self._blocks(obs)
        pa_h, x = self._posterior_columns(S12, cols)
        e = np.diag(S22) - np.sum(S12 * x, axis=0)
        return self._scale * np.sum(pa_h * pa_h, axis=0) / e

    @single_blas_thread
    def candidate_set_variance_drops(self, samples: np.ndarray) -> np.ndarray:
        """The variance drop each set of candidate samples would bring on its own if added next, K**2,
        (B,): entry ``b`` equals ``add(samples[b])["variance_drop"]`` from the current state (on the
        verification lattice), as :meth:`SequentialAnalysis.candidate_set_variance_drops
        <sb3_ocean.assimilation.sequential.SequentialAnalysis.candidate_set_variance_drops>`; nothing
        is added.

        :param samples: structured array of :data:`sb3_ocean.ocean.samples.SAMPLE_DTYPE`, shape (B, k),
            B >= 1, k >= 1: row b is one set
        """
        from sb3_ocean.assimilation.sequential import candidate_set_batches

        out = np.empty(np.shape(samples)[0] if np.ndim(samples) == 2 else 0)
        for rows, unique, index in candidate_set_batches(samples):
            out[rows] = self._set_drops(unique, index)
        return out

    def _set_drops(self, unique: np.ndarray, index: np.ndarray) -> np.ndarray:
        """Variance drops of sets given as positions ``index`` (B, k) among distinct samples (u,)."""
        import scipy.linalg as sla

        from sb3_ocean.assimilation import diagnostics
        from sb3_ocean.assimilation.covariance import cell_correlation, covariance_columns
        from sb3_ocean.assimilation.diagnostics import whitened_trace
        from sb3_ocean.assimilation.oi import prepare_observations, stencil_rows

        ens, we, ws = self.ens, self._we, self._ws
        obs = prepare_observations(unique, self.grid, self.times_h, self._space)
        n_sets, k = index.shape
        pairs = (index[:, :, None], index[:, None, :])
        v = ens.stencil_values(obs.frame, obs.state_index)  # (u, 4, N)
        # H B_e H^T within each set, from its own stencils side by side, (B, 4k).
        cells = obs.state_index[index].reshape(n_sets, 4 * k)
        weights = obs.weights[index].reshape(n_sets, 4 * k)
        ww = weights[:, :, None] * weights[:, None, :]
        vs = v[index].reshape(n_sets, 4 * k, -1)
        corner = (vs @ vs.transpose(0, 2, 1)) * ens.rho[cells[:, :, None], cells[:, None, :]]
        corner *= ww
        h = we * corner.reshape(n_sets, k, 4, k, 4).sum(axis=(2, 4))  # (B, k, k), K^2
        S12 = we * ens.hbh(self._v, self._sidx, self._w, v, obs.state_index, obs.weights)  # (m1, u)
        g_lat = None
        if ws > 0:
            rho = cell_correlation(self._space, self.config)
            if rho is not None:
                # Gathered from the cached correlation between sea cells: at the lattice for the
                # columns, between each set's own corners for H B_s H^T.
                hg = rho[cells[:, :, None], cells[:, None, :]] * ww
                hg = hg.reshape(n_sets, k, 4, k, 4).sum(axis=(2, 4))  # (B, k, k)
                if self.n_obs:
                    base = rho[np.ix_(self._sidx.reshape(-1), obs.state_index.reshape(-1))].reshape(
                        self.n_obs, 4, obs.n_obs, 4)
                    S12 = S12 + self._ct[np.ix_(self._frame, obs.frame)] * np.einsum(
                        "iajb,ia,jb->ij", base, self._w, obs.weights)
                g_lat = np.einsum(
                    "jcp,jc->pj", self._lattice_correlation(rho)[obs.state_index], obs.weights
                )  # (P', u)
            else:  # sparse or too many cells: the columns at the lattice and stencil cells only
                rows = np.unique(np.concatenate([self._cells, obs.state_index.ravel(), self._sidx.ravel()]))
                G = diagnostics.dense(
                    covariance_columns(self._space.subspace(rows), obs.cells, obs.weights, self.config)
                )  # (r, u)
                hg = stencil_rows(G, np.searchsorted(rows, obs.state_index), obs.weights)[pairs]
                if self.n_obs:
                    S12 = S12 + self._ct[np.ix_(self._frame, obs.frame)] * stencil_rows(
                        G, np.searchsorted(rows, self._sidx), self._w
                    )
                g_lat = G[np.searchsorted(rows, self._cells)]  # (P', u)
            h += self._ct[np.ix_(obs.frame, obs.frame)][pairs] * hg
        S22 = 0.5 * (h + h.transpose(0, 2, 1)) + self.config.obs_error_std**2 * np.eye(k)
        x = np.zeros((0, obs.n_obs))
        E = S22
        if self.n_obs:
            x = sla.cho_solve(sla.cho_factor(self._S, lower=True), S12)  # (m1, u)
            E = S22 - S12.T[index] @ x.T[index].transpose(0, 2, 1)
        gram = self._lattice_gram(v, obs, g_lat, x, index)
        return self._scale * whitened_trace(np.linalg.cholesky(0.5 * (E + E.transpose(0, 2, 1))), gram)

    def _lattice_correlation(self, rho: np.ndarray) -> np.ndarray:
        """The static correlation between every sea cell and the lattice cells, (P, P'), kept.

        :param rho: the correlation between sea cells, (P, P)
        """
        if self._static_lattice is None:
            self._static_lattice = np.ascontiguousarray(rho[:, self._cells])
            self._static_lattice.setflags(write=False)
        return self._static_lattice

    def _lattice_gram(
        self, v: np.ndarray, obs: Any, g_lat: np.ndarray | None, x: np.ndarray, index: np.ndarray
    ) -> np.ndarray:
        """Each set's ``(Pa H^T)^T (Pa H^T)`` on the lattice, (B, k, k), K^4, with ``Pa`` the posterior of
        the samples so far: ``B H^T`` of the distinct samples less ``C S11^-1 S12`` (``x``), gathered per
        set. Built a block of lattice cells at a time, so that the columns (and the ensemble
        coefficients behind them) of one block only are held.

        :param v: the distinct samples' stencil values (u, 4, N)
        :param obs: their observations
        :param g_lat: their static spatial columns at the lattice cells (P', u), None without a static part
        :param x: ``S11^-1 S12`` (m1, u)
        :param index: each set's samples as positions among the distinct ones, (B, k)
        """
        ens, n_frames, n_cells = self.ens, self._frames.size, self._cells.size
        n_sets, k = index.shape
        ct = self._ct[self._frames][:, obs.frame]  # (F, u), K^2
        # The lattice rows of the columns so far, cell-major as the blocks are.
        C = self._C.reshape(n_frames, n_cells, x.shape[0]).transpose(1, 0, 2)
        gram = np.zeros((n_sets, k, k))
        v = v if self._we == 1.0 else self._we * v
        for start in range(0, n_cells, LATTICE_CELL_BLOCK):
            block = slice(start, min(start + LATTICE_CELL_BLOCK, n_cells))
            a = ens.coefficients(v, obs.state_index, obs.weights, rho=self._rho_lat[block])  # (c, u, N)
            cols = np.matmul(self._x_lat[block], np.moveaxis(a, 1, 2))  # (c, F, u)
            if g_lat is not None:
                cols += g_lat[block][:, None, :] * ct
            rows = cols.reshape(-1, obs.n_obs)
            if x.shape[0]:
                rows -= C[block].reshape(-1, x.shape[0]) @ x
            g = np.ascontiguousarray(rows.T)[index]  # (B, k, c F): each set's columns
            gram += g @ g.transpose(0, 2, 1)
        return gram

    @single_blas_thread
    def posterior_variance(self, frame: int, cells: np.ndarray) -> np.ndarray:
        """The analysis error variance at some cells of one frame, given every sample so far: exact
        (not on the lattice), equal to the batch analysis's variance field there, at O(c m (m + N)) for
        c cells, as :meth:`SequentialAnalysis.posterior_variance
        <sb3_ocean.assimilation.sequential.SequentialAnalysis.posterior_variance>`.

        :param frame: frame index, 0 <= frame < T
        :param cells: positions in the sea state, shape (c,)
        :return: K**2, shape (c,)
        """
        import scipy.linalg as sla

        from sb3_ocean.assimilation import diagnostics
        from sb3_ocean.assimilation.covariance import covariance_columns
        from sb3_ocean.assimilation.oi import check_frame_cells

        ens, we, ws = self.ens, self._we, self._ws
        cells = check_frame_cells(frame, cells, self.times_h.size, self._space.n_cells)
        x = ens.x[frame, cells]  # (c, N)
        prior = we * np.einsum("cn,cn->c", x, x) + ws * self.config.sigma_b**2
        if self.n_obs == 0 or cells.size == 0:
            return prior
        # Rows of B_e H^T: sum_c' w_jc' rho[x, s_jc'] (x_x . v_jc'), one (c, 4m) product.
        corner = (x @ self._v.reshape(-1, ens.n_members).T) * ens.rho[np.ix_(cells, self._sidx.reshape(-1))]
        b = we * (corner.reshape(cells.size, -1, 4) * self._w[None]).sum(axis=2)  # (c, m), K^2
        if ws > 0:
            # Rows of the static G at these cells only: positions ascend with grid cells, as the
            # subspace's rows do.
            unique, inverse = np.unique(cells, return_inverse=True)
            sub = self._space.subspace(unique)
            g = diagnostics.dense(covariance_columns(sub, self._stencil, self._w, self.config))
            b = b + self._ct[frame, self._frame][None, :] * g[inverse]
        w = sla.solve_triangular(sla.cholesky(self._S, lower=True), b.T, lower=True, check_finite=False)
        return np.maximum(prior - np.sum(w * w, axis=0), 0.0)

    @single_blas_thread
    def add(self, samples: np.ndarray) -> dict[str, Any]:
        """Assimilate new samples; returns ``variance_drop``, ``variance_drops`` (each sample's share in
        the order passed) and, with a truth, ``rmse_drop`` (K), as
        :meth:`SequentialAnalysis.add <sb3_ocean.assimilation.sequential.SequentialAnalysis.add>` does."""
        import scipy.linalg as sla

        from sb3_ocean.assimilation.oi import prepare_observations

        obs = prepare_observations(samples, self.grid, self.times_h, self._space)
        S12, S22, cols, v2 = self._blocks(obs)
        pa_h, x = self._posterior_columns(S12, cols)
        E = S22 - S12.T @ x
        L = sla.cholesky(0.5 * (E + E.T), lower=True)
        # (k, n_lat): sequential shares by row; L^-1 (k, k) first, as one triangular solve per lattice
        # cell costs more than the product.
        white = sla.solve_triangular(L, np.eye(L.shape[0]), lower=True) @ pa_h.T
        drops = self._scale * np.sum(white * white, axis=1)
        self._reduced += float(drops.sum())
        m1 = self.n_obs
        self._frame = np.concatenate([self._frame, obs.frame])
        self._sidx = np.concatenate([self._sidx, obs.state_index])
        self._stencil = np.concatenate([self._stencil, obs.cells])
        self._w = np.concatenate([self._w, obs.weights])
        self._v = np.concatenate([self._v, v2])
        self._C = np.hstack([self._C, cols])
        self._S = np.block([[self._S, S12], [S12.T, S22]]) if m1 else S22
        self._d = np.concatenate([self._d, obs.value - obs.apply(self._xb)])
        out: dict[str, Any] = {"variance_drop": float(drops.sum()), "variance_drops": drops}
        if self._truth_lat is not None:
            z = sla.cho_solve(sla.cho_factor(self._S, lower=True), self._d)
            rmse = float(np.sqrt(np.mean((self._xb_lat + self._C @ z - self._truth_lat) ** 2)))
            out["rmse_drop"] = self._rmse - rmse
            self._rmse = rmse
        return out


def sequential_analysis(
    scenario: Any, config: AssimilationConfig | None = None, with_truth: bool = False
) -> Any:
    """The incremental analysis of a scenario for ``config``'s B: exact for static B
    (:class:`~sb3_ocean.assimilation.sequential.SequentialAnalysis`), on the verification lattice for an
    ensemble or hybrid one (:class:`EnsembleSequentialAnalysis`). Both offer ``add``,
    ``candidate_variance_drops``, ``candidate_set_variance_drops``, ``posterior_variance``,
    ``prior_trace``, ``posterior_trace`` and (with a truth) ``analysis_rmse``.

    :param scenario: the survey window
    :param config: the error model (default :class:`AssimilationConfig()`)
    :param with_truth: score each step against the truth
    """
    from sb3_ocean.assimilation.sequential import SequentialAnalysis

    config = AssimilationConfig() if config is None else config
    if config.uses_ensemble:
        return EnsembleSequentialAnalysis(scenario, config, with_truth=with_truth)
    return SequentialAnalysis.from_scenario(scenario, config, with_truth=with_truth)
