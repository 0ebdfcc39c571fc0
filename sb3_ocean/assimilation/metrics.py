"""Scores of a survey: background and analysis RMSE against the truth, and the assimilation pipeline.

RMSE is taken over sea cells only (a mask), so NaN on land never reaches a score; a NaN or infinite
value on a sea cell is an error, not something to skip.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from sb3_ocean.assimilation.config import AssimilationConfig
from sb3_ocean.assimilation.oi import Analysis, analysis
from sb3_ocean.ocean.scenario import Scenario


def rmse(field: np.ndarray, truth: np.ndarray, sea: np.ndarray | None = None) -> float:
    """Root-mean-square difference over sea cells (and every frame).

    :param field: estimate, degC, shape (T, ny, nx) or (ny, nx)
    :param truth: truth, degC, the shape of ``field``
    :param sea: sea mask (ny, nx); default: where ``truth`` is finite at every frame
    :return: RMSE, K
    :raises ValueError: shapes differ, the mask has no sea cell, or a sea value is not finite
    """
    field = np.asarray(field, dtype=np.float64)
    truth = np.asarray(truth, dtype=np.float64)
    if field.shape != truth.shape or field.ndim not in (2, 3):
        raise ValueError(f"field and truth must share a (T, ny, nx) or (ny, nx) shape, got {field.shape} "
                         f"and {truth.shape}")
    f3, t3 = (field[None], truth[None]) if field.ndim == 2 else (field, truth)
    if sea is None:
        sea = np.all(np.isfinite(t3), axis=0)
    sea = np.asarray(sea, dtype=bool)
    if sea.shape != t3.shape[1:]:
        raise ValueError(f"sea must have shape {t3.shape[1:]}, got {sea.shape}")
    if not sea.any():
        raise ValueError("sea has no sea cell: RMSE over no cells is undefined")
    diff = f3[:, sea] - t3[:, sea]
    if not np.all(np.isfinite(diff)):
        name = "truth" if not np.all(np.isfinite(t3[:, sea])) else "field"
        raise ValueError(f"{name} has NaN or infinite values over sea cells")
    return float(np.sqrt(np.mean(diff * diff)))


def reduction_percent(background_rmse: float, analysis_rmse: float) -> float:
    """``100 (RMSE_b - RMSE_a) / RMSE_b``: positive when the analysis is closer to the truth."""
    if not background_rmse > 0:
        raise ValueError(f"background_rmse must be > 0 K to express a reduction, got {background_rmse}")
    return 100.0 * (background_rmse - analysis_rmse) / background_rmse


@dataclass(frozen=True)
class AssimilationResult:
    """Scores of one survey assimilated into one scenario.

    :param analysis: the full :class:`~sb3_ocean.assimilation.oi.Analysis`
    :param background: the background on the truth frames, degC, (T, ny, nx)
    :param background_rmse: RMSE of the background against the truth over sea cells and all frames, K
        (the paper's RMSE_raw)
    :param analysis_rmse: the same for the analysis, K
    :param background_rmse_last: background RMSE at the last frame (the next forecast's start), K
    :param analysis_rmse_last: analysis RMSE at the last frame, K
    :param reduction_percent: ``100 (background_rmse - analysis_rmse) / background_rmse``
    :param reduction_percent_last: the same at the last frame
    """

    analysis: Analysis
    background: np.ndarray
    background_rmse: float
    analysis_rmse: float
    background_rmse_last: float
    analysis_rmse_last: float
    reduction_percent: float
    reduction_percent_last: float

    @property
    def trace_ratio(self) -> float:
        """tr(Pa) / tr(B)."""
        return self.analysis.trace_ratio

    @property
    def dfs(self) -> float:
        """Degrees of freedom for signal, tr(HK)."""
        return self.analysis.dfs


def assimilate(
    scenario: Scenario,
    samples: np.ndarray,
    config: AssimilationConfig | None = None,
    compute_variance: bool = False,
    ensemble: np.ndarray | None = None,
) -> AssimilationResult:
    """Assimilate a survey's samples into a scenario's background and score it against the truth.

    The background (``Tb`` forecast frames) is first interpolated linearly in time onto the truth frames
    (:func:`sb3_ocean.ocean.preprocessing.interpolate_frames`), where the samples were taken; so are
    the ensemble members of an ensemble or hybrid B.

    :param scenario: truth, background, grid and sea mask
    :param samples: structured array of :data:`sb3_ocean.ocean.samples.SAMPLE_DTYPE`, shape (m,), m >= 1
    :param config: the error model (default :class:`AssimilationConfig()`)
    :param compute_variance: also compute the posterior variance field (``result.analysis.variance``)
    :param ensemble: members on the forecast frames, degC, (N, Tb, ny, nx), for an ensemble or hybrid
        ``config``; None draws them from the background
        (:func:`~sb3_ocean.assimilation.ensemble.scenario_ensemble`, cached per process)
    :return: the :class:`AssimilationResult`
    """
    # Imported here: preprocessing is the ocean layer's, and the numerics above do not need it.
    from sb3_ocean.ocean.preprocessing import interpolate_frames

    if not isinstance(scenario, Scenario):
        raise ValueError(f"scenario must be a Scenario, got {type(scenario).__name__}")
    xb = interpolate_frames(scenario.background, scenario.background_times_h, scenario.truth_times_h)
    members = analysis_members(scenario, config, ensemble)
    result = analysis(xb, scenario.grid, scenario.truth_times_h, samples, config, sea=scenario.sea,
                      compute_variance=compute_variance, ensemble=members)
    sea = scenario.sea
    b_all = rmse(xb, scenario.truth, sea)
    a_all = rmse(result.mean, scenario.truth, sea)
    b_last = rmse(xb[-1], scenario.truth[-1], sea)
    a_last = rmse(result.mean[-1], scenario.truth[-1], sea)
    xb.setflags(write=False)
    return AssimilationResult(
        analysis=result,
        background=xb,
        background_rmse=b_all,
        analysis_rmse=a_all,
        background_rmse_last=b_last,
        analysis_rmse_last=a_last,
        reduction_percent=reduction_percent(b_all, a_all),
        reduction_percent_last=reduction_percent(b_last, a_last),
    )


def analysis_members(scenario: Scenario, config: AssimilationConfig | None,
                     ensemble: np.ndarray | None = None) -> Any:
    """What an analysis of ``scenario`` uses as its ensemble: None for a static B, else an
    :class:`~sb3_ocean.assimilation.ensemble.EnsembleCovariance` on its truth frames.

    :param scenario: the survey window
    :param config: the error model; static B needs no members (and refuses an ensemble)
    :param ensemble: the user's members on the forecast frames (N, Tb, ny, nx), or None to draw them
        from the background (:func:`~sb3_ocean.assimilation.ensemble.scenario_ensemble`, cached)
    """
    from sb3_ocean.assimilation.covariance import StateSpace
    from sb3_ocean.assimilation.ensemble import EnsembleCovariance, check_members, scenario_ensemble
    from sb3_ocean.ocean.preprocessing import interpolate_frames

    if config is None or not config.uses_ensemble:
        if ensemble is not None:
            raise ValueError(
                "ensemble was given but config.covariance is 'static': use 'ensemble' or 'hybrid'"
            )
        return None
    if ensemble is None:
        return scenario_ensemble(scenario, config)
    members = check_members(ensemble, scenario.background.shape[0], scenario.grid, scenario.sea)
    times = (scenario.background_times_h, scenario.truth_times_h)
    members = np.stack([interpolate_frames(m, *times) for m in members])
    return EnsembleCovariance(StateSpace(scenario.grid, scenario.sea), members, config)
