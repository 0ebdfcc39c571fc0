"""Section 3.1 preprocessing: time interpolation, RankGauss, eq. (10) quality classes, preprocess()."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.special import ndtri
from scipy.stats import kurtosis, skew

from sb3_ocean.ocean.generator import generate_scenario
from sb3_ocean.ocean.grid import Grid
from sb3_ocean.ocean.preprocessing import (
    NO_QUALITY,
    QUALITY_EDGES,
    Preprocessed,
    interpolate_frames,
    preprocess,
    quality_class,
    rankgauss,
)
from sb3_ocean.ocean.scenario import Scenario


def _eq10_interval(eta: float) -> int:
    """Eq. (10)'s cases transcribed literally, top to bottom (0-based)."""
    if eta > 3:
        return 0
    if 3 >= eta > 2:
        return 1
    if 2 >= eta > 1:
        return 2
    if 1 >= eta > 0:
        return 3
    if 0 >= eta > -1:
        return 4
    if -1 >= eta > -2:
        return 5
    if -2 >= eta > -3:
        return 6
    return 7


# --- interpolate_frames ---------------------------------------------------------------------------


def test_interpolation_keeps_original_frames_bitwise() -> None:
    rng = np.random.default_rng(0)
    # Values with many significant bits, so that any arithmetic on them would show.
    frames = 25.0 + rng.standard_normal((11, 7, 9)) / 3.0
    out = interpolate_frames(frames, np.arange(11) * 12.0, np.arange(21) * 6.0)
    assert out.shape == (21, 7, 9)
    assert np.array_equal(out[::2], frames)
    assert out[::2].tobytes() == frames.tobytes()


def test_interpolation_is_linear_between_frames() -> None:
    rng = np.random.default_rng(1)
    frames = rng.standard_normal((4, 3, 5))
    times = np.array([0.0, 10.0, 14.0, 40.0])  # uneven on purpose
    new = np.array([2.5, 12.0, 14.0, 30.0, 40.0])
    out = interpolate_frames(frames, times, new)
    np.testing.assert_allclose(out[0], 0.75 * frames[0] + 0.25 * frames[1], rtol=0, atol=1e-14)
    np.testing.assert_allclose(out[1], 0.5 * frames[1] + 0.5 * frames[2], rtol=0, atol=1e-14)
    assert np.array_equal(out[2], frames[2])
    np.testing.assert_allclose(out[3], (10.0 * frames[2] + 16.0 * frames[3]) / 26.0, rtol=0, atol=1e-14)
    assert np.array_equal(out[4], frames[3])


def test_interpolation_reproduces_a_field_linear_in_time() -> None:
    a, b = np.linspace(20, 30, 12).reshape(3, 4), np.linspace(-0.1, 0.2, 12).reshape(3, 4)
    times = np.arange(11) * 12.0
    new = np.linspace(0.0, 120.0, 37)
    out = interpolate_frames(a + b * times[:, None, None], times, new)
    np.testing.assert_allclose(out, a + b * new[:, None, None], rtol=0, atol=1e-12)


def test_interpolation_keeps_land_nan() -> None:
    frames = np.ones((3, 2, 2))
    frames[:, 0, 0] = np.nan
    frames[1, 1, 1] = np.nan  # NaN in one frame spreads only to the intervals touching it
    out = interpolate_frames(frames, np.array([0.0, 12.0, 24.0]), np.array([0.0, 6.0, 18.0, 24.0]))
    assert np.all(np.isnan(out[:, 0, 0]))
    assert np.isnan(out[1, 1, 1]) and np.isnan(out[2, 1, 1])
    assert out[0, 1, 1] == 1.0 and out[3, 1, 1] == 1.0


