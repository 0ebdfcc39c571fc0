"""Incremental optimal interpolation: the same analysis as :func:`~sb3_ocean.assimilation.oi.analysis`,
grown one survey step at a time, for a reward that says what each new sample adds.

With ``S = H B H^T + R = L L^T`` (Cholesky), the analysis is ``xa = xb + B H^T L^-T e`` with whitened
innovations ``e = L^-1 d``, and the variance it removes is ``tr(B) - tr(Pa) = tr(L^-1 Q L^-T)``,
``Q = H B B H^T``. Appending k samples appends k rows to ``L`` (a block Cholesky step):

- ``L21 = S21 L11^-T``, ``L22 = chol(S22 - L21 L21^T)``, ``e2 = L22^-1 (d2 - L21 e1)``;
- the new rows of ``L^-1`` are ``N = L22^-1 [-L21 L11^-1, I]``, earlier rows do not change, so the
  variance drop of the step is ``tr(N Q N^T)`` and the coefficient update is ``N^T e2``.

Each step costs O(k m^2 + (P + T) m k) plus the covariance columns of the new samples (and
O(T P m) for the mean when a truth is given), never a new factorization of the whole m x m system.
A sample repeating an earlier one (same place and time) has almost all its variance already explained,
so it earns little by construction.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp

from sb3_ocean.assimilation import diagnostics
from sb3_ocean.assimilation.config import AssimilationConfig
from sb3_ocean.assimilation.covariance import StateSpace, covariance_columns, time_correlation
from sb3_ocean.assimilation.metrics import rmse
from sb3_ocean.assimilation.oi import (
    Analysis,
    Observations,
    check_background,
    check_frame_cells,
    prepare_observations,
)
from sb3_ocean.assimilation.threads import single_blas_thread
from sb3_ocean.ocean.grid import Grid
from sb3_ocean.ocean.samples import check_samples
from sb3_ocean.ocean.scenario import Scenario

#: Distinct samples whose covariance columns one batch of candidate sets holds at once (a bound on the
#: memory of :meth:`SequentialAnalysis.candidate_set_variance_drops` and its ensemble counterpart).
SET_BATCH_SAMPLES = 512
#: Bytes of dense spatial columns (P values a sample) that one batch of
#: :meth:`SequentialAnalysis.candidate_set_variance_drops` holds at most: a large grid takes smaller
#: batches (of one set at least).
SET_BATCH_BYTES = 64 * 1024**2


def _solve_lower(L: np.ndarray, b: np.ndarray, trans: bool = False) -> np.ndarray:
    return sla.solve_triangular(L, b, lower=True, trans="T" if trans else "N", check_finite=False)


def candidate_set_batches(
    samples: np.ndarray, max_samples: int | None = None
) -> Iterator[tuple[slice, np.ndarray, np.ndarray]]:
    """Candidate sample sets in batches, each batch with its distinct samples.

    Samples at one place and frame have one covariance column, so a batch of sets that share samples
    (a genetic planner's population of paths) builds each column once.

    :param samples: structured array of :data:`sb3_ocean.ocean.samples.SAMPLE_DTYPE`, shape (B, k),
        B >= 1, k >= 1: row b is one set
    :param max_samples: samples per batch, a batch holding one set at least (None: SET_BATCH_SAMPLES)
    :return: per batch, the rows of ``samples`` it covers, its distinct samples (u,) and each of its
        sets' samples as positions among them, (rows, k)
    """
    samples = np.asarray(samples)
    if samples.ndim != 2 or samples.shape[0] < 1 or samples.shape[1] < 1:
        raise ValueError(
            f"samples must be sample sets of shape (B, k) with B, k >= 1, got shape {samples.shape}"
        )
    n_sets, k = samples.shape
    flat = check_samples(samples.reshape(-1)).reshape(n_sets, k)
    per_batch = max(1, (SET_BATCH_SAMPLES if max_samples is None else max_samples) // k)
    for start in range(0, n_sets, per_batch):
        rows = slice(start, min(start + per_batch, n_sets))
        batch = flat[rows].reshape(-1)
        key = np.stack([batch["frame"].astype(np.float64), batch["x"], batch["y"]], axis=1)
        _, first, inverse = np.unique(key, axis=0, return_index=True, return_inverse=True)
        yield rows, batch[first], inverse.reshape(-1, k)


class SequentialAnalysis:
    """The analysis of a growing set of samples, updated step by step.

    :param grid: the background's grid
    :param times_h: frame times, hours, shape (T,)
    :param xb: background on the sampling frames, degC, shape (T, ny, nx), NaN on land only
    :param config: the error model (default :class:`AssimilationConfig()`)
    :param truth: nature run on the same frames, degC, (T, ny, nx), or None (then ``add`` reports only
        the truth-free variance drop)
    :param sea: sea mask (ny, nx); default: where ``xb`` is finite at every frame
    """

    def __init__(
        self,
        grid: Grid,
        times_h: np.ndarray,
        xb: np.ndarray,
        config: AssimilationConfig | None = None,
        truth: np.ndarray | None = None,
        sea: np.ndarray | None = None,
    ) -> None:
        self.config = AssimilationConfig() if config is None else config
        if not isinstance(self.config, AssimilationConfig):
            raise ValueError(f"config must be an AssimilationConfig, got {type(self.config).__name__}")
        xb, times_h, sea = check_background(xb, grid, times_h, sea)
        self.grid = grid
        self.times_h = times_h
        self._space = StateSpace(grid, sea)
        self._xb = self._space.to_state(xb)  # (T, P)
        self._ct_full = self.config.sigma_b**2 * time_correlation(times_h, self.config)  # (T, T), K^2
        self._truth: np.ndarray | None = None
        self._mean: np.ndarray | None = None
        if truth is not None:
            truth = np.asarray(truth, dtype=np.float64)
            if truth.shape != xb.shape:
                raise ValueError(f"truth must have the background's shape {xb.shape}, got {truth.shape}")
            if not np.all(np.isfinite(truth[:, sea])):
                raise ValueError("truth has NaN or infinite values over sea cells")
            self._truth = self._space.to_state(truth)
            self._mean = self._xb.copy()
            self._rmse = self._state_rmse(self._mean)
        m0 = 0
        self._frame = np.zeros(m0, dtype=np.int64)  # (m,)
        self._G: np.ndarray | sp.csc_matrix = (
            np.zeros((self._space.n_cells, m0)) if self.config.localization_km is None
            else sp.csc_matrix((self._space.n_cells, m0))
        )  # (P, m) spatial covariance columns
        self._L = np.zeros((m0, m0))  # (m, m) Cholesky factor of S
        self._Q = np.zeros((m0, m0))  # (m, m) H B B H^T, K^4
        self._e = np.zeros(m0)  # (m,) whitened innovations
        self._z = np.zeros(m0)  # (m,) S^-1 d, K^-1
        self._d = np.zeros(m0)  # (m,) innovations, K
        self._reduced = 0.0  # tr(B) - tr(Pa), K^2

    @classmethod
    def from_scenario(
        cls, scenario: Scenario, config: AssimilationConfig | None = None, with_truth: bool = True
    ) -> SequentialAnalysis:
        """Start from a scenario: its background interpolated onto the truth frames, its sea mask, and
        (``with_truth``) its truth for the RMSE drop.

        :param scenario: the survey window
        :param config: the error model (default :class:`AssimilationConfig()`)
        :param with_truth: score each step against the truth (the OSSE reward); False for the truth-free
            variance reward only
        """
        from sb3_ocean.ocean.preprocessing import interpolate_frames  # the ocean layer's, as in assimilate

        if not isinstance(scenario, Scenario):
            raise ValueError(f"scenario must be a Scenario, got {type(scenario).__name__}")
        xb = interpolate_frames(scenario.background, scenario.background_times_h, scenario.truth_times_h)
        return cls(scenario.grid, scenario.truth_times_h, xb, config,
                   truth=scenario.truth if with_truth else None, sea=scenario.sea)

    # -- the step ------------------------------------------------------------------------------------

    @single_blas_thread
    def add(self, samples: np.ndarray) -> dict[str, Any]:
        """Assimilate one or more new samples (e.g. the whole fleet's samples of one step).

        :param samples: structured array of :data:`sb3_ocean.ocean.samples.SAMPLE_DTYPE`, shape (k,), k >= 1
        :return: ``variance_drop``: tr(Pa) before minus after, K**2 summed over sea cells x frames (>= 0,
            truth-free); ``variance_drops``: shape (k,), each sample's share, its drop given the samples
            before it in the order passed (they add up to ``variance_drop``); with a truth also
            ``rmse_drop``: analysis RMSE before minus after, K (negative when the samples' noise pulls the
            analysis away from the truth)
        """
        obs = prepare_observations(samples, self.grid, self.times_h, self._space)
        f1, f2, m1, k = self._frame, obs.frame, self._frame.size, obs.n_obs
        G1, G2, S12, S22, Q12, Q22 = self._new_blocks(obs)
        ct1, ct2 = self._ct_full[:, f1], self._ct_full[:, f2]  # (T, m1), (T, k)

        # Block Cholesky step: L = [[L11, 0], [L21, L22]].
        L11 = self._L
        L21 = _solve_lower(L11, S12).T  # (k, m1)
        L22 = sla.cholesky(S22 - L21 @ L21.T, lower=True)
        d2 = obs.value - obs.apply(self._xb)
        e2 = _solve_lower(L22, d2 - L21 @ self._e)

        # New rows of L^-1: N = L22^-1 [-X^T, I] with X = L11^-T L21^T.
        X = _solve_lower(L11, L21.T, trans=True)  # (m1, k)
        E = Q22 - X.T @ Q12 - Q12.T @ X + X.T @ (self._Q @ X)  # [-X^T, I] Q [-X^T, I]^T
        # M = L22^-1 E L22^-T. Its diagonal is each new sample's drop given the earlier ones *in the order
        # passed* (the rows of L^-1 whiten the innovations sequentially), so the entries add up to the trace.
        drops = np.diag(_solve_lower(L22, _solve_lower(L22, E).T)).copy()
        variance_drop = float(drops.sum())
        a = _solve_lower(L22, e2, trans=True)
        dz_old, dz_new = -X @ a, a  # N^T e2, split at the old/new boundary

        # Commit the grown system.
        self._frame = np.concatenate([f1, f2])
        self._G = sp.hstack([G1, G2], format="csc") if sp.issparse(G2) else np.hstack([G1, G2])
        self._L = np.block([[L11, np.zeros((m1, k))], [L21, L22]])
        self._Q = np.block([[self._Q, Q12], [Q12.T, Q22]])
        self._e = np.concatenate([self._e, e2])
        self._d = np.concatenate([self._d, d2])
        self._z = np.concatenate([self._z + dz_old, dz_new])
        self._reduced += variance_drop
        out: dict[str, Any] = {"variance_drop": variance_drop, "variance_drops": drops}
        if self._mean is not None:
            self._mean += diagnostics.increment(G1, ct1, dz_old) + diagnostics.increment(G2, ct2, dz_new)
            new_rmse = self._state_rmse(self._mean)
            out["rmse_drop"] = self._rmse - new_rmse
            self._rmse = new_rmse
        return out

    @single_blas_thread
    def candidate_variance_drops(self, samples: np.ndarray) -> np.ndarray:
        """The variance drop each candidate sample would bring on its own if it were added next.

        Nothing is added: this is the look-ahead of a greedy planner (which of these moves removes most
        posterior variance?). Entry ``j`` equals ``add(samples[j:j+1])["variance_drop"]`` from the current
        state. Cost O(k (P + m**2)) for k candidates.

        :param samples: structured array of :data:`sb3_ocean.ocean.samples.SAMPLE_DTYPE`, shape (k,), k >= 1
        :return: variance drops, K**2 summed over sea cells x frames, shape (k,)
        """
        obs = prepare_observations(samples, self.grid, self.times_h, self._space)
        _, G2, S12, S22, Q12, _ = self._new_blocks(obs, diagonal_only=True)
        ct2 = self._ct_full[:, obs.frame]
        g2_sq = sp.csc_matrix(G2).power(2).sum(axis=0) if sp.issparse(G2) else np.sum(G2 * G2, axis=0)
        q22 = np.sum(ct2 * ct2, axis=0) * np.asarray(g2_sq).ravel()  # diagonal of Q22, (k,)
        L21t = _solve_lower(self._L, S12)  # (m1, k): column j is L21 of candidate j alone
        schur = np.diag(S22) - np.sum(L21t * L21t, axis=0)  # (k,): the 1 x 1 L22**2 of each
        X = _solve_lower(self._L, L21t, trans=True)  # (m1, k)
        E = q22 - 2.0 * np.sum(X * Q12, axis=0) + np.sum(X * (self._Q @ X), axis=0)
        return np.asarray(E / schur)

    @single_blas_thread
    def candidate_set_variance_drops(self, samples: np.ndarray) -> np.ndarray:
        """The variance drop each set of candidate samples would bring on its own if it were added next.

        Nothing is added: entry ``b`` equals ``add(samples[b])["variance_drop"]`` from the current state.
        One call scores many sets (a genetic planner's population of paths): the covariance columns
        of the samples they share, and every block that involves only the samples so far, are built
        once, and the sets' k x k systems are factorised together.

        :param samples: structured array of :data:`sb3_ocean.ocean.samples.SAMPLE_DTYPE`, shape (B, k),
            B >= 1, k >= 1: row b is one set
        :return: variance drops, K**2 summed over sea cells x frames, shape (B,)
        """
        out = np.empty(np.shape(samples)[0] if np.ndim(samples) == 2 else 0)
        per_batch = min(SET_BATCH_SAMPLES, max(1, SET_BATCH_BYTES // (8 * self._space.n_cells)))
        for rows, unique, index in candidate_set_batches(samples, per_batch):
            out[rows] = self._set_drops(unique, index)
        return out

    def _set_drops(self, unique: np.ndarray, index: np.ndarray) -> np.ndarray:
        """Variance drops of sets given as positions ``index`` (B, k) among distinct samples (u,)."""
        obs = prepare_observations(unique, self.grid, self.times_h, self._space)
        _, G2, S12, _, Q12, _ = self._new_blocks(obs, diagonal_only=True)
        h22 = self._ct_full[np.ix_(obs.frame, obs.frame)] * obs.spatial_rows(G2)  # (u, u), K^2
        ct2 = self._ct_full[:, obs.frame]  # (T, u)
        L21t = _solve_lower(self._L, S12)  # (m1, u): L21 of each sample, transposed
        X = _solve_lower(self._L, L21t, trans=True)  # (m1, u)
        QX = self._Q @ X
        # Each set's own k x k blocks, gathered from the distinct samples'.
        k = index.shape[1]
        h = h22[index[:, :, None], index[:, None, :]]
        S22 = 0.5 * (h + h.transpose(0, 2, 1)) + self.config.obs_error_std**2 * np.eye(k)
        if sp.issparse(G2):
            gram22 = np.stack([diagnostics.gram(G2[:, b], G2[:, b]) for b in index])
        else:
            g = np.ascontiguousarray(G2.T)[index]  # (B, k, P)
            gram22 = g @ g.transpose(0, 2, 1)
        c = ct2.T[index]  # (B, k, T)
        Q22 = (c @ c.transpose(0, 2, 1)) * gram22
        L21 = L21t.T[index]  # (B, k, m1)
        schur = S22 - L21 @ L21.transpose(0, 2, 1)
        Xs, QXs, Q12s = X.T[index], QX.T[index], Q12.T[index]  # (B, k, m1)
        cross = Xs @ Q12s.transpose(0, 2, 1)
        E = Q22 - cross - cross.transpose(0, 2, 1) + Xs @ QXs.transpose(0, 2, 1)
        return diagnostics.whitened_trace(np.linalg.cholesky(schur), E)

    @single_blas_thread
    def posterior_variance(self, frame: int, cells: np.ndarray) -> np.ndarray:
        """The analysis error variance at some cells of one frame, given every sample so far.

        Equal to :meth:`analysis`'s variance field there, at O(c m**2) for c cells (a map around a
        vessel, not the whole state).

        :param frame: frame index, 0 <= frame < T
        :param cells: positions in the sea state (``StateSpace.state_index`` of sea cells), shape (c,)
        :return: K**2, shape (c,)
        """
        cells = check_frame_cells(frame, cells, self.times_h.size, self._space.n_cells)
        prior = np.full(cells.size, self.config.sigma_b**2)
        if self.n_obs == 0:
            return prior
        g = self._G[cells]
        g = np.asarray(g.toarray()) if sp.issparse(g) else g  # (c, m)
        w = _solve_lower(self._L, (g * self._ct_full[frame, self._frame][None, :]).T)  # (m, c)
        return np.maximum(prior - np.sum(w * w, axis=0), 0.0)

    # -- the state so far ----------------------------------------------------------------------------

    @property
    def n_obs(self) -> int:
        """m, the samples assimilated so far."""
        return int(self._frame.size)

    @property
    def space(self) -> StateSpace:
        """The analysed sea cells."""
        return self._space

    @property
    def prior_trace(self) -> float:
        """tr(B) over sea cells x frames, K**2."""
        return float(self.config.sigma_b**2 * self._xb.size)

    @property
    def posterior_trace(self) -> float:
        """tr(Pa) after the samples so far, K**2."""
        return self.prior_trace - self._reduced

    @property
    def trace_ratio(self) -> float:
        """tr(Pa) / tr(B)."""
        return self.posterior_trace / self.prior_trace

    @property
    def mean(self) -> np.ndarray:
        """The analysis so far, degC, shape (T, ny, nx), NaN on land (the background before any sample)."""
        state = self._mean if self._mean is not None else self._mean_from_coefficients()
        return self._space.to_field(state)

    @property
    def analysis_rmse(self) -> float:
        """RMSE of the analysis so far against the truth, K; needs a truth."""
        if self._mean is None:
            raise ValueError("truth was not given: SequentialAnalysis(..., truth=...) is needed for RMSE")
        return float(self._rmse)

    @single_blas_thread
    def analysis(self, compute_variance: bool = True) -> Analysis:
        """A snapshot equal to the batch :func:`~sb3_ocean.assimilation.oi.analysis` of all samples added.

        :param compute_variance: also compute the posterior variance field
        """
        if self.n_obs == 0:
            raise ValueError("no samples added yet: call add(samples) first")
        S_inv = sla.cho_solve((self._L, True), np.eye(self.n_obs))
        ct = self._ct_full[:, self._frame]
        state = self._mean if self._mean is not None else self._mean_from_coefficients()
        variance = None
        if compute_variance:
            var_state = diagnostics.posterior_variance(self._G, ct, S_inv, self.config.sigma_b)
            variance = self._space.to_field(var_state)
            variance.setflags(write=False)
        mean = self._space.to_field(state)
        mean.setflags(write=False)
        # H xa = H xb + H B H^T z = y - R z, so the residual needs no observation operator.
        residual = self.config.obs_error_std**2 * self._z
        return Analysis(
            mean=mean,
            variance=variance,
            prior_trace=self.prior_trace,
            posterior_trace=self.posterior_trace,
            dfs=diagnostics.degrees_of_freedom_for_signal(S_inv, self.config.obs_error_std),
            innovation=self._d.copy(),
            residual=residual,
        )

    # -- helpers -------------------------------------------------------------------------------------

    def _new_blocks(self, obs: Observations, diagonal_only: bool = False) -> tuple[
        np.ndarray | sp.csc_matrix, np.ndarray | sp.csc_matrix, np.ndarray, np.ndarray, np.ndarray, np.ndarray
    ]:
        """Covariance columns and the blocks of S = H B H^T + R and Q = H B B H^T that new samples touch.

        :param obs: the new samples
        :param diagonal_only: skip the (k, k) block ``Q22`` (returned empty), for independent candidates
        :return: ``G1`` (P, m1) and ``G2`` (P, k) spatial columns, ``S12`` (m1, k), ``S22`` (k, k) K**2,
            ``Q12`` (m1, k), ``Q22`` (k, k) K**4
        """
        f1, f2, k = self._frame, obs.frame, obs.n_obs
        G1 = self._G
        G2 = covariance_columns(self._space, obs.cells, obs.weights, self.config)
        ct1, ct2 = self._ct_full[:, f1], self._ct_full[:, f2]
        h22 = self._ct_full[np.ix_(f2, f2)] * obs.spatial_rows(G2)
        S22 = 0.5 * (h22 + h22.T) + self.config.obs_error_std**2 * np.eye(k)
        S12 = (self._ct_full[np.ix_(f2, f1)] * obs.spatial_rows(G1)).T
        Q22 = np.zeros((0, 0)) if diagonal_only else (ct2.T @ ct2) * diagnostics.gram(G2, G2)
        Q12 = (ct1.T @ ct2) * diagnostics.gram(G1, G2)
        return G1, G2, S12, S22, Q12, Q22

    def _mean_from_coefficients(self) -> np.ndarray:
        return self._xb + diagnostics.increment(self._G, self._ct_full[:, self._frame], self._z)

    def _state_rmse(self, state: np.ndarray) -> float:
        assert self._truth is not None
        return rmse(state[:, None, :], self._truth[:, None, :], np.ones((1, state.shape[1]), dtype=bool))

