"""Optimal interpolation, localization, diagnostics and the incremental analysis, against analytic values
and a dense reference built independently (full B, full H, numpy.linalg)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.sparse as sp

from sb3_ocean.assimilation import AssimilationConfig, SequentialAnalysis, analysis, gaspari_cohn
from sb3_ocean.assimilation.covariance import (
    StateSpace,
    chord_distance_km,
    covariance_columns,
    spatial_correlation,
)
from sb3_ocean.ocean.grid import EARTH_RADIUS_KM, Grid, bilinear_weights
from sb3_ocean.ocean.samples import empty_samples

SIGMA_B, SIGMA_O = 0.22, 0.1


def make_samples(grid: Grid, times_h: np.ndarray, frame, x, y, value) -> np.ndarray:
    x = np.atleast_1d(np.asarray(x, dtype=float))
    s = empty_samples(x.size)
    s["frame"] = frame
    s["time_h"] = times_h[s["frame"]]
    s["x"], s["y"] = x, y
    lon, lat = grid.xy_to_lonlat(s["x"], s["y"])
    s["lon"], s["lat"] = lon, lat
    s["value"] = value
    return s


def small_problem(seed: int = 0, m: int = 7, land: bool = True):
    """An 8 x 7 grid, 4 frames, a few land cells, m samples at fractional positions away from land."""
    rng = np.random.default_rng(seed)
    grid = Grid.from_box(124.0, 124.8, 16.0, 16.7, 0.1)  # nx = 8, ny = 7
    times = np.array([0.0, 6.0, 12.0, 30.0])
    sea = np.ones(grid.shape, dtype=bool)
    if land:
        sea[0, 0] = sea[6, 7] = sea[3, 7] = False
    xb = 26.0 + 0.3 * rng.standard_normal((times.size, *grid.shape))
    xb[:, ~sea] = np.nan
    x = rng.uniform(1.0, 6.0, m)
    y = rng.uniform(1.0, 5.0, m)
    frame = rng.integers(0, times.size, m)
    value = 26.0 + 0.3 * rng.standard_normal(m)
    return grid, times, xb, sea, make_samples(grid, times, frame, x, y, value)


def dense_reference(xb, grid, times, samples, cfg, sea):
    """The BLUE from the full n x n B and full m x n H, written out from the definitions."""
    cells = np.flatnonzero(sea)
    P, T = cells.size, times.size
    lat = np.deg2rad(np.repeat(grid.lat, grid.shape[1]))[cells]
    lon = np.deg2rad(np.tile(grid.lon, grid.shape[0]))[cells]
    xyz = EARTH_RADIUS_KM * np.stack([np.cos(lat) * np.cos(lon), np.cos(lat) * np.sin(lon), np.sin(lat)], 1)
    d = np.sqrt(((xyz[:, None, :] - xyz[None, :, :]) ** 2).sum(-1))
    L = cfg.length_scale_km
    Cs = np.exp(-0.5 * (d / L) ** 2) if cfg.correlation == "gaussian" else (1 + d / L) * np.exp(-d / L)
    if cfg.localization_km is not None:
        Cs = Cs * gaspari_cohn(d, cfg.localization_km)
    Ct = np.exp(-np.abs(times[:, None] - times[None, :]) / cfg.time_scale_h)
    B = cfg.sigma_b**2 * np.kron(Ct, Cs)  # state index t * P + p
    where = {c: i for i, c in enumerate(cells)}
    H = np.zeros((samples.size, T * P))
    for j, s in enumerate(samples):
        idx, w = bilinear_weights(grid, np.array([s["x"]]), np.array([s["y"]]))
        for c, wk in zip(idx[0], w[0], strict=True):
            if wk > 0:
                H[j, s["frame"] * P + where[int(c)]] += wk
    R = cfg.obs_error_std**2 * np.eye(samples.size)
    xbv = xb.reshape(T, -1)[:, cells].reshape(-1)
    K = B @ H.T @ np.linalg.inv(H @ B @ H.T + R)
    xa = xbv + K @ (samples["value"] - H @ xbv)
    Pa = B - K @ H @ B
    return xa.reshape(T, P), np.diag(Pa).reshape(T, P), np.trace(B), np.trace(Pa), np.trace(H @ K)


# -- configuration and covariance pieces -----------------------------------------------------------


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("sigma_b", 0.0),
        ("sigma_b", -0.2),
        ("length_scale_km", 0.0),
        ("length_scale_km", math.inf),
        ("obs_error_std", 0.0),
        ("obs_error_std", math.nan),
        ("time_scale_h", 0.0),
        ("time_scale_h", math.nan),
        ("correlation", "exponential"),
        ("localization_km", 0.0),
        ("localization_km", -5.0),
        ("obs_error_std", True),
        ("sigma_b", "0.2"),
    ],
)
def test_config_rejects_bad_values_naming_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        AssimilationConfig(**{field: value})


def test_config_defaults_and_infinite_time_scale():
    cfg = AssimilationConfig()
    assert (cfg.sigma_b, cfg.obs_error_std, cfg.length_scale_km) == (0.22, 0.1, 40.0)
    assert cfg.correlation == "gaussian" and cfg.time_scale_h == 72.0
    assert cfg.localization_km is None
    AssimilationConfig(time_scale_h=math.inf)  # error frozen over the window: allowed


def test_gaspari_cohn_values():
    c = 100.0
    r = np.array([0.0, 25.0, 50.0, 75.0, 100.0, 150.0])
    g = gaspari_cohn(r, c)
    assert g[0] == 1.0
    # Both branches give 5/24 at half the cut-off (r = 1 in Gaspari-Cohn's units): continuity.
    assert g[2] == pytest.approx(5.0 / 24.0, abs=1e-14)
    assert gaspari_cohn(np.array([50.0 - 1e-9, 50.0 + 1e-9]), c) == pytest.approx([5 / 24, 5 / 24], abs=1e-9)
    # r = 0.5: -1/4/32 + 1/2/16 + 5/8/8 - 5/3/4 + 1
    assert g[1] == pytest.approx(-0.25 / 32 + 0.5 / 16 + 0.625 / 8 - 5 / 12 + 1, abs=1e-14)
    # r = 1.5: 1/12 r^5 - 1/2 r^4 + 5/8 r^3 + 5/3 r^2 - 5 r + 4 - 2/(3r)
    r15 = 1.5
    assert g[3] == pytest.approx(r15**5 / 12 - r15**4 / 2 + 0.625 * r15**3 + 5 / 3 * r15**2 - 5 * r15 + 4
                                 - 2 / (3 * r15), abs=1e-14)
    assert g[4] == 0.0 and g[5] == 0.0
    fine = gaspari_cohn(np.linspace(0, c, 100001), c)
    assert np.all(np.diff(fine) <= 1e-15) and np.all(fine >= 0)


def test_gaspari_cohn_taper_is_positive_definite_in_2d():
    rng = np.random.default_rng(1)
    pts = rng.uniform(0, 300.0, (120, 2))
    d = np.sqrt(((pts[:, None] - pts[None]) ** 2).sum(-1))
    assert np.linalg.eigvalsh(gaspari_cohn(d, 150.0)).min() > -1e-10


def test_correlations_at_one_length_scale():
    d = np.array([0.0, 40.0])
    assert spatial_correlation(d, AssimilationConfig()) == pytest.approx([1.0, math.exp(-0.5)], abs=1e-15)
    assert spatial_correlation(d, AssimilationConfig(correlation="soar")) == pytest.approx([1.0, 2 / math.e])


def test_chord_distance_matches_haversine_between_cells():
    grid = Grid.from_box(124.0, 129.0, 16.0, 21.0, 0.1)
    space = StateSpace(grid, np.ones(grid.shape, dtype=bool))
    i, j = np.array([0, 0, 1275, 2499]), np.array([1, 2499, 1380, 2450])
    d = chord_distance_km(space.xyz_km[i], space.xyz_km[j]).diagonal()
    lat, lon = np.deg2rad(np.repeat(grid.lat, 50)), np.deg2rad(np.tile(grid.lon, 50))
    dlat, dlon = lat[i] - lat[j], lon[i] - lon[j]
    hav = np.sin(dlat / 2) ** 2 + np.cos(lat[i]) * np.cos(lat[j]) * np.sin(dlon / 2) ** 2
    h = 2 * EARTH_RADIUS_KM * np.arcsin(np.sqrt(hav))
    # The chord of a great-circle arc h is 2 R sin(h / 2R): shorter by h^3 / (24 R^2), 1e-4 at 300 km.
    assert d == pytest.approx(2 * EARTH_RADIUS_KM * np.sin(h / (2 * EARTH_RADIUS_KM)), rel=1e-9)
    assert d[0] == pytest.approx(h[0], rel=1e-6) and d[2] == pytest.approx(h[2], rel=1e-4)
    assert d[0] == pytest.approx(grid.dlon * np.pi / 180 * EARTH_RADIUS_KM * np.cos(lat[0]), rel=1e-5)


# -- analytic checks of the analysis ---------------------------------------------------------------


def test_single_sample_is_the_scalar_kalman_update():
    grid = Grid.from_box(124.0, 125.2, 16.0, 17.0, 0.1)
    times = np.arange(5) * 6.0
    xb = np.full((5, *grid.shape), 26.0)
    cfg = AssimilationConfig()
    s = make_samples(grid, times, frame=2, x=4.0, y=3.0, value=26.5)  # exactly on a cell centre
    a = analysis(xb, grid, times, s, cfg)
    gain = SIGMA_B**2 / (SIGMA_B**2 + SIGMA_O**2)
    assert a.mean[2, 3, 4] == pytest.approx(26.0 + gain * 0.5, abs=1e-13)
    assert a.variance is not None
    analysed = SIGMA_B**2 * SIGMA_O**2 / (SIGMA_B**2 + SIGMA_O**2)
    assert a.variance[2, 3, 4] == pytest.approx(analysed, abs=1e-15)
    assert a.dfs == pytest.approx(gain, abs=1e-14)
    assert a.innovation == pytest.approx([0.5]) and a.residual == pytest.approx([0.5 * (1 - gain)])
    # Away from the sample the increment is the gain times the space-time correlation.
    space = StateSpace(grid, np.ones(grid.shape, dtype=bool))
    d = chord_distance_km(space.xyz_km[[3 * 12 + 4]], space.xyz_km[[7 * 12 + 9]])[0, 0]
    rho = math.exp(-0.5 * (d / 40.0) ** 2) * math.exp(-12.0 / 72.0)  # frame 4 is 12 h after frame 2
    assert a.mean[4, 7, 9] - 26.0 == pytest.approx(gain * rho * 0.5, abs=1e-13)
    assert a.variance[4, 7, 9] == pytest.approx(SIGMA_B**2 * (1 - gain * rho**2), abs=1e-15)
    assert a.prior_trace - a.posterior_trace == pytest.approx(np.sum(SIGMA_B**2 - a.variance), rel=1e-12)


@pytest.mark.parametrize("correlation", ["gaussian", "soar"])
@pytest.mark.parametrize("localization_km", [None, 45.0])
def test_small_dense_problem_equals_the_direct_formula(correlation, localization_km):
    grid, times, xb, sea, s = small_problem()
    cfg = AssimilationConfig(correlation=correlation, length_scale_km=25.0, time_scale_h=48.0,
                             localization_km=localization_km)
    a = analysis(xb, grid, times, s, cfg, sea=sea)
    xa, var, trb, tra, dfs = dense_reference(xb, grid, times, s, cfg, sea)
    assert np.isnan(a.mean[:, ~sea]).all() and a.variance is not None and np.isnan(a.variance[:, ~sea]).all()
    np.testing.assert_allclose(a.mean[:, sea], xa, rtol=0, atol=1e-10)
    np.testing.assert_allclose(a.variance[:, sea], var, rtol=0, atol=1e-11)
    assert a.prior_trace == pytest.approx(trb, rel=1e-12)
    assert a.posterior_trace == pytest.approx(tra, rel=1e-10)
    assert a.trace_ratio == pytest.approx(tra / trb, rel=1e-10)
    assert a.dfs == pytest.approx(dfs, rel=1e-10)


def test_stencil_rows_equal_the_sparse_observation_operator():
    """``Observations.spatial_rows`` (stencil form for dense columns, sparse H for localised ones)
    equals H g with H built from the definition, on a sea with land cells."""
    from sb3_ocean.assimilation.oi import prepare_observations

    grid, times, _, sea, s = small_problem(seed=3, m=9)
    space = StateSpace(grid, sea)
    obs = prepare_observations(s, grid, times, space)
    g = np.random.default_rng(4).standard_normal((space.n_cells, 5))
    H = np.zeros((obs.n_obs, space.n_cells))
    for i in range(obs.n_obs):
        for c in range(4):
            H[i, obs.state_index[i, c]] += obs.weights[i, c]
    np.testing.assert_allclose(obs.spatial_rows(g), H @ g, rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(obs.spatial_rows(sp.csc_matrix(g)), H @ g, rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(H.sum(axis=1), 1.0, rtol=1e-13)


def test_posterior_variance_never_exceeds_prior():
    grid, times, xb, _, _ = small_problem(land=False)
    rng = np.random.default_rng(3)
    m = 60  # more samples than cells at some frames: variance close to zero there
    s = make_samples(grid, times, rng.integers(0, 4, m), rng.uniform(0, 7, m), rng.uniform(0, 6, m),
                     26 + rng.standard_normal(m))
    for cfg in (AssimilationConfig(), AssimilationConfig(correlation="soar", localization_km=30.0)):
        a = analysis(xb, grid, times, s, cfg)
        assert a.variance is not None
        assert np.all(a.variance <= SIGMA_B**2 + 1e-15) and np.all(a.variance >= 0)
        assert 0 < a.trace_ratio < 1 and 0 < a.dfs < m


def test_two_identical_samples_equal_one_with_half_the_error_variance():
    grid, times, xb, sea, s = small_problem(m=1)
    twice = np.concatenate([s, s])
    a2 = analysis(xb, grid, times, twice, AssimilationConfig(), sea=sea)
    a1 = analysis(xb, grid, times, s, AssimilationConfig(obs_error_std=SIGMA_O / math.sqrt(2)), sea=sea)
    np.testing.assert_allclose(a2.mean[:, sea], a1.mean[:, sea], rtol=0, atol=1e-12)
    assert a2.variance is not None and a1.variance is not None
    np.testing.assert_allclose(a2.variance[:, sea], a1.variance[:, sea], rtol=0, atol=1e-14)
    assert a2.posterior_trace == pytest.approx(a1.posterior_trace, rel=1e-12)


def test_localized_analysis_tends_to_the_unlocalized_one():
    grid = Grid.from_box(124.0, 126.0, 16.0, 18.0, 0.1)  # 20 x 20 cells, about 220 km across
    times = np.arange(4) * 6.0
    rng = np.random.default_rng(5)
    xb = 26 + 0.2 * rng.standard_normal((4, *grid.shape))
    m = 30
    s = make_samples(grid, times, rng.integers(0, 4, m), rng.uniform(0, 19, m), rng.uniform(0, 19, m),
                     26 + 0.3 * rng.standard_normal(m))
    full = analysis(xb, grid, times, s, AssimilationConfig())
    errors = []
    for cut in (60.0, 120.0, 240.0, 1000.0, 20000.0, 200000.0):
        loc = analysis(xb, grid, times, s, AssimilationConfig(localization_km=cut))
        errors.append(float(np.max(np.abs(loc.mean - full.mean))))
    assert errors == sorted(errors, reverse=True)
    assert errors[0] > 1e-2 and errors[-1] < 1e-6


@pytest.mark.parametrize("box", [(110.0, 140.0, 0.0, 30.0), (-20.0, 10.0, 60.0, 75.0)])
def test_localization_keeps_columns_within_the_cut_off(box):
    grid = Grid.from_box(*box, 0.1)  # 300 x 300 cells in the tropics, 300 x 150 at high latitude
    space = StateSpace(grid, np.ones(grid.shape, dtype=bool))
    cfg = AssimilationConfig(localization_km=100.0)
    ny = grid.shape[0]
    x, y = np.array([10.3, 150.5, 298.9]), np.array([20.7, ny - 9.8, 5.5])
    cells, weights = bilinear_weights(grid, x, y)
    G = covariance_columns(space, cells, weights, cfg)
    # Every cell within the cut-off of any stencil cell is present, and none farther away.
    for j in range(3):
        d = chord_distance_km(space.xyz_km, space.xyz_km[cells[j]]).min(axis=1)
        col = G[:, [j]].toarray().ravel()
        inside = np.flatnonzero(d < cfg.localization_km - 1e-6)
        assert np.all(col[inside] > 0)
        assert np.all(col[d >= cfg.localization_km] == 0)
        assert G[:, [j]].nnz == np.count_nonzero(d < cfg.localization_km) < 0.03 * space.n_cells
        dense = (spatial_correlation(d_all := chord_distance_km(space.xyz_km[inside], space.xyz_km[cells[j]]),
                                     cfg) * gaspari_cohn(d_all, 100.0)) @ weights[j]
        np.testing.assert_allclose(col[inside], dense, rtol=1e-12)


def test_localized_analysis_leaves_far_cells_at_the_background():
    grid = Grid.from_box(124.0, 130.0, 16.0, 22.0, 0.1)
    times = np.arange(3) * 6.0
    xb = np.full((3, *grid.shape), 27.0)
    s = make_samples(grid, times, [0, 1], [5.0, 6.5], [5.0, 4.2], [27.4, 26.9])
    a = analysis(xb, grid, times, s, AssimilationConfig(localization_km=80.0))
    assert a.variance is not None
    assert np.all(a.mean[:, 30:, :] == 27.0) and np.all(a.variance[:, 30:, :] == SIGMA_B**2)
    assert np.any(a.mean[:, :10, :10] != 27.0)


def test_gaussian_oi_equals_a_fixed_kernel_gaussian_process():
    gp_module = pytest.importorskip("sklearn.gaussian_process")
    kernels = pytest.importorskip("sklearn.gaussian_process.kernels")
    grid = Grid.from_box(124.0, 125.2, 16.0, 17.2, 0.1)
    times = np.array([0.0])
    rng = np.random.default_rng(7)
    xb = np.full((1, *grid.shape), 25.0)
    cells = rng.choice(np.arange(12 * 12), 15, replace=False)
    s = make_samples(grid, times, 0, (cells % 12).astype(float), (cells // 12).astype(float),
                     25 + 0.4 * rng.standard_normal(15))
    a = analysis(xb, grid, times, s, AssimilationConfig())
    xyz = StateSpace(grid, np.ones(grid.shape, dtype=bool)).xyz_km  # the kernel's distance is the chord
    kernel = kernels.ConstantKernel(SIGMA_B**2, "fixed") * kernels.RBF(40.0, "fixed")
    gp = gp_module.GaussianProcessRegressor(kernel, alpha=SIGMA_O**2, optimizer=None, normalize_y=False)
    gp.fit(xyz[cells], s["value"] - 25.0)
    mean, std = gp.predict(xyz, return_std=True)
    assert a.variance is not None
    np.testing.assert_allclose(a.mean[0].ravel(), 25.0 + mean, rtol=0, atol=1e-10)
    np.testing.assert_allclose(a.variance[0].ravel(), std**2, rtol=0, atol=1e-10)


# -- bad input --------------------------------------------------------------------------------------


def test_bad_inputs_raise_naming_the_argument():
    grid, times, xb, sea, s = small_problem()
    with pytest.raises(ValueError, match="samples is empty"):
        analysis(xb, grid, times, s[:0], sea=sea)
    with pytest.raises(ValueError, match="xb must have shape"):
        analysis(xb[:, :, :-1], grid, times, s, sea=sea)
    with pytest.raises(ValueError, match="times_h must have shape"):
        analysis(xb, grid, times[:-1], s, sea=sea)
    with pytest.raises(ValueError, match="times_h must be finite and strictly increasing"):
        analysis(xb, grid, times[::-1].copy(), s, sea=sea)
    with pytest.raises(ValueError, match="xb has NaN"):
        analysis(xb, grid, times, s, sea=np.ones(grid.shape, dtype=bool))
    with pytest.raises(ValueError, match="sea must have"):
        analysis(xb, grid, times, s, sea=sea[:-1])
    bad = s.copy()
    bad["time_h"][2] += 3.0
    with pytest.raises(ValueError, match=r"samples\['time_h'\]\[2\]"):
        analysis(xb, grid, times, bad, sea=sea)
    bad = s.copy()
    bad["frame"][1] = 4
    with pytest.raises(ValueError, match=r"samples\['frame'\]\[1\]"):
        analysis(xb, grid, times, bad, sea=sea)
    bad = s.copy()
    bad["x"][3] = 7.5
    with pytest.raises(ValueError, match=r"samples\[3\].*outside the grid"):
        analysis(xb, grid, times, bad, sea=sea)
    other = Grid.from_box(124.05, 124.85, 16.0, 16.7, 0.1)  # same shape, shifted half a cell
    with pytest.raises(ValueError, match="different grids"):
        analysis(xb, other, times, s, sea=sea)
    bad = make_samples(grid, times, 0, 6.5, 5.5, 26.0)  # stencil touches land cell (6, 7)
    with pytest.raises(ValueError, match=r"samples\[0\].*land"):
        analysis(xb, grid, times, bad, sea=sea)
    nan = s.copy()
    nan["value"][0] = np.nan
    with pytest.raises(ValueError, match="samples"):
        analysis(xb, grid, times, nan, sea=sea)
    with pytest.raises(ValueError, match="config"):
        analysis(xb, grid, times, s, config={"sigma_b": 0.2}, sea=sea)  # type: ignore[arg-type]


def test_sample_next_to_land_with_zero_weight_there_is_accepted():
    grid, times, xb, sea, _ = small_problem()
    s = make_samples(grid, times, 0, 6.0, 5.0, 26.0)  # cell centre; the (7, 6) corner is land, weight 0
    a = analysis(xb, grid, times, s, sea=sea)
    assert np.isfinite(a.mean[:, sea]).all()


# -- incremental form -------------------------------------------------------------------------------


@pytest.mark.parametrize("localization_km", [None, 60.0])
def test_sequential_drops_sum_to_the_batch_and_final_state_equals_batch(localization_km):
    grid = Grid.from_box(124.0, 125.5, 16.0, 17.5, 0.1)  # 15 x 15
    times = np.arange(6) * 6.0
    rng = np.random.default_rng(11)
    xb = 26 + 0.2 * rng.standard_normal((6, *grid.shape))
    truth = xb + 0.2 * rng.standard_normal((6, *grid.shape))
    m = 18
    s = make_samples(grid, times, np.repeat(np.arange(6), 3), rng.uniform(0, 14, m), rng.uniform(0, 14, m),
                     26 + 0.3 * rng.standard_normal(m))
    cfg = AssimilationConfig(localization_km=localization_km, correlation="soar")
    batch = analysis(xb, grid, times, s, cfg)
    seq = SequentialAnalysis(grid, times, xb, cfg, truth=truth)
    var_drops, rmse_drops = [], []
    for step in range(6):  # three vessels' samples per step, then one more single-sample step
        out = seq.add(s[3 * step : 3 * step + 3])
        var_drops.append(out["variance_drop"])
        rmse_drops.append(out["rmse_drop"])
    assert all(v > 0 for v in var_drops)
    assert sum(var_drops) == pytest.approx(batch.prior_trace - batch.posterior_trace, rel=1e-10)
    assert seq.posterior_trace == pytest.approx(batch.posterior_trace, rel=1e-10)
    np.testing.assert_allclose(seq.mean, batch.mean, rtol=0, atol=1e-8)
    rmse_b = float(np.sqrt(np.mean((xb - truth) ** 2)))
    rmse_a = float(np.sqrt(np.mean((batch.mean - truth) ** 2)))
    assert sum(rmse_drops) == pytest.approx(rmse_b - rmse_a, abs=1e-10)
    assert seq.analysis_rmse == pytest.approx(rmse_a, abs=1e-10)
    snap = seq.analysis()
    assert snap.variance is not None and batch.variance is not None
    np.testing.assert_allclose(snap.variance, batch.variance, rtol=0, atol=1e-10)
    assert snap.dfs == pytest.approx(batch.dfs, rel=1e-10)
    np.testing.assert_allclose(snap.innovation, batch.innovation, atol=1e-12)
    np.testing.assert_allclose(snap.residual, batch.residual, atol=1e-10)


@pytest.mark.parametrize("localization_km", [None, 45.0])
def test_sequential_posterior_variance_at_cells_equals_the_batch_field(localization_km):
    grid, times, xb, sea, s = small_problem(seed=6, m=8)
    cfg = AssimilationConfig(localization_km=localization_km)
    space = StateSpace(grid, sea)
    seq = SequentialAnalysis(grid, times, xb, cfg, sea=sea)
    cells = np.array([5, 0, space.n_cells - 1, 5, 20])
    np.testing.assert_allclose(seq.posterior_variance(2, cells), cfg.sigma_b**2, rtol=1e-14)
    seq.add(s[:3])
    seq.add(s[3:])
    full = analysis(xb, grid, times, s, cfg, sea=sea)
    for frame in range(times.size):
        want = full.variance[frame].reshape(-1)[space.cells[cells]]
        np.testing.assert_allclose(seq.posterior_variance(frame, cells), want, rtol=1e-9, atol=1e-14)
    with pytest.raises(ValueError, match=r"frame must be an int in \[0, 3\]"):
        seq.posterior_variance(4, cells)
    with pytest.raises(ValueError, match="cells must be sea-state positions"):
        seq.posterior_variance(0, np.array([space.n_cells]))


def test_sequential_without_truth_gives_the_same_mean_and_no_rmse():
    grid, times, xb, sea, s = small_problem(m=6)
    seq = SequentialAnalysis(grid, times, xb, sea=sea)
    for i in range(6):
        assert set(seq.add(s[i : i + 1])) == {"variance_drop", "variance_drops"}
    np.testing.assert_allclose(seq.mean, analysis(xb, grid, times, s, sea=sea).mean, atol=1e-10)
    with pytest.raises(ValueError, match="truth"):
        _ = seq.analysis_rmse


def test_redundant_samples_earn_little():
    grid = Grid.from_box(124.0, 129.0, 16.0, 21.0, 0.1)
    times = np.arange(21) * 6.0
    xb = np.full((21, *grid.shape), 26.0)
    first = make_samples(grid, times, 4, 10.0, 10.0, 26.3)
    seq = SequentialAnalysis(grid, times, xb)
    fresh = seq.add(first)["variance_drop"]
    repeat = seq.add(first)["variance_drop"]
    near = seq.add(make_samples(grid, times, 5, 11.0, 10.0, 26.3))["variance_drop"]
    # Same row (cells of the same size in km), as far from the edge, 300 km from the others.
    far = seq.add(make_samples(grid, times, 4, 39.0, 10.0, 26.3))["variance_drop"]
    # A repeat only halves the observation error at an already observed point.
    assert repeat < 0.1 * fresh
    assert repeat < near < fresh
    assert far == pytest.approx(fresh, rel=1e-3)


def test_sequential_bad_inputs():
    grid, times, xb, sea, s = small_problem()
    with pytest.raises(ValueError, match="truth must have"):
        SequentialAnalysis(grid, times, xb, sea=sea, truth=xb[:-1])
    with pytest.raises(ValueError, match="truth has NaN"):
        SequentialAnalysis(grid, times, xb, sea=sea, truth=np.where(np.isfinite(xb), np.nan, 0.0))
    seq = SequentialAnalysis(grid, times, xb, sea=sea)
    with pytest.raises(ValueError, match="samples is empty"):
        seq.add(s[:0])
    with pytest.raises(ValueError, match="no samples added"):
        seq.analysis()
    assert seq.n_obs == 0 and seq.trace_ratio == 1.0


@pytest.mark.parametrize("localization_km", [None, 50.0])
def test_candidate_drops_equal_adding_each_candidate_alone(localization_km):
    import copy

    grid, times, xb, sea, s = small_problem(m=9)
    seq = SequentialAnalysis(grid, times, xb, AssimilationConfig(localization_km=localization_km), sea=sea)
    first = seq.add(s[:1])["variance_drop"]
    seq.add(s[1:4])
    candidates = np.concatenate([s[4:], s[:1]])  # the last one repeats a sample already in
    before = seq.posterior_trace
    drops = seq.candidate_variance_drops(candidates)
    assert seq.n_obs == 4 and seq.posterior_trace == before  # nothing was added
    for j in range(candidates.size):
        trial = copy.deepcopy(seq)
        assert drops[j] == pytest.approx(trial.add(candidates[j : j + 1])["variance_drop"], rel=1e-10)
    assert drops[-1] < 0.5 * first  # a repeat is worth less than half of what it was worth first


@pytest.mark.parametrize("localization_km", [None, 50.0])
@pytest.mark.parametrize("first", [0, 2])
def test_candidate_set_drops_equal_adding_each_set_alone(localization_km, first, monkeypatch):
    """One call scores many sets: each equals add() of that set on a copy, whatever the sets share."""
    import copy

    from sb3_ocean.assimilation import sequential

    grid, times, xb, sea, s = small_problem(m=10)
    seq = SequentialAnalysis(grid, times, xb, AssimilationConfig(localization_km=localization_km), sea=sea)
    if first:
        seq.add(s[:first])
    # Shared samples, a repeated set, a sample twice in one set and one already assimilated.
    sets = np.stack([s[[2, 3, 4]], s[[5, 3, 6]], s[[2, 3, 4]], s[[7, 7, 8]], s[[0, 9, 5]]])
    before = seq.posterior_trace
    drops = seq.candidate_set_variance_drops(sets)
    assert drops.shape == (5,) and seq.n_obs == first and seq.posterior_trace == before
    for b, row in enumerate(sets):
        assert drops[b] == pytest.approx(copy.deepcopy(seq).add(row)["variance_drop"], rel=1e-10)
    assert drops[0] == drops[2]
    np.testing.assert_allclose(
        seq.candidate_set_variance_drops(sets[:, :1]), seq.candidate_variance_drops(sets[:, 0]), rtol=1e-10
    )
    monkeypatch.setattr(sequential, "SET_BATCH_SAMPLES", 7)  # batches of two sets
    np.testing.assert_allclose(seq.candidate_set_variance_drops(sets), drops, rtol=1e-12)
    monkeypatch.setattr(sequential, "SET_BATCH_BYTES", 1)  # a large grid's bound: one set a batch
    np.testing.assert_allclose(seq.candidate_set_variance_drops(sets), drops, rtol=1e-12)
    with pytest.raises(ValueError, match=r"samples must be sample sets of shape \(B, k\)"):
        seq.candidate_set_variance_drops(sets[0])


def test_per_sample_variance_drops_equal_adding_one_at_a_time():
    import copy

    grid, times, xb, sea, s = small_problem(m=9)
    joint = SequentialAnalysis(grid, times, xb, AssimilationConfig(), sea=sea)
    joint.add(s[:2])
    one_by_one = copy.deepcopy(joint)
    out = joint.add(s[2:6])
    assert out["variance_drops"].shape == (4,)
    assert out["variance_drops"].sum() == pytest.approx(out["variance_drop"], rel=1e-12)
    for j in range(2, 6):
        alone = one_by_one.add(s[j : j + 1])["variance_drop"]
        assert out["variance_drops"][j - 2] == pytest.approx(alone, rel=1e-9)


def test_numerics_run_with_one_blas_thread_and_restore_the_callers_setting():
    from threadpoolctl import ThreadpoolController, threadpool_limits

    from sb3_ocean.assimilation.threads import single_blas_thread

    controller = ThreadpoolController()
    seen: list[int] = []

    @single_blas_thread
    def inside() -> None:
        seen.extend(info["num_threads"] for info in controller.select(user_api="blas").info())

    with threadpool_limits(2, user_api="blas"):
        before = [info["num_threads"] for info in controller.select(user_api="blas").info()]
        inside()
        after = [info["num_threads"] for info in controller.select(user_api="blas").info()]
    assert seen and set(seen) == {1}
    assert after == before

    @single_blas_thread
    def failing() -> None:
        raise RuntimeError("inside")

    with threadpool_limits(2, user_api="blas"):
        with pytest.raises(RuntimeError, match="inside"):
            failing()
        assert [info["num_threads"] for info in controller.select(user_api="blas").info()] == before

