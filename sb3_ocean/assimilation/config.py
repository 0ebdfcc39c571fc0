"""Configuration of the optimal-interpolation analysis (background and observation error model)."""

from __future__ import annotations

import math
from dataclasses import dataclass

CORRELATIONS: tuple[str, ...] = ("gaussian", "soar")


def _is_number(value: object) -> bool:
    # bool is an int subclass; True as an error scale is a mistake, not 1 K.
    return isinstance(value, (int, float)) and not isinstance(value, bool)


@dataclass(frozen=True)
class AssimilationConfig:
    """Error model of the analysis: a separable space-time background covariance and white obs error.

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
        localization (every covariance column is dense over the sea cells)
    """

    sigma_b: float = 0.22  # K
    length_scale_km: float = 40.0  # km
    correlation: str = "gaussian"
    time_scale_h: float = 72.0  # h
    obs_error_std: float = 0.1  # K
    localization_km: float | None = None  # km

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
        cut = self.localization_km
        if cut is not None and (not _is_number(cut) or not math.isfinite(cut) or cut <= 0):
            raise ValueError(
                f"AssimilationConfig.localization_km must be None or a finite distance > 0 km, got {cut!r}"
            )
