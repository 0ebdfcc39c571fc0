"""Ensemble and hybrid background covariances, the flow twin and its members."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from sb3_ocean.assimilation import AssimilationConfig, analysis, assimilate
from sb3_ocean.assimilation.config import twin_assimilation_config
from sb3_ocean.assimilation.covariance import (
    StateSpace,
    chord_distance_km,
    spatial_correlation,
    time_correlation,
)
from sb3_ocean.assimilation.ensemble import (
    EnsembleCovariance,
    displacement_members,
    member_seed,
    scenario_ensemble,
)
from sb3_ocean.assimilation.ensemble_sequential import EnsembleSequentialAnalysis
from sb3_ocean.assimilation.localization import gaspari_cohn
from sb3_ocean.ocean.generator import GeneratorConfig, generate_scenario, scenario_seed, simulate
from sb3_ocean.ocean.grid import bilinear_weights
from sb3_ocean.ocean.preprocessing import interpolate_frames
from sb3_ocean.ocean.samples import empty_samples

SMALL = GeneratorConfig(lon_min=124.0, lon_max=127.0, lat_min=16.0, lat_max=19.0, resolution=0.25)


def _samples(scenario, xy_frames, rng):
    grid = scenario.grid
    out = empty_samples(len(xy_frames))
    for i, (x, y, f) in enumerate(xy_frames):
        lon, lat = grid.xy_to_lonlat(np.array([x]), np.array([y]))
        cells, w = bilinear_weights(grid, np.array([x]), np.array([y]))
        value = float((scenario.truth[f].reshape(-1)[cells] * w).sum()) + rng.normal(0, 0.1)
        out[i] = (0, f, scenario.truth_times_h[f], lon[0], lat[0], x, y, value, 0.0)
    return out


def _dense_b(scenario, config, members):
    """The hybrid B as a dense (T P, T P) matrix, straight from its definition."""
    space = StateSpace(scenario.grid, scenario.sea)
    xyz = space.xyz_km[space.cells]
    d = chord_distance_km(xyz, xyz)
    ct = time_correlation(scenario.truth_times_h, config)
    cs = spatial_correlation(d, config)
    if config.localization_km is not None:
        cs = cs * gaspari_cohn(d, config.localization_km)
    b_static = config.sigma_b**2 * np.kron(ct, cs)
    assert space.sea.all()  # the generator's box is all sea: the state is every cell, frame-major
    state = members.reshape(members.shape[0], -1)
    x = state - state.mean(axis=0)
    sample = x.T @ x / (members.shape[0] - 1)
    rho = np.kron(np.ones_like(ct), gaspari_cohn(d, config.ensemble_localization_km))
    return config.static_share * b_static + config.ensemble_weight * sample * rho


@pytest.fixture(scope="module")
def small_case():
    scenario = generate_scenario("winter", scenario_seed("eval", "winter", 1), SMALL)
    config = AssimilationConfig(
        covariance="hybrid",
        sigma_b=0.15,
        length_scale_km=120.0,
        n_members=12,
        ensemble_localization_km=300.0,
        static_weight=0.7,
        ensemble_weight=1.3,
        lattice_stride=1,
    )
    members = displacement_members(scenario.background, scenario.grid, config, seed=5)
    on_truth = np.stack(
        [interpolate_frames(m, scenario.background_times_h, scenario.truth_times_h) for m in members]
    )
    rng = np.random.default_rng(0)
    samples = _samples(
        scenario, [(2.3, 3.1, 0), (5.5, 6.2, 4), (8.0, 2.7, 9), (3.3, 9.4, 15), (6.1, 6.0, 20)], rng
    )
    return scenario, config, on_truth, samples


@pytest.mark.parametrize(
    "localization_km, block, cached",
    [(None, 32, True), (None, 7, True), (None, 32, False), (200.0, 1000, False)],
)
def test_hybrid_analysis_equals_dense_formula(small_case, localization_km, block, cached, monkeypatch):
    """Whatever block of cells the columns of B H^T are built in (the box has 144 cells), with the
    static columns gathered from the cached cell correlation or built directly."""
    from sb3_ocean.assimilation import covariance, oi

    monkeypatch.setattr(oi, "ANALYSIS_CELL_BLOCK", block)
    if not cached:
        monkeypatch.setattr(covariance, "CELL_CORRELATION_BYTES", 0)
    scenario, config, members, samples = small_case
    config = dataclasses.replace(config, localization_km=localization_km)
    xb = interpolate_frames(scenario.background, scenario.background_times_h, scenario.truth_times_h)
    got = analysis(xb, scenario.grid, scenario.truth_times_h, samples, config, ensemble=members)
    B = _dense_b(scenario, config, members)
    space = StateSpace(scenario.grid, scenario.sea)
    T, P = xb.shape[0], space.n_cells
    H = np.zeros((samples.size, T * P))
    cells, w = bilinear_weights(scenario.grid, samples["x"], samples["y"])
    for j in range(samples.size):
        H[j, samples["frame"][j] * P + space.state_index[cells[j]]] += w[j]
    S = H @ B @ H.T + config.obs_error_std**2 * np.eye(samples.size)
    K = B @ H.T @ np.linalg.inv(S)
    xa = xb.reshape(-1) + K @ (samples["value"] - H @ xb.reshape(-1))
    Pa = B - K @ H @ B
    np.testing.assert_allclose(got.mean.reshape(-1), xa, atol=1e-10)
    np.testing.assert_allclose(got.variance.reshape(-1), np.diag(Pa), atol=1e-10)
    assert got.prior_trace == pytest.approx(np.trace(B), rel=1e-12)
    assert got.posterior_trace == pytest.approx(np.trace(Pa), rel=1e-10)
    # Without the variance field tr(Pa) comes from the columns' Gram matrix: the same value.
    trace_only = analysis(
        xb, scenario.grid, scenario.truth_times_h, samples, config, ensemble=members, compute_variance=False
    )
    assert trace_only.variance is None
    assert trace_only.posterior_trace == pytest.approx(np.trace(Pa), rel=1e-10)
    np.testing.assert_array_equal(trace_only.mean, got.mean)


def test_hybrid_analysis_of_a_fleet_equals_the_whole_state_columns(small_case):
    """105 samples (5 vessels x 21 frames): the blocked analysis equals B H^T built over the whole
    state at once, as (T P, m) columns, in mean, tr(Pa), DFS and variance."""
    from sb3_ocean.assimilation.covariance import covariance_columns
    from sb3_ocean.assimilation.oi import prepare_observations

    scenario, config, members, _ = small_case
    rng = np.random.default_rng(3)
    track = [(x, y, f) for x, y in rng.uniform(0.5, 9.5, (5, 2)) for f in range(21)]
    samples = _samples(scenario, [(x + 0.05 * f, y, f) for x, y, f in track], rng)
    xb = interpolate_frames(scenario.background, scenario.background_times_h, scenario.truth_times_h)
    got = analysis(xb, scenario.grid, scenario.truth_times_h, samples, config, ensemble=members)
    space = StateSpace(scenario.grid, scenario.sea)
    ens = EnsembleCovariance(space, members, config)
    obs = prepare_observations(samples, scenario.grid, scenario.truth_times_h, space)
    v = ens.stencil_values(obs.frame, obs.state_index)
    ws, we = config.static_share, config.ensemble_weight
    G = covariance_columns(space, obs.cells, obs.weights, config)  # (P, m)
    ct = ws * config.sigma_b**2 * time_correlation(scenario.truth_times_h, config)[:, obs.frame]
    cols = we * ens.columns(ens.coefficients(v, obs.state_index, obs.weights)) + ct[:, None, :] * G[None]
    S = we * ens.hbh(v, obs.state_index, obs.weights, v, obs.state_index, obs.weights)
    S = S + ct[obs.frame] * obs.spatial_rows(G) + config.obs_error_std**2 * np.eye(obs.n_obs)
    S_inv = np.linalg.inv(0.5 * (S + S.T))
    xb_state = space.to_state(xb)
    mean = xb_state + cols @ (S_inv @ (obs.value - obs.apply(xb_state)))
    flat = cols.reshape(-1, obs.n_obs)
    prior = we * ens.variance + ws * config.sigma_b**2
    variance = prior - np.einsum("ij,ij->i", flat @ S_inv, flat).reshape(prior.shape)
    np.testing.assert_allclose(space.to_state(got.mean), mean, rtol=0, atol=1e-12)
    np.testing.assert_allclose(space.to_state(got.variance), variance, rtol=1e-12, atol=1e-15)
    trace = prior.sum() - np.sum(S_inv * (flat.T @ flat))
    assert got.posterior_trace == pytest.approx(trace, rel=1e-12)
    trace_only = analysis(xb, scenario.grid, scenario.truth_times_h, samples, config, ensemble=members,
                          compute_variance=False)
    assert trace_only.posterior_trace == pytest.approx(trace, rel=1e-12)
    np.testing.assert_array_equal(trace_only.mean, got.mean)
    assert got.dfs == pytest.approx(obs.n_obs - config.obs_error_std**2 * np.trace(S_inv), rel=1e-12)


def test_cell_correlation_is_the_static_correlation_between_sea_cells(small_case, monkeypatch):
    from sb3_ocean.assimilation import covariance
    from sb3_ocean.assimilation.covariance import cell_correlation

    scenario, config, _, _ = small_case
    space = StateSpace(scenario.grid, scenario.sea)
    xyz = space.xyz_km[space.cells]
    rho = cell_correlation(space, config)
    np.testing.assert_allclose(rho, spatial_correlation(chord_distance_km(xyz, xyz), config), rtol=1e-12)
    assert cell_correlation(space, config) is rho and not rho.flags.writeable
    assert cell_correlation(space, dataclasses.replace(config, localization_km=200.0)) is None
    monkeypatch.setattr(covariance, "CELL_CORRELATION_BYTES", 8 * space.n_cells**2 - 1)
    assert cell_correlation(space, dataclasses.replace(config, length_scale_km=90.0)) is None


def test_ensemble_only_equals_dense_formula(small_case):
    scenario, config, members, samples = small_case
    config = AssimilationConfig(
        covariance="ensemble", n_members=12, ensemble_localization_km=300.0, lattice_stride=1
    )
    xb = interpolate_frames(scenario.background, scenario.background_times_h, scenario.truth_times_h)
    got = analysis(xb, scenario.grid, scenario.truth_times_h, samples, config, ensemble=members)
    B = _dense_b(scenario, config, members)
    assert got.prior_trace == pytest.approx(np.trace(B), rel=1e-12)
    static = analysis(xb, scenario.grid, scenario.truth_times_h, samples, AssimilationConfig())
    assert not np.allclose(got.mean, static.mean)


def test_sequential_exact_on_full_lattice(small_case):
    scenario, config, members, samples = small_case
    ens = EnsembleCovariance(StateSpace(scenario.grid, scenario.sea), members, config)
    seq = EnsembleSequentialAnalysis(scenario, config, ensemble=ens, with_truth=True)
    cand = seq.candidate_variance_drops(samples[:3])
    drops = []
    for j in range(samples.size):
        if j < 3:
            single = EnsembleSequentialAnalysis(scenario, config, ensemble=ens).add(samples[j : j + 1])
            assert single["variance_drop"] == pytest.approx(cand[j], rel=1e-9)
        drops.append(seq.add(samples[j : j + 1])["variance_drop"])
    xb = interpolate_frames(scenario.background, scenario.background_times_h, scenario.truth_times_h)
    full = analysis(xb, scenario.grid, scenario.truth_times_h, samples, config, ensemble=members)
    assert seq.posterior_trace == pytest.approx(full.posterior_trace, rel=1e-9)
    sea = scenario.sea
    rmse = float(np.sqrt(np.mean((full.mean[:, sea] - scenario.truth[:, sea]) ** 2)))
    assert seq.analysis_rmse == pytest.approx(rmse, rel=1e-9)
    both = EnsembleSequentialAnalysis(scenario, config, ensemble=ens).add(samples)
    assert both["variance_drop"] == pytest.approx(sum(drops), rel=1e-9)
    np.testing.assert_allclose(both["variance_drops"], drops, rtol=1e-9)


@pytest.mark.parametrize(
    "covariance, localization_km, stride, cached",
    [("hybrid", None, 2, True), ("hybrid", None, 2, False), ("hybrid", 200.0, 1, False),
     ("ensemble", None, 3, True)],
)
def test_candidate_set_drops_equal_adding_each_set_alone(small_case, covariance, localization_km, stride,
                                                         cached, monkeypatch):
    """The population form of the incremental analysis: each set's drop equals add() on a copy."""
    import copy

    from sb3_ocean.assimilation import covariance as covariance_module
    from sb3_ocean.assimilation import ensemble_sequential as ensemble
    from sb3_ocean.assimilation import sequential

    if not cached:
        monkeypatch.setattr(covariance_module, "CELL_CORRELATION_BYTES", 0)

    scenario, config, members, samples = small_case
    config = dataclasses.replace(config, covariance=covariance, localization_km=localization_km,
                                 lattice_stride=stride)
    ens = EnsembleCovariance(StateSpace(scenario.grid, scenario.sea), members, config)
    more = _samples(scenario, [(4.2, 2.2, 3), (7.5, 8.1, 11), (1.4, 6.6, 17)], np.random.default_rng(1))
    pool = np.concatenate([samples, more])  # 8 samples
    sets = np.stack([pool[[1, 2, 5]], pool[[6, 2, 7]], pool[[1, 2, 5]], pool[[3, 3, 4]], pool[[0, 7, 6]]])
    for taken in (0, 2):
        seq = EnsembleSequentialAnalysis(scenario, config, ensemble=ens)
        if taken:
            seq.add(samples[[0, 4]])
        before = seq.posterior_trace
        monkeypatch.setattr(ensemble, "LATTICE_CELL_BLOCK", 32)
        drops = seq.candidate_set_variance_drops(sets)
        assert seq.n_obs == taken and seq.posterior_trace == before
        for b, row in enumerate(sets):
            assert drops[b] == pytest.approx(copy.deepcopy(seq).add(row)["variance_drop"], rel=1e-9)
        assert drops[0] == drops[2]
        # Blocks of lattice cells and batches of sets change nothing but the rounding.
        monkeypatch.setattr(ensemble, "LATTICE_CELL_BLOCK", 5)
        monkeypatch.setattr(sequential, "SET_BATCH_SAMPLES", 6)
        np.testing.assert_allclose(seq.candidate_set_variance_drops(sets), drops, rtol=1e-12)
        monkeypatch.setattr(ensemble, "LATTICE_CELL_BLOCK", 32)
        monkeypatch.setattr(sequential, "SET_BATCH_SAMPLES", 512)


