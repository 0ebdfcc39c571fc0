"""RMSE and reduction scores, and the scenario -> samples -> scores pipeline (assimilate)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sb3_ocean.assimilation import AssimilationConfig, analysis, assimilate, reduction_percent, rmse
from sb3_ocean.ocean.grid import Grid, bilinear
from sb3_ocean.ocean.samples import empty_samples
from sb3_ocean.ocean.scenario import Scenario


def test_rmse_value_by_value():
    truth = np.zeros((2, 2, 2))
    field = np.array([[[1.0, -1.0], [2.0, 0.0]], [[0.0, 0.0], [0.0, 2.0]]])
    assert rmse(field, truth) == pytest.approx(math.sqrt((1 + 1 + 4 + 0 + 0 + 0 + 0 + 4) / 8), abs=1e-15)
    sea = np.array([[True, False], [True, False]])  # keeps cells (0, 0) and (1, 0)
    assert rmse(field, truth, sea) == pytest.approx(math.sqrt((1 + 4 + 0 + 0) / 4), abs=1e-15)
    assert rmse(field[0], truth[0], sea) == pytest.approx(math.sqrt((1 + 4) / 2), abs=1e-15)
    assert rmse(truth, truth) == 0.0


def test_rmse_excludes_land_and_rejects_nan_on_sea():
    truth = np.ones((3, 4, 4))
    truth[:, 0, 0] = np.nan
    field = truth + 0.5
    assert rmse(field, truth) == pytest.approx(0.5, abs=1e-15)  # default mask: finite truth
    sea = np.isfinite(truth[0])
    assert rmse(field, truth, sea) == pytest.approx(0.5, abs=1e-15)
    field[1, 2, 2] = np.nan
    with pytest.raises(ValueError, match="field has NaN"):
        rmse(field, truth, sea)
    with pytest.raises(ValueError, match="truth has NaN"):
        rmse(truth, truth, np.ones((4, 4), dtype=bool))
    with pytest.raises(ValueError, match="share"):
        rmse(field[:2], truth)
    with pytest.raises(ValueError, match="sea must have shape"):
        rmse(truth, truth, sea[:2])
    with pytest.raises(ValueError, match="no sea cell"):
        rmse(truth, truth, np.zeros((4, 4), dtype=bool))


def test_reduction_percent():
    assert reduction_percent(0.2, 0.15) == pytest.approx(25.0)
    assert reduction_percent(0.2, 0.25) == pytest.approx(-25.0)
    with pytest.raises(ValueError, match="background_rmse"):
        reduction_percent(0.0, 0.1)


def _scenario(land: bool) -> Scenario:
    rng = np.random.default_rng(2)
    grid = Grid.from_box(124.0, 126.0, 16.0, 18.0, 0.1)  # 20 x 20
    ny, nx = grid.shape
    t = np.arange(21) * 6.0
    yy, xx = np.mgrid[0:ny, 0:nx]
    truth = 26.0 + 0.02 * xx[None] + 0.3 * np.sin(yy[None] / 4.0 + t[:, None, None] / 50.0)
    # Background: the truth at the 12-hourly frames plus a smooth error of about 0.2 K.
    err = 0.2 * np.sin(xx / 5.0 + 1.0) * np.cos(yy / 6.0) + 0.01 * rng.standard_normal((ny, nx))
    background = truth[::2] + err[None]
    sea = np.ones((ny, nx), dtype=bool)
    if land:
        sea[15:, 15:] = False
    return Scenario(grid=grid, truth=truth, background=background, sea=sea, barrier=~sea)


def _survey(scenario: Scenario, noise: float) -> np.ndarray:
    rng = np.random.default_rng(4)
    n = 21 * 3  # three vessels, one sample a frame each
    s = empty_samples(n)
    s["vessel"] = np.repeat(np.arange(3), 21)
    s["frame"] = np.tile(np.arange(21), 3)
    s["time_h"] = scenario.truth_times_h[s["frame"]]
    s["x"] = np.concatenate([np.linspace(1, 12, 21), np.linspace(12, 1, 21), np.full(21, 6.5)])
    s["y"] = np.concatenate([np.full(21, 3.2), np.full(21, 10.7), np.linspace(1, 13, 21)])
    s["lon"], s["lat"] = scenario.grid.xy_to_lonlat(s["x"], s["y"])
    for i, f in enumerate(s["frame"]):
        s["value"][i] = bilinear(scenario.truth[f], scenario.grid, s["x"][i : i + 1], s["y"][i : i + 1])[0]
    s["value"] += noise * rng.standard_normal(n)
    return s


@pytest.mark.parametrize("land", [False, True])
def test_assimilate_scores_a_survey_against_the_truth(land):
    scenario = _scenario(land)
    samples = _survey(scenario, noise=0.05)
    # The error is constant in time here, so the matching error model has an infinite time scale.
    cfg = AssimilationConfig(sigma_b=0.2, length_scale_km=40.0, obs_error_std=0.05, time_scale_h=math.inf)
    res = assimilate(scenario, samples, cfg, compute_variance=True)
    sea = scenario.sea
    # The background on the truth frames: the 12-hourly frames at even indices, their mean in between.
    np.testing.assert_array_equal(res.background[::2], scenario.background)
    np.testing.assert_allclose(res.background[1], 0.5 * (scenario.background[0] + scenario.background[1]))
    diff_b = (res.background - scenario.truth)[:, sea]
    diff_a = (res.analysis.mean - scenario.truth)[:, sea]
    assert res.background_rmse == pytest.approx(np.sqrt(np.mean(diff_b**2)), rel=1e-12)
    assert res.analysis_rmse == pytest.approx(np.sqrt(np.mean(diff_a**2)), rel=1e-12)
    assert res.background_rmse_last == pytest.approx(np.sqrt(np.mean(diff_b[-1] ** 2)), rel=1e-12)
    assert res.analysis_rmse_last == pytest.approx(np.sqrt(np.mean(diff_a[-1] ** 2)), rel=1e-12)
    assert res.reduction_percent == pytest.approx(
        100 * (res.background_rmse - res.analysis_rmse) / res.background_rmse)
    # Accurate samples along three tracks correct a smooth error: the analysis must be closer.
    assert res.analysis_rmse < 0.8 * res.background_rmse  # measured: 0.70 (sea), 0.63 (land)
    assert res.reduction_percent_last > 0
    assert 0 < res.trace_ratio < 1 and 0 < res.dfs < samples.size
    assert np.all(np.isfinite([res.background_rmse, res.analysis_rmse]))
    assert res.analysis.variance is not None and np.isnan(res.analysis.variance[:, ~sea]).all()
    same = analysis(res.background, scenario.grid, scenario.truth_times_h, samples, cfg, sea=sea)
    np.testing.assert_array_equal(same.mean, res.analysis.mean)


def test_assimilate_on_a_generated_scenario():
    generator = pytest.importorskip("sb3_ocean.ocean.generator")
    scenario = generator.generate_scenario("winter", seed=3)
    samples = _survey(scenario, noise=0.1)
    res = assimilate(scenario, samples)
    assert 0.05 < res.background_rmse < 1.0
    assert res.analysis_rmse < res.background_rmse
    assert res.analysis.variance is None  # not asked for


def test_assimilate_rejects_bad_arguments():
    scenario = _scenario(False)
    with pytest.raises(ValueError, match="scenario must be a Scenario"):
        assimilate(scenario.truth, _survey(scenario, 0.1))  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="samples is empty"):
        assimilate(scenario, empty_samples(0))


def test_sequential_from_scenario_ends_at_the_assimilate_scores():
    from sb3_ocean.assimilation import SequentialAnalysis

    scenario = _scenario(True)
    samples = _survey(scenario, noise=0.05)
    res = assimilate(scenario, samples)
    seq = SequentialAnalysis.from_scenario(scenario)
    drops = [seq.add(samples[samples["frame"] == f])["rmse_drop"] for f in range(21)]
    assert sum(drops) == pytest.approx(res.background_rmse - res.analysis_rmse, abs=1e-10)
    assert seq.analysis_rmse == pytest.approx(res.analysis_rmse, abs=1e-10)
    np.testing.assert_allclose(seq.mean, res.analysis.mean, atol=1e-8)
    free = SequentialAnalysis.from_scenario(scenario, with_truth=False)
    assert set(free.add(samples[:3])) == {"variance_drop", "variance_drops"}
    with pytest.raises(ValueError, match="scenario must be a Scenario"):
        SequentialAnalysis.from_scenario(scenario.truth)  # type: ignore[arg-type]
