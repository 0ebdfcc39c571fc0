"""The record of a survey: one row per sample, the format every layer passes along.

The environment appends a row each time a vessel samples; a finished episode hands the whole array to the
assimilation, which needs nothing else (positions, times and measured values are all here).
"""

from __future__ import annotations

import numpy as np

#: One sample. ``value`` is what the sensor reads (truth plus observation noise), ``background`` the
#: forecast's value at the same place and time; ``x``/``y`` are cell coordinates (see ``ocean.grid``).
SAMPLE_DTYPE = np.dtype(
    [
        ("vessel", np.int32),  # vessel index, 0-based
        ("frame", np.int32),  # truth frame index, 0..T-1
        ("time_h", np.float64),  # hours since the window start
        ("lon", np.float64),  # degrees east
        ("lat", np.float64),  # degrees north
        ("x", np.float64),  # fractional column index
        ("y", np.float64),  # fractional row index
        ("value", np.float64),  # measured SST, degC
        ("background", np.float64),  # background SST at the sample, degC
    ]
)


def empty_samples(n: int = 0) -> np.ndarray:
    """A zeroed sample array of length ``n`` with :data:`SAMPLE_DTYPE`."""
    return np.zeros(n, dtype=SAMPLE_DTYPE)


def check_samples(samples: np.ndarray, name: str = "samples") -> np.ndarray:
    """Validate a sample array: the dtype's fields present, 1-D, no NaN; returns it as SAMPLE_DTYPE.

    :raises ValueError: naming ``name`` and the problem
    """
    samples = np.asarray(samples)
    if samples.dtype.names is None or not set(SAMPLE_DTYPE.names or ()) <= set(samples.dtype.names):
        raise ValueError(f"{name} must be a structured array with fields {list(SAMPLE_DTYPE.names or ())}")
    if samples.ndim != 1:
        raise ValueError(f"{name} must be 1-D (one row per sample), got shape {samples.shape}")
    out = np.empty(samples.shape, dtype=SAMPLE_DTYPE)
    for field in SAMPLE_DTYPE.names or ():
        out[field] = samples[field]
    for field in ("time_h", "lon", "lat", "x", "y", "value", "background"):
        if not np.all(np.isfinite(out[field])):
            raise ValueError(f"{name}['{field}'] contains NaN or infinite values")
    return out