@pytest.mark.parametrize("localization_km", [None, 200.0])
def test_posterior_variance_at_cells_equals_the_batch_field(small_case, localization_km):
    """Exact at any cells (off the verification lattice too), in any order, duplicates included."""
    scenario, config, members, samples = small_case
    config = dataclasses.replace(config, lattice_stride=3, localization_km=localization_km)
    ens = EnsembleCovariance(StateSpace(scenario.grid, scenario.sea), members, config)
    seq = EnsembleSequentialAnalysis(scenario, config, ensemble=ens)
    cells = np.array([17, 3, 140, 3, 0, 99, 143])
    prior = config.ensemble_weight * ens.variance + config.static_share * config.sigma_b**2
    np.testing.assert_allclose(seq.posterior_variance(4, cells), prior[4, cells], rtol=1e-12)
    seq.add(samples[:2])
    seq.add(samples[2:])
    xb = interpolate_frames(scenario.background, scenario.background_times_h, scenario.truth_times_h)
    full = analysis(xb, scenario.grid, scenario.truth_times_h, samples, config, ensemble=members)
    for frame in (0, 4, 20):
        want = full.variance[frame].reshape(-1)[cells]  # all-sea box: state positions are grid cells
        np.testing.assert_allclose(seq.posterior_variance(frame, cells), want, rtol=1e-9, atol=1e-14)
        assert np.all(seq.posterior_variance(frame, cells) <= prior[frame, cells] + 1e-15)
    with pytest.raises(ValueError, match="frame must be an int in"):
        seq.posterior_variance(scenario.truth_times_h.size, cells)
    with pytest.raises(ValueError, match="cells must be sea-state positions"):
        seq.posterior_variance(0, np.array([-1]))


