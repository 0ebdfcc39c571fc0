"""Section 3.1 of the paper: from the forecast a vessel plans on to the fields its reward reads.

The forecast is issued twelve-hourly (11 frames over 5 days) but the vessels sample six-hourly (21
frames), so the forecast is first interpolated linearly in time to the sampling frames, keeping the
issued frames exactly. The change of the forecast over each six-hour interval (the "time gradient", 20
frames) is then RankGauss-transformed over the whole scenario; the result is the observation efficiency
``eta`` of eq. (10), and the eight intervals of eq. (10) are the sampling-quality classes T1..T8.

Everything here is a pure array function (numpy/scipy); :func:`preprocess` bundles the fields of one
:class:`~sb3_ocean.ocean.scenario.Scenario` into a read-only :class:`Preprocessed`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.special import ndtri
from scipy.stats import rankdata

from sb3_ocean.ocean.scenario import Scenario

#: Upper bounds of eq. (10)'s intervals read top to bottom: class k holds
#: ``QUALITY_EDGES[k] < eta <= QUALITY_EDGES[k - 1]`` (class 0 is ``eta > 3``, class 7 is ``eta <= -3``).
QUALITY_EDGES: tuple[float, ...] = (3.0, 2.0, 1.0, 0.0, -1.0, -2.0, -3.0)
#: Number of quality classes (T1..T8 of the paper).
N_QUALITY_CLASSES = len(QUALITY_EDGES) + 1
#: Class given to cells without a value (land, NaN ``eta``): outside 0..7 on purpose, so that it is never
#: mistaken for a real class. Index one-hot tables with sea cells only.
NO_QUALITY = -1

# Where a requested time is this close to an issued one (hours) the issued frame is returned as is.
_TIME_MATCH_H = 1e-9


def interpolate_frames(frames: np.ndarray, times_h: np.ndarray, new_times_h: np.ndarray) -> np.ndarray:
    """Linear interpolation in time between frames, returning original frames where times coincide.

    NaN (land) stays NaN: a cell that is NaN in either neighbouring frame is NaN in between.

    :param frames: fields at ``times_h``, any unit, shape (Tb, ny, nx)
    :param times_h: times of ``frames``, hours, shape (Tb,), finite and strictly increasing
    :param new_times_h: times wanted, hours, shape (T,), each inside ``[times_h[0], times_h[-1]]``
    :return: fields at ``new_times_h``, shape (T, ny, nx), float64; where ``new_times_h[i]`` equals
        ``times_h[j]`` (to 1e-9 h) the output frame is ``frames[j]`` bit for bit
    """
    frames = np.asarray(frames, dtype=np.float64)
    times_h = np.asarray(times_h, dtype=np.float64)
    new_times_h = np.asarray(new_times_h, dtype=np.float64)
    if frames.ndim != 3:
        raise ValueError(f"frames must have shape (Tb, ny, nx), got {frames.shape}")
    if times_h.shape != (frames.shape[0],):
        raise ValueError(
            f"times_h must have shape ({frames.shape[0]},) (one time per frame), got {times_h.shape}"
        )
    if times_h.size < 2:
        raise ValueError(f"times_h needs at least 2 times to interpolate between, got {times_h.size}")
    if not np.all(np.isfinite(times_h)) or np.any(np.diff(times_h) <= 0):
        raise ValueError("times_h must be finite and strictly increasing (hours)")
    if new_times_h.ndim != 1:
        raise ValueError(f"new_times_h must be 1-D, got shape {new_times_h.shape}")
    if not np.all(np.isfinite(new_times_h)):
        raise ValueError("new_times_h must be finite (hours)")
    outside = (new_times_h < times_h[0] - _TIME_MATCH_H) | (new_times_h > times_h[-1] + _TIME_MATCH_H)
    if np.any(outside):
        bad = float(new_times_h[np.flatnonzero(outside)[0]])
        raise ValueError(
            f"new_times_h must lie in [{times_h[0]}, {times_h[-1]}] h (no extrapolation), got {bad} h"
        )
    out = np.empty((new_times_h.size, *frames.shape[1:]), dtype=np.float64)
    for i, t in enumerate(new_times_h):
        exact = np.flatnonzero(np.abs(times_h - t) <= _TIME_MATCH_H)
        if exact.size:
            out[i] = frames[exact[0]]
            continue
        # Interval [times_h[j], times_h[j + 1]] holding t; the exact-match branch covers the ends.
        j = int(np.searchsorted(times_h, t, side="right")) - 1
        w = (t - times_h[j]) / (times_h[j + 1] - times_h[j])
        out[i] = (1.0 - w) * frames[j] + w * frames[j + 1]
    return out


def rankgauss(values: np.ndarray, mask: np.ndarray | None = None) -> np.ndarray:
    """RankGauss (Jahrer 2018): replace each value by the standard-normal quantile of its rank.

    Ranks are taken jointly over every masked element (all frames together, so a field that changes
    strongly in one frame stands out against the whole window). The rank ``r`` (0-based, ties averaged)
    of ``n`` values maps to ``ndtri((r + 0.5) / n)``: the output is monotone (non-decreasing) in the
    input, equal inputs give equal outputs, and its distribution is standard normal up to
    discretisation (mean exactly 0 without ties).

    :param values: any array, e.g. (T, ny, nx); values inside the mask must be finite
    :param mask: True where a value takes part (sea cells); shape ``values.shape`` or any shape that
        broadcasts to it, e.g. (ny, nx) for a (T, ny, nx) input; default: where ``values`` is finite
    :return: float64 array of ``values.shape``, dimensionless, NaN outside the mask
    """
    values = np.asarray(values, dtype=np.float64)
    if mask is None:
        mask = np.isfinite(values)
    else:
        mask = np.asarray(mask, dtype=bool)
        try:
            mask = np.broadcast_to(mask, values.shape)
        except ValueError:
            raise ValueError(
                f"mask must have shape {values.shape} or broadcast to it, got {mask.shape}"
            ) from None
        if not np.all(np.isfinite(values[mask])):
            raise ValueError("values must be finite wherever mask is True (NaN or inf inside the mask)")
    n = int(mask.sum())
    if n == 0:
        raise ValueError("rankgauss needs at least one value: mask (or the finite part of values) is empty")
    ranks = rankdata(values[mask], method="average") - 1.0
    out = np.full(values.shape, np.nan)
    out[mask] = ndtri((ranks + 0.5) / n)
    return out


def quality_class(eta: np.ndarray) -> np.ndarray:
    """The sampling-quality class of eq. (10): which of its eight intervals ``eta`` falls in.

    Class 0 (the paper's T1) is ``eta > 3``, class 1 is ``3 >= eta > 2``, ..., class 6 is
    ``-2 >= eta > -3`` and class 7 (T8) is ``eta <= -3``; the boundary values belong to the lower class,
    as in eq. (10). NaN (no value, e.g. land) gives :data:`NO_QUALITY` (-1).

    :param eta: observation efficiency, dimensionless, any shape
    :return: int8 array of ``eta``'s shape, values in 0..7 (or -1 where ``eta`` is NaN)
    """
    eta = np.asarray(eta, dtype=np.float64)
    if np.any(np.isinf(eta)):
        # +inf/-inf would silently land in class 0/7; an infinite efficiency is a bug upstream.
        raise ValueError("eta must be finite or NaN, got an infinite value")
    edges = np.asarray(QUALITY_EDGES)
    # The number of upper bounds eta does not exceed is exactly the interval index.
    classes = np.sum(eta[..., None] <= edges, axis=-1).astype(np.int8)
    classes[np.isnan(eta)] = NO_QUALITY
    return classes


@dataclass(frozen=True)
class Preprocessed:
    """The forecast-derived fields of one scenario, at the sampling frames (section 3.1). Read-only.

    :param forecast: background interpolated to the truth frames, degC, shape (T, ny, nx) (T = 21);
        the issued frames are kept exactly (at even indices for 12-hourly issue, 6-hourly sampling);
        NaN on land
    :param forecast_rg: RankGauss of ``forecast`` over all frames' sea cells, dimensionless, (T, ny, nx)
    :param gradient: six-hour change ``forecast[k + 1] - forecast[k]``, K per sampling interval,
        shape (T - 1, ny, nx)
    :param eta: observation efficiency of eq. (10), dimensionless, (T, ny, nx): ``eta[k]`` is the
        RankGauss of ``gradient`` (fitted over all intervals) for the interval starting at frame k; the
        last frame reuses the last interval
    :param quality: :func:`quality_class` of ``eta``, int8, (T, ny, nx), 0..7 over sea, -1 on land
    """

    forecast: np.ndarray
    forecast_rg: np.ndarray
    gradient: np.ndarray
    eta: np.ndarray
    quality: np.ndarray

    def __post_init__(self) -> None:
        forecast = np.asarray(self.forecast, dtype=np.float64)
        if forecast.ndim != 3 or forecast.shape[0] < 2:
            raise ValueError(f"Preprocessed.forecast must have shape (T >= 2, ny, nx), got {forecast.shape}")
        t, ny, nx = forecast.shape
        expected = {
            "forecast": (forecast, (t, ny, nx)),
            "forecast_rg": (np.asarray(self.forecast_rg, dtype=np.float64), (t, ny, nx)),
            "gradient": (np.asarray(self.gradient, dtype=np.float64), (t - 1, ny, nx)),
            "eta": (np.asarray(self.eta, dtype=np.float64), (t, ny, nx)),
            "quality": (np.asarray(self.quality), (t, ny, nx)),
        }
        for name, (value, shape) in expected.items():
            if value.shape != shape:
                raise ValueError(f"Preprocessed.{name} must have shape {shape}, got {value.shape}")
        quality = expected["quality"][0]
        if quality.dtype != np.int8:
            raise ValueError(f"Preprocessed.quality must be int8, got {quality.dtype}")
        if np.any((quality < NO_QUALITY) | (quality >= N_QUALITY_CLASSES)):
            raise ValueError(f"Preprocessed.quality must lie in 0..{N_QUALITY_CLASSES - 1} (or {NO_QUALITY})")
        for name, (value, _) in expected.items():
            value = value.copy() if value is getattr(self, name) else value
            value.setflags(write=False)
            object.__setattr__(self, name, value)

    @property
    def n_frames(self) -> int:
        """Number of sampling frames T."""
        return int(self.forecast.shape[0])


def preprocess(scenario: Scenario) -> Preprocessed:
    """Section 3.1 for one scenario: interpolate, difference in time, RankGauss, classify.

    :param scenario: the scenario; its background is interpolated to its truth frames' times
    :return: the read-only :class:`Preprocessed` fields
    """
    sea = scenario.sea
    forecast = interpolate_frames(scenario.background, scenario.background_times_h, scenario.truth_times_h)
    forecast_rg = rankgauss(forecast, mask=sea)
    gradient = np.diff(forecast, axis=0)
    eta_intervals = rankgauss(gradient, mask=sea)
    # A frame's efficiency is the change over the interval it starts; the last frame has no interval
    # after it and reuses the last one, so every sampling frame has a reward field.
    last = gradient.shape[0] - 1
    eta = eta_intervals[np.minimum(np.arange(forecast.shape[0]), last)]
    return Preprocessed(
        forecast=forecast,
        forecast_rg=forecast_rg,
        gradient=gradient,
        eta=eta,
        quality=quality_class(eta),
    )
