"""Configuration of the optimal-interpolation analysis (background and observation error model)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

CORRELATIONS: tuple[str, ...] = ("gaussian", "soar")
#: Background covariance models: the separable ``static`` one, a localized ``ensemble`` sample
#: covariance, or a ``hybrid`` weighted sum of both.
COVARIANCES: tuple[str, ...] = ("static", "ensemble", "hybrid")


def _is_number(value: object) -> bool:
    # bool is an int subclass; True as an error scale is a mistake, not 1 K.
    return isinstance(value, (int, float)) and not isinstance(value, bool)


@dataclass(frozen=True)
class AssimilationConfig:
    """Error model of the analysis: the background covariance B and white observation error R.

    ``covariance="static"`` (the default) is the separable covariance below. ``"ensemble"`` is
    ``B_e = (X X^T / (N - 1)) o rho``: the sample covariance of N members (anomalies X about their mean,
    over every sea cell and frame) Schur-multiplied by a Gaspari-Cohn taper ``rho`` in space reaching
    zero at ``ensemble_localization_km``. ``"hybrid"`` is ``static_weight B_s + ensemble_weight B_e``.
    Members are a user's ensemble forecast, or drawn from the *background* (never the truth) by
    :func:`~sb3_ocean.assimilation.ensemble.displacement_members` with the ``member_*`` statistics.

    ``B[(t, p), (s, q)] = sigma_b**2 * rho(d_pq / L) * exp(-|t_t - t_s| / tau) * taper(d_pq)``, with
    ``d_pq`` the chord distance between cell centres (km), ``rho`` the spatial correlation and ``taper``
    the Gaspari-Cohn function reaching zero at ``localization_km`` (1 without localization).
    ``R = obs_error_std**2 * I``.

    :param sigma_b: background error standard deviation, K (0.22 K gives the paper's background RMSE)
    :param length_scale_km: spatial correlation length ``L``, km (gaussian: ``exp(-d**2 / (2 L**2))``;
        soar: ``(1 + d / L) exp(-d / L)``)
    :param correlation: spatial correlation family, one of :data:`CORRELATIONS`
    :param time_scale_h: e-folding time ``tau`` of the background error, hours; ``math.inf`` makes the
        error constant over the window
    :param obs_error_std: observation error standard deviation ``sigma_o``, K (sensor plus
        representativeness error of a point against a cell)
    :param localization_km: distance at which the Gaspari-Cohn taper reaches zero, km, or None for no
        localization (every covariance column is dense over the sea cells); applies to the static part
    :param covariance: one of :data:`COVARIANCES`
    :param static_weight: weight of the static part in ``hybrid``, >= 0
    :param ensemble_weight: weight of the ensemble part in ``ensemble`` and ``hybrid``, > 0
    :param ensemble_localization_km: Gaspari-Cohn cut-off of the ensemble part, km, > 0
    :param n_members: members drawn from the background when no ensemble is given, >= 2
    :param member_displacement_km: rms displacement per component of the drawn members, km, > 0
    :param member_displacement_length_km: correlation length of their displacement, km, > 0
    :param member_displacement_time_scale_h: e-folding time of their displacement, h, > 0
    :param lattice_stride: the incremental analysis (rewards, greedy planners) sums the variance of
        an ensemble or hybrid B over every ``lattice_stride``-th cell along each axis and every
        ``lattice_stride``-th frame, scaled to the whole state; 1 is exact
    """

    sigma_b: float = 0.22  # K
    length_scale_km: float = 40.0  # km
    correlation: str = "gaussian"
    time_scale_h: float = 72.0  # h
    obs_error_std: float = 0.1  # K
    localization_km: float | None = None  # km
    covariance: str = "static"
    static_weight: float = 1.0
    ensemble_weight: float = 1.0
    ensemble_localization_km: float = 500.0  # km
    n_members: int = 40
    member_displacement_km: float = 10.0  # km
    member_displacement_length_km: float = 200.0  # km
    member_displacement_time_scale_h: float = 120.0  # h
    lattice_stride: int = 2

    @property
    def uses_ensemble(self) -> bool:
        """Whether B has an ensemble part (and so needs members)."""
        return self.covariance != "static"

    @property
    def static_share(self) -> float:
        """The weight of the static part in B (1 for ``static``, 0 for ``ensemble``)."""
        return {"static": 1.0, "ensemble": 0.0}.get(self.covariance, self.static_weight)

    def __post_init__(self) -> None:
        for name in ("sigma_b", "length_scale_km", "obs_error_std"):
            value = getattr(self, name)
            if not _is_number(value) or not math.isfinite(value) or value <= 0:
                raise ValueError(f"AssimilationConfig.{name} must be a finite number > 0, got {value!r}")
        tau = self.time_scale_h
        if not _is_number(tau) or math.isnan(tau) or tau <= 0:
            raise ValueError(f"AssimilationConfig.time_scale_h must be > 0 hours (inf allowed), got {tau!r}")
        if self.correlation not in CORRELATIONS:
            raise ValueError(
                f"AssimilationConfig.correlation must be one of {list(CORRELATIONS)}, "
                f"got {self.correlation!r}"
            )
        if self.covariance not in COVARIANCES:
            raise ValueError(
                f"AssimilationConfig.covariance must be one of {list(COVARIANCES)}, got {self.covariance!r}"
            )
        for name in ("ensemble_weight", "ensemble_localization_km", "member_displacement_km",
                     "member_displacement_length_km", "member_displacement_time_scale_h"):
            value = getattr(self, name)
            if not _is_number(value) or not math.isfinite(value) or value <= 0:
                raise ValueError(f"AssimilationConfig.{name} must be a finite number > 0, got {value!r}")
        w = self.static_weight
        if not _is_number(w) or not math.isfinite(w) or w < 0:
            raise ValueError(f"AssimilationConfig.static_weight must be a finite number >= 0, got {w!r}")
        for name, low in (("n_members", 2), ("lattice_stride", 1)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < low:
                raise ValueError(f"AssimilationConfig.{name} must be an integer >= {low}, got {value!r}")
        cut = self.localization_km
        if cut is not None and (not _is_number(cut) or not math.isfinite(cut) or cut <= 0):
            raise ValueError(
                f"AssimilationConfig.localization_km must be None or a finite distance > 0 km, got {cut!r}"
            )


def twin_assimilation_config(generator: Any = None, season: str = "winter",
                             obs_error_std: float = 0.1) -> AssimilationConfig:
    """The analysis error model that matches a generated twin: what a well-tuned system would use.

    The homogeneous twin gets the static B of its error field. A flow twin gets a hybrid B: members
    drawn from the background with the twin's displacement statistics (the ensemble part) plus the
    static covariance of its amplitude error; with no amplitude error, the ensemble part alone.

    :param generator: a :class:`~sb3_ocean.ocean.generator.GeneratorConfig`, or None for its defaults
    :param season: the season (the twins are calibrated per season)
    :param obs_error_std: R's standard deviation, K, > 0
    """
    from sb3_ocean.ocean.generator import GeneratorConfig  # the ocean layer's, below this one

    generator = GeneratorConfig() if generator is None else generator
    if not isinstance(generator, GeneratorConfig):
        raise ValueError(f"generator must be a GeneratorConfig or None, got {type(generator).__name__}")
    model = generator.error_model(season)
    static: dict[str, Any] = {"sigma_b": model.amplitude_std, "length_scale_km": model.amplitude_length_km,
              "time_scale_h": model.amplitude_time_scale_h, "obs_error_std": obs_error_std}
    if model.kind == "homogeneous" or model.displacement_km == 0:
        if model.amplitude_std == 0:
            raise ValueError(
                "the twin has no background error (amplitude 0, no displacement): nothing to analyse"
            )
        return AssimilationConfig(**static)
    members: dict[str, Any] = {"member_displacement_km": model.displacement_km,
               "member_displacement_length_km": model.displacement_length_km,
               "member_displacement_time_scale_h": model.displacement_time_scale_h}
    if model.amplitude_std == 0:
        return AssimilationConfig(covariance="ensemble", obs_error_std=obs_error_std, **members)
    return AssimilationConfig(covariance="hybrid", **static, **members)