def test_members_come_from_the_background_not_the_truth():
    config = twin_assimilation_config(SMALL, "winter")
    a = generate_scenario("winter", 11, SMALL)
    first = displacement_members(a.background, a.grid, config, seed=3)
    again = displacement_members(a.background, a.grid, config, seed=3)
    np.testing.assert_array_equal(first, again)
    assert first.shape == (config.n_members, 11, *a.grid.shape)
    # Another truth with the same background gives the same members: they never see the truth.
    import dataclasses

    b = dataclasses.replace(a, truth=a.truth + 1.0)
    np.testing.assert_array_equal(displacement_members(b.background, b.grid, config, seed=3), first)
    # The members' spread follows the forecast's gradients (flow-dependent), not a constant.
    spread = first.std(axis=0).mean(axis=0)
    gy, gx = np.gradient(a.background.mean(axis=0))
    assert np.corrcoef(spread.ravel(), np.hypot(gx, gy).ravel())[0, 1] > 0.5


def test_truth_is_the_same_for_every_twin_and_error_setting():
    base = simulate("spring", 21, GeneratorConfig(twin="homogeneous")).scenario
    for cfg in (
        GeneratorConfig(twin="paper"),
        GeneratorConfig(twin="fronts"),
        GeneratorConfig(twin="paper", displacement_km=3.0, background_error_std=0.05),
    ):
        other = simulate("spring", 21, cfg).scenario
        np.testing.assert_array_equal(other.truth, base.truth)
        assert not np.array_equal(other.background, base.background)