@pytest.mark.parametrize(
    ("frames_shape", "times", "new", "match"),
    [
        ((3, 2), [0.0, 1.0, 2.0], [0.5], "frames"),
        ((3, 2, 2), [0.0, 1.0], [0.5], "times_h"),
        ((1, 2, 2), [0.0], [0.0], "at least 2"),
        ((3, 2, 2), [0.0, 2.0, 1.0], [0.5], "strictly increasing"),
        ((3, 2, 2), [0.0, np.nan, 2.0], [0.5], "strictly increasing"),
        ((3, 2, 2), [0.0, 1.0, 2.0], [2.5], "extrapolation"),
        ((3, 2, 2), [0.0, 1.0, 2.0], [-0.1], "extrapolation"),
        ((3, 2, 2), [0.0, 1.0, 2.0], [np.nan], "new_times_h"),
        ((3, 2, 2), [0.0, 1.0, 2.0], [[0.5]], "new_times_h"),
    ],
)
def test_interpolation_rejects_bad_input(
    frames_shape: tuple[int, ...], times: list, new: list, match: str
) -> None:
    with pytest.raises(ValueError, match=match):
        interpolate_frames(np.zeros(frames_shape), np.array(times), np.array(new))


# --- rankgauss ------------------------------------------------------------------------------------


def test_rankgauss_values_by_hand() -> None:
    # Ranks 3, 0, 1, 2 of 4 -> quantiles (r + 0.5) / 4.
    out = rankgauss(np.array([10.0, -1.0, 3.0, 7.0]))
    np.testing.assert_array_equal(out, ndtri(np.array([3.5, 0.5, 1.5, 2.5]) / 4.0))
    # Ties share the average rank: [1, 1, 2] -> ranks 0.5, 0.5, 2.
    out = rankgauss(np.array([1.0, 1.0, 2.0]))
    np.testing.assert_array_equal(out, ndtri(np.array([1.0, 1.0, 2.5]) / 3.0))
    assert rankgauss(np.array([4.2]))[0] == 0.0


def test_rankgauss_is_standard_normal_over_many_cells() -> None:
    rng = np.random.default_rng(2)
    values = rng.exponential(size=(20, 50, 50)) ** 3  # heavily skewed input
    out = rankgauss(values)
    assert abs(out.mean()) < 1e-12  # exact by symmetry of the quantiles
    assert abs(out.std() - 1.0) < 2e-3
    assert abs(skew(out.ravel())) < 1e-6
    assert abs(kurtosis(out.ravel())) < 0.02


def test_rankgauss_is_monotone_and_ignores_monotone_transforms() -> None:
    rng = np.random.default_rng(3)
    values = rng.standard_normal(5000)
    out = rankgauss(values)
    order = np.argsort(values)
    assert np.all(np.diff(out[order]) > 0)  # distinct inputs: strictly increasing
    np.testing.assert_array_equal(rankgauss(np.exp(3.0 * values) + 7.0), out)
    # Repeated values (as the paired 6-hour gradients of an interpolated forecast are) stay equal.
    tied = np.round(values, 1)
    out_tied = rankgauss(tied)
    assert np.all(np.diff(out_tied[np.argsort(tied, kind="stable")]) >= 0)
    for value in np.unique(tied)[:20]:
        assert np.ptp(out_tied[tied == value]) == 0.0


def test_rankgauss_mask_nan_and_joint_fit() -> None:
    rng = np.random.default_rng(4)
    values = rng.standard_normal((3, 6, 5))
    values[2] += 100.0  # one frame far above the others: a joint fit ranks it above them all
    mask = np.ones((6, 5), dtype=bool)
    mask[0, :2] = False
    values[:, ~mask] = np.nan
    out = rankgauss(values, mask=mask)
    assert np.all(np.isnan(out[:, ~mask]))
    assert np.all(np.isfinite(out[:, mask]))
    assert out[2][mask].min() > out[:2][:, mask].max()
    # Broadcast (ny, nx) mask equals the full (T, ny, nx) mask and the default finite mask.
    np.testing.assert_array_equal(out, rankgauss(values, mask=np.broadcast_to(mask, values.shape)))
    np.testing.assert_array_equal(out, rankgauss(values))
    # A masked-out finite value is ignored, not ranked.
    partial = values.copy()
    partial[:, ~mask] = 1e9
    np.testing.assert_array_equal(rankgauss(partial, mask=mask), out)