def test_flow_twin_errors_follow_the_gradients():
    corr = []
    for i in range(6):
        s = generate_scenario("winter", scenario_seed("eval", "winter", i), GeneratorConfig(twin="fronts"))
        err = np.abs(s.background - s.truth[::2])
        gy, gx = np.gradient(s.background, axis=(1, 2))
        corr.append(np.corrcoef(err.ravel(), np.hypot(gx, gy).ravel())[0, 1])
    assert np.mean(corr) > 0.2
    homo = generate_scenario(
        "winter", scenario_seed("eval", "winter", 0), GeneratorConfig(twin="homogeneous")
    )
    err = np.abs(homo.background - homo.truth[::2])
    gy, gx = np.gradient(homo.background, axis=(1, 2))
    assert abs(np.corrcoef(err.ravel(), np.hypot(gx, gy).ravel())[0, 1]) < 0.1


@pytest.mark.parametrize(
    "season, min_corr", [("winter", 0.15), ("spring", 0.1), ("summer", 0.08), ("autumn", 0.15)]
)
def test_paper_twin_is_calibrated_per_season(season, min_corr):
    # The paper preset's calibration (docs/ocean.md): RMSE_raw near the paper's 0.217 K over the truth
    # frames, errors that follow the forecast's gradients (summer's fields have no mean gradient, so
    # only weakly there). Over 60 held-out scenarios the correlation is 0.20-0.22 (summer 0.12); over
    # these 12 its standard error is about 0.035 and the RMSE's about 0.007 K, hence the margins. The
    # homogeneous twin's correlation is about 0.
    rmse, corr = [], []
    for i in range(12):
        s = generate_scenario(season, scenario_seed("eval", season, i), GeneratorConfig(twin="paper"))
        xb = interpolate_frames(s.background, s.background_times_h, s.truth_times_h)
        err = np.abs(xb - s.truth)[:, s.sea]
        gy, gx = np.gradient(xb, axis=(1, 2))
        rmse.append(np.sqrt(np.mean(err**2)))
        corr.append(np.corrcoef(err.ravel(), np.hypot(gx, gy)[:, s.sea].ravel())[0, 1])
    assert 0.197 <= np.mean(rmse) <= 0.237, (season, np.mean(rmse))
    assert np.mean(corr) >= min_corr, (season, np.mean(corr))