@pytest.mark.parametrize(
    ("values", "mask", "match"),
    [
        (np.array([1.0, np.nan, 2.0]), np.array([True, True, True]), "finite"),
        (np.array([1.0, np.inf]), np.array([True, True]), "finite"),
        (np.array([np.nan, np.nan]), None, "empty"),
        (np.array([1.0, 2.0]), np.array([False, False]), "empty"),
        (np.zeros((2, 3, 4)), np.ones((3, 3), dtype=bool), "mask must have shape"),
    ],
)
def test_rankgauss_rejects_bad_input(values: np.ndarray, mask: np.ndarray | None, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        rankgauss(values, mask=mask)


# --- quality_class --------------------------------------------------------------------------------


def test_quality_classes_at_eq10_boundaries() -> None:
    assert QUALITY_EDGES == (3.0, 2.0, 1.0, 0.0, -1.0, -2.0, -3.0)
    for k, edge in enumerate(QUALITY_EDGES):
        above, below = np.nextafter(edge, np.inf), np.nextafter(edge, -np.inf)
        got = quality_class(np.array([above, edge, below]))
        # The boundary value belongs to the lower interval, the value just above to the upper one.
        assert got.tolist() == [k, k + 1, k + 1], edge
    assert quality_class(np.array([1e6, -1e6])).tolist() == [0, 7]


def test_quality_classes_match_eq10_everywhere() -> None:
    rng = np.random.default_rng(5)
    eta = np.concatenate([rng.normal(scale=2.5, size=4000), np.arange(-40, 41) / 10.0])
    got = quality_class(eta)
    assert got.dtype == np.int8
    assert got.tolist() == [_eq10_interval(float(e)) for e in eta]
    assert set(got.tolist()) == set(range(8))
    assert quality_class(eta[:4000].reshape(40, 100)).shape == (40, 100)


def test_quality_class_nan_and_inf() -> None:
    assert quality_class(np.array([np.nan, 0.5])).tolist() == [NO_QUALITY, 3]
    with pytest.raises(ValueError, match="finite"):
        quality_class(np.array([np.inf]))


# --- preprocess -----------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def land_scenario() -> Scenario:
    base = generate_scenario("winter", 11)
    sea = np.ones(base.shape, dtype=bool)
    sea[:10, :8] = False  # a corner of land
    sea[30:33, 20:24] = False  # an island
    return Scenario(
        grid=base.grid,
        truth=base.truth,
        background=base.background,
        sea=sea,
        barrier=~sea,
        season=base.season,
        seed=base.seed,
        provenance=base.provenance + " + land",
    )


def test_preprocess_fields(land_scenario: Scenario) -> None:
    scenario = land_scenario
    sea = scenario.sea
    pre = preprocess(scenario)
    assert pre.n_frames == 21
    assert pre.forecast.shape == pre.forecast_rg.shape == pre.eta.shape == pre.quality.shape == (21, 50, 50)
    assert pre.gradient.shape == (20, 50, 50)
    # The issued frames are kept exactly; the frames between them are the mid-points.
    assert pre.forecast[::2].tobytes() == scenario.background.tobytes()
    np.testing.assert_allclose(
        pre.forecast[1::2][:, sea],
        0.5 * (scenario.background[:-1] + scenario.background[1:])[:, sea],
        rtol=0,
        atol=1e-12,
    )
    np.testing.assert_array_equal(pre.gradient, pre.forecast[1:] - pre.forecast[:-1])
    # Linear interpolation splits each 12-hour change into two equal 6-hour changes.
    np.testing.assert_allclose(pre.gradient[0::2][:, sea], pre.gradient[1::2][:, sea], atol=1e-12)
    # eta[k] is the RankGauss of the interval starting at k, fitted over all intervals; the last frame reuses.
    eta_intervals = rankgauss(pre.gradient, mask=sea)
    np.testing.assert_array_equal(pre.eta[:20], eta_intervals)
    np.testing.assert_array_equal(pre.eta[20], eta_intervals[19])
    np.testing.assert_array_equal(pre.forecast_rg, rankgauss(pre.forecast, mask=sea))
    np.testing.assert_array_equal(pre.quality, quality_class(pre.eta))
    # Land: NaN fields, no quality class; sea: finite, classes 0..7, standard-normal eta.
    for field in (pre.forecast, pre.forecast_rg, pre.eta):
        assert np.all(np.isnan(field[:, ~sea])) and np.all(np.isfinite(field[:, sea]))
    assert np.all(pre.quality[:, ~sea] == NO_QUALITY)
    assert pre.quality[:, sea].min() >= 0 and pre.quality[:, sea].max() <= 7
    assert abs(pre.forecast_rg[:, sea].mean()) < 1e-9 and abs(pre.forecast_rg[:, sea].std() - 1) < 0.01
    # Warmer forecast cells rank higher.
    flat_f, flat_rg = pre.forecast[:, sea], pre.forecast_rg[:, sea]
    assert np.all(np.diff(flat_rg[np.unravel_index(np.argsort(flat_f, axis=None), flat_f.shape)]) >= 0)


def test_preprocessed_is_read_only(land_scenario: Scenario) -> None:
    pre = preprocess(land_scenario)
    for name in ("forecast", "forecast_rg", "gradient", "eta", "quality"):
        with pytest.raises(ValueError, match="read-only"):
            getattr(pre, name)[0, 0, 0] = 0


def test_preprocessed_does_not_freeze_callers_arrays() -> None:
    forecast = np.zeros((3, 2, 2))
    Preprocessed(
        forecast=forecast,
        forecast_rg=np.zeros((3, 2, 2)),
        gradient=np.zeros((2, 2, 2)),
        eta=np.zeros((3, 2, 2)),
        quality=np.zeros((3, 2, 2), dtype=np.int8),
    )
    forecast[0, 0, 0] = 1.0  # still writable


@pytest.mark.parametrize(
    ("name", "value", "match"),
    [
        ("forecast", np.zeros((1, 2, 2)), "forecast"),
        ("gradient", np.zeros((3, 2, 2)), "gradient"),
        ("eta", np.zeros((3, 2, 3)), "eta"),
        ("quality", np.zeros((3, 2, 2), dtype=np.int64), "int8"),
        ("quality", np.full((3, 2, 2), 8, dtype=np.int8), "0..7"),
    ],
)
def test_preprocessed_rejects_bad_fields(name: str, value: np.ndarray, match: str) -> None:
    fields: dict[str, np.ndarray] = {
        "forecast": np.zeros((3, 2, 2)),
        "forecast_rg": np.zeros((3, 2, 2)),
        "gradient": np.zeros((2, 2, 2)),
        "eta": np.zeros((3, 2, 2)),
        "quality": np.zeros((3, 2, 2), dtype=np.int8),
    }
    fields[name] = value
    with pytest.raises(ValueError, match=match):
        Preprocessed(**fields)


def test_preprocess_uses_scenario_times() -> None:
    # A forecast issued at uneven times is interpolated at the truth times, not at assumed even indices.
    grid = Grid(lon=np.array([0.0, 1.0]), lat=np.array([0.0, 1.0]))
    times = np.array([0.0, 6.0, 12.0])
    background = np.array([20.0, 21.0, 23.0])[:, None, None] * np.ones((3, 2, 2))
    scenario = Scenario(
        grid=grid,
        truth=np.full((3, 2, 2), 20.0),
        background=background[[0, 2]],
        sea=np.ones((2, 2), dtype=bool),
        barrier=np.zeros((2, 2), dtype=bool),
        truth_times_h=times,
        background_times_h=np.array([0.0, 12.0]),
    )
    pre = preprocess(scenario)
    np.testing.assert_array_equal(pre.forecast[:, 0, 0], [20.0, 21.5, 23.0])
    np.testing.assert_array_equal(pre.gradient[:, 0, 0], [1.5, 1.5])