@pytest.mark.parametrize("twin", ["fronts", "homogeneous"])
def test_incremental_analyses_run_under_one_blas_thread(monkeypatch, twin):
    # The per-step analyses (rewards, information features, greedy planners) are the hot loop: with
    # two OpenBLAS threads on the shared 2-core machine their products took twice as long. Inside
    # add() and candidate_variance_drops() BLAS must run one thread, whatever the caller set.
    import scipy.linalg
    from threadpoolctl import ThreadpoolController, threadpool_limits

    from sb3_ocean.assimilation.ensemble_sequential import sequential_analysis

    controller = ThreadpoolController()
    seen: list[int] = []
    real = scipy.linalg.solve_triangular

    def recording(*args, **kwargs):
        seen.extend(info["num_threads"] for info in controller.select(user_api="blas").info())
        return real(*args, **kwargs)

    monkeypatch.setattr(scipy.linalg, "solve_triangular", recording)
    gen = GeneratorConfig(twin=twin)
    s = generate_scenario("winter", scenario_seed("eval", "winter", 0), gen)
    seq = sequential_analysis(s, twin_assimilation_config(gen, "winter"))
    samples = _samples(s, [(10, 10, 0), (12, 11, 1), (14, 12, 2)], np.random.default_rng(0))
    with threadpool_limits(2, user_api="blas"):
        seq.add(samples[:2])
        seq.candidate_variance_drops(samples[2:])
        seq.add(samples[2:])
        outside = [info["num_threads"] for info in controller.select(user_api="blas").info()]
    assert seen and set(seen) == {1}, seen
    assert set(outside) == {2}


def test_ensemble_b_beats_static_b_under_the_flow_twin():
    gen = GeneratorConfig(twin="fronts")
    hybrid = twin_assimilation_config(gen, "winter")
    static = AssimilationConfig(sigma_b=0.2, length_scale_km=40.0)
    rng = np.random.default_rng(1)
    gains = []
    for i in range(8):
        s = generate_scenario("winter", scenario_seed("eval", "winter", i), gen)
        pts = [(2 + (k * 7) % 46, 2 + (k * 11) % 46, k) for k in range(21)]
        samples = _samples(s, pts, rng)
        gains.append(
            assimilate(s, samples, static).analysis_rmse - assimilate(s, samples, hybrid).analysis_rmse
        )
    # Paired over the same samples: the flow-dependent B wins on average and in most scenarios.
    assert np.mean(gains) > 0 and sum(g > 0 for g in gains) >= 6, gains


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"covariance": "flowy"}, "covariance"),
        ({"n_members": 1}, "n_members"),
        ({"ensemble_localization_km": 0.0}, "ensemble_localization_km"),
        ({"member_displacement_km": -1.0}, "member_displacement_km"),
        ({"member_displacement_length_km": 0.0}, "member_displacement_length_km"),
        ({"static_weight": -0.5}, "static_weight"),
        ({"lattice_stride": 0}, "lattice_stride"),
    ],
)
def test_bad_assimilation_config(kwargs, field):
    with pytest.raises(ValueError, match=field):
        AssimilationConfig(**kwargs)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"twin": "weird"}, "twin"),
        ({"displacement_km": -1.0}, "displacement_km"),
        ({"displacement_length_km": 0.0}, "displacement_length_km"),
        ({"twin": "homogeneous", "displacement_km": 5.0}, "displacement_km"),
    ],
)
def test_bad_generator_error_settings(kwargs, field):
    with pytest.raises(ValueError, match=field):
        GeneratorConfig(**kwargs)


def test_bad_user_ensembles(small_case):
    scenario, config, members, samples = small_case
    xb = interpolate_frames(scenario.background, scenario.background_times_h, scenario.truth_times_h)
    args = (xb, scenario.grid, scenario.truth_times_h, samples, config)
    with pytest.raises(ValueError, match="at least 2 members"):
        analysis(*args, ensemble=members[:1])
    with pytest.raises(ValueError, match="shape"):
        analysis(*args, ensemble=members[:, :5])
    bad = members.copy()
    bad[0, 3, 2, 2] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        analysis(*args, ensemble=bad)
    with pytest.raises(ValueError, match="ensemble must be given"):
        analysis(*args)
    with pytest.raises(ValueError, match="static"):
        assimilate(scenario, samples, AssimilationConfig(), ensemble=scenario.background[None].repeat(3, 0))


def test_scenario_ensemble_is_cached():
    s = generate_scenario("winter", 3, SMALL)
    config = twin_assimilation_config(SMALL, "winter")
    assert scenario_ensemble(s, config) is scenario_ensemble(s, config)


def test_the_member_cache_is_bounded_by_bytes_and_drops_the_least_recently_used(monkeypatch):
    from sb3_ocean.assimilation import ensemble as ensemble_module

    config = twin_assimilation_config(SMALL, "winter")
    monkeypatch.setattr(ensemble_module, "_member_cache", type(ensemble_module._member_cache)())
    scenarios = [generate_scenario("winter", seed, SMALL) for seed in range(4)]
    first = scenario_ensemble(scenarios[0], config)
    size = first.nbytes
    assert size >= first.x.nbytes > 0
    # room for three: the fourth drops the least recently used, which is the second once the first is read
    monkeypatch.setattr(ensemble_module, "MEMBER_CACHE_BYTES", 3 * size)
    held = [first] + [scenario_ensemble(s, config) for s in scenarios[1:3]]
    assert scenario_ensemble(scenarios[0], config) is held[0]  # a hit moves it to the end
    scenario_ensemble(scenarios[3], config)
    assert len(ensemble_module._member_cache) == 3
    assert scenario_ensemble(scenarios[0], config) is held[0]
    assert scenario_ensemble(scenarios[2], config) is held[2]
    assert scenario_ensemble(scenarios[1], config) is not held[1]  # drawn again: equal, not the same
    np.testing.assert_array_equal(scenario_ensemble(scenarios[1], config).x, held[1].x)
    # a budget below one ensemble still keeps the newest
    monkeypatch.setattr(ensemble_module, "MEMBER_CACHE_BYTES", 1)
    newest = scenario_ensemble(scenarios[3], config)
    assert list(ensemble_module._member_cache.values()) == [newest]


def test_the_default_member_cache_holds_a_training_pool_and_its_validation_scenarios():
    # The recipe trains on 64 scenarios and validates on 10; the paper's 50 x 50 x 21 window with 40
    # members holds 16.8 MB of anomalies and 0.65 MB at the lattice (the lattice taper is shared).
    from sb3_ocean.assimilation.ensemble import MEMBER_CACHE_BYTES

    per_ensemble = 2500 * 21 * 40 * 8 + 289 * 7 * 40 * 8
    assert MEMBER_CACHE_BYTES // per_ensemble >= 64 + 10


def test_ensembles_on_one_grid_share_the_lattice_taper():
    config = twin_assimilation_config(SMALL, "winter")
    a = scenario_ensemble(generate_scenario("winter", 11, SMALL), config)
    b = scenario_ensemble(generate_scenario("winter", 12, SMALL), config)
    assert a is not b
    assert a.lattice(2)[2] is b.lattice(2)[2]
    np.testing.assert_array_equal(a.lattice(2)[2], a.rho[a.lattice(2)[1]])


def test_the_member_cache_tells_windows_with_the_same_background_apart():
    # The members depend on the grid's position (km per cell, taper) and on both time axes, not
    # only on the background's values and seed: a cached ensemble is never handed to another window.
    s = generate_scenario("winter", 3, SMALL)
    config = twin_assimilation_config(SMALL, "winter")
    ens = scenario_ensemble(s, config)
    # the same background values on 41 three-hourly truth frames
    truth = interpolate_frames(s.truth, s.truth_times_h, np.arange(41) * 3.0)
    finer = dataclasses.replace(s, truth=truth, truth_times_h=np.arange(41) * 3.0)
    assert scenario_ensemble(finer, config).x.shape[0] == 41
    # the same values on a grid of the same shape 40 degrees further north
    north = dataclasses.replace(s.grid, lat=s.grid.lat + 40.0)
    moved = dataclasses.replace(s, grid=north)
    other = scenario_ensemble(moved, config)
    assert other is not ens and not np.array_equal(other.rho, ens.rho)
    # and an ensemble built on one grid is refused for the other
    xb = interpolate_frames(s.background, s.background_times_h, s.truth_times_h)
    samples = _samples(moved, [(2.3, 3.1, 0), (5.5, 6.2, 4)], np.random.default_rng(0))
    with pytest.raises(ValueError, match="another grid"):
        analysis(xb, north, s.truth_times_h, samples, config, sea=s.sea, ensemble=ens)


def test_a_seedless_scenario_draws_its_members_from_its_background():
    # A scenario read from files has no seed: the members are seeded by its background's values.
    s = generate_scenario("winter", 3, SMALL)
    config = twin_assimilation_config(SMALL, "winter")
    assert member_seed(s) == 3
    seedless = dataclasses.replace(s, seed=None)
    again = dataclasses.replace(s, seed=None, background=s.background.copy())
    other = dataclasses.replace(s, seed=None, background=s.background + 0.01)
    assert member_seed(seedless) == member_seed(again) != member_seed(other)
    a, b = scenario_ensemble(seedless, config), scenario_ensemble(again, config)
    np.testing.assert_array_equal(a.variance, b.variance)  # the same file gives the same members
    # and not the seeded scenario's members (another seed), nor those of another background
    assert not np.array_equal(a.variance, scenario_ensemble(s, config).variance)
    assert not np.array_equal(a.variance, scenario_ensemble(other, config).variance)


@pytest.mark.parametrize("reward", ["paper", "assimilation"])
def test_information_features_are_the_candidate_variance_drops(reward):
    from sb3_ocean.assimilation.ensemble_sequential import sequential_analysis
    from sb3_ocean.envs.assimilation_reward import assimilation_config_for, reference_sample
    from sb3_ocean.envs.usv_env import USVSamplingEnv

    env = USVSamplingEnv(
        generator=GeneratorConfig(twin="fronts"), reward=reward, information=True, scenario_pool_size=1
    )
    plain = USVSamplingEnv(generator=GeneratorConfig(twin="fronts"), reward=reward, scenario_pool_size=1)
    obs, _ = env.reset(seed=4)
    other, _ = plain.reset(seed=4)
    assert obs.shape == (other.shape[0] + 7,) and env.observation_space.contains(obs)
    np.testing.assert_array_equal(obs[:-7], other)  # the paper's fields are unchanged, in place
    survey = env.unwrapped.survey
    seq = sequential_analysis(env.unwrapped.scenario, assimilation_config_for(env.unwrapped.config))
    norm = seq.candidate_variance_drops(reference_sample(survey))[0]
    seq.add(survey.tracks)
    for _ in range(5):
        drops = seq.candidate_variance_drops(survey.candidate_samples())
        np.testing.assert_allclose(obs[-7:], np.clip(drops / norm, 0, 1), rtol=1e-6, atol=1e-6)
        unclipped = env.unwrapped._runtime.information.relative_drops(survey)  # before the clip
        np.testing.assert_allclose(unclipped[0], drops / norm, rtol=1e-10)
        assert obs[-7:].max() > 0.05  # informative, not zeros
        obs, *_ = env.step(int(np.argmax(obs[-7:])))
        seq.add(survey.tracks[-1:])


@pytest.mark.parametrize("twin", ["fronts", "homogeneous"])
def test_dict_observation_posterior_std_channel(twin):
    """With information=True the dict patch's fourth channel is the batch analysis's error std of the
    next frame at each patch cell, scaled by the window's mean background std; 0 off the box."""
    from stable_baselines3.common.env_checker import check_env

    from sb3_ocean.assimilation.ensemble_sequential import sequential_analysis
    from sb3_ocean.envs.assimilation_reward import assimilation_config_for
    from sb3_ocean.envs.usv_env import USVSamplingEnv

    env = USVSamplingEnv(
        generator=GeneratorConfig(twin=twin), information=True, observation="dict", scenario_pool_size=1,
        start_cells=((3.0, 40.0),),  # near the west edge: part of the patch lies off the box
    )
    assert env.observation_space["patch"].shape == (4, 37, 37)
    obs, _ = env.reset(seed=2)
    three = USVSamplingEnv(generator=GeneratorConfig(twin=twin), observation="dict", scenario_pool_size=1,
                           start_cells=((3.0, 40.0),))
    np.testing.assert_array_equal(obs["patch"][:3], three.reset(seed=2)[0]["patch"])
    scenario, survey = env.unwrapped.scenario, env.unwrapped.survey
    config = assimilation_config_for(env.unwrapped.config)
    members = scenario_ensemble(scenario, config) if config.uses_ensemble else None
    space = StateSpace(scenario.grid, scenario.sea)
    std_ref = np.sqrt(sequential_analysis(scenario, config).prior_trace / (scenario.n_frames * space.n_cells))
    xb = interpolate_frames(scenario.background, scenario.background_times_h, scenario.truth_times_h)
    ny, nx = scenario.grid.shape
    for _ in range(3):
        obs, *_ = env.step(0)
        full = analysis(xb, scenario.grid, scenario.truth_times_h, survey.tracks, config, ensemble=members)
        x0, y0 = np.rint(survey.pos[0]).astype(int) - 18  # the patch is centred on the vessel's cell
        frame = min(survey.frame + 1, scenario.n_frames - 1)
        want = np.zeros((37, 37))
        for i in range(37):
            for j in range(37):
                y, x = y0 + i, x0 + j
                if 0 <= x < nx and 0 <= y < ny and scenario.sea[y, x]:
                    std = np.sqrt(full.variance[frame, y, x])
                    want[i, j] = np.clip(std / (2 * std_ref), 0, 1) * 255
        got = obs["patch"][3].astype(float)
        assert np.abs(got - want).max() <= 0.5 + 1e-6  # rounding to uint8 only
        assert (got == 0).any() and got.max() > 50  # off-box cells, and informative
    check_env(env, skip_render_check=True)


def test_the_taper_is_built_in_blocks_equal_to_the_whole_and_refused_past_its_memory_bound(monkeypatch):
    from sb3_ocean.assimilation import ensemble as ensemble_module
    from sb3_ocean.assimilation.covariance import StateSpace, chord_distance_km
    from sb3_ocean.assimilation.localization import gaspari_cohn

    s = generate_scenario("winter", 5, SMALL)
    space = StateSpace(s.grid, s.sea)
    monkeypatch.setattr(ensemble_module, "_taper_cache", type(ensemble_module._taper_cache)())
    monkeypatch.setattr(ensemble_module, "_TAPER_BLOCK", 7)  # several blocks and a short last one
    xyz = space.xyz_km[space.cells]
    np.testing.assert_array_equal(
        ensemble_module.taper_matrix(space, 300.0), gaspari_cohn(chord_distance_km(xyz, xyz), 300.0)
    )
    n = space.cells.size
    monkeypatch.setattr(ensemble_module, "MAX_TAPER_BYTES", n * n * 8 - 1)
    with pytest.raises(ValueError, match=f"taper over {n:,} sea cells needs .* coarser resolution"):
        ensemble_module.taper_matrix(space, 250.0)
