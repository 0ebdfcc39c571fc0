"""Timing of the optimal-interpolation analysis and of the incremental reward update.

Run: ``python benchmarks/bench_assimilation.py`` (``--short`` for a quick check, ``--repeat N``).

Cases: one episode's samples on the default 50 x 50 x 21 grid, 21 / 42 / 105 samples
(1, 2, 5 vessels), aim < 20 ms; 100 samples on a 500 x 500 x 21 grid with localization, aim < 1 s; and
the per-step cost of :class:`SequentialAnalysis` (the assimilation reward) over a 5-vessel episode.
Then the same under the ensemble / hybrid B of a flow twin (``--twin``, default ``paper``; aims:
members <= 0.3 s per scenario, a 5-vessel episode's analysis <= 40 ms) on held-out scenarios:
drawing a scenario's members (CPU seconds; the first scenario of a grid also builds the localisation
taper), the batch analysis of 1 / 2 / 5 vessels' samples with the floor of the 5-vessel one (its two
unavoidable matrix products timed alone), and the incremental analysis per step.
BLAS runs on one thread so that figures do not depend on what else the machine runs.
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import time  # noqa: E402
from collections.abc import Callable  # noqa: E402

import numpy as np  # noqa: E402

from sb3_ocean.assimilation import AssimilationConfig, SequentialAnalysis, analysis  # noqa: E402
from sb3_ocean.ocean.grid import Grid  # noqa: E402
from sb3_ocean.ocean.samples import empty_samples  # noqa: E402
from sb3_ocean.ocean.twins import TWINS  # noqa: E402


def _samples(grid: Grid, times_h: np.ndarray, n_vessels: int, seed: int) -> np.ndarray:
    """Random-walk tracks, one sample per vessel per frame (speed about 2 cells per frame)."""
    rng = np.random.default_rng(seed)
    ny, nx = grid.shape
    T = times_h.size
    s = empty_samples(n_vessels * T)
    steps = rng.normal(0.0, 2.0, (n_vessels, T, 2)).cumsum(axis=1)
    start = rng.uniform([0.2 * nx, 0.2 * ny], [0.8 * nx, 0.8 * ny], (n_vessels, 1, 2))
    xy = np.clip(start + steps, 0, [nx - 1, ny - 1]).reshape(-1, 2)
    s["vessel"] = np.repeat(np.arange(n_vessels), T)
    s["frame"] = np.tile(np.arange(T), n_vessels)
    s["time_h"] = times_h[s["frame"]]
    s["x"], s["y"] = xy[:, 0], xy[:, 1]
    s["lon"], s["lat"] = grid.xy_to_lonlat(s["x"], s["y"])
    s["value"] = 26.0 + 0.2 * rng.standard_normal(s.size)
    return s


def _best_ms(fn: Callable[[], object], repeat: int) -> float:
    fn()  # warm-up: first calls pay for imports and allocations
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return 1e3 * best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=7, help="timed repeats per case (best is reported)")
    parser.add_argument("--short", action="store_true", help="two repeats and a 200 x 200 large grid")
    parser.add_argument("--twin", default="paper", choices=[t for t in TWINS if t != "homogeneous"],
                        help="the flow twin whose ensemble / hybrid B is timed")
    parser.add_argument("--member-scenarios", type=int, default=10, help="scenarios timed for the members")
    args = parser.parse_args()
    repeat = 2 if args.short else args.repeat
    times = np.arange(21) * 6.0
    grid = Grid.from_box(124.0, 129.0, 16.0, 21.0, 0.1)
    xb = np.full((21, *grid.shape), 26.0)
    cfg = AssimilationConfig()
    print(f"{'case':58s} {'ms':>9s}  aim")
    for vessels in (1, 2, 5):
        s = _samples(grid, times, vessels, seed=vessels)
        ms = _best_ms(lambda s=s: analysis(xb, grid, times, s, cfg, compute_variance=False), repeat)
        print(f"{f'50x50x21, {s.size} samples, mean + tr(Pa) + DFS':58s} {ms:9.2f}  < 20 ms")
        ms = _best_ms(lambda s=s: analysis(xb, grid, times, s, cfg, compute_variance=True), repeat)
        print(f"{f'50x50x21, {s.size} samples, + posterior variance field':58s} {ms:9.2f}")

    s = _samples(grid, times, 5, seed=9)
    truth = xb + 0.2

    def episode(with_truth: bool) -> None:
        seq = SequentialAnalysis(grid, times, xb, cfg, truth=truth if with_truth else None)
        for f in range(21):
            seq.add(s[s["frame"] == f])

    for with_truth in (False, True):
        ms = _best_ms(lambda w=with_truth: episode(w), repeat)
        label = "+ RMSE drop" if with_truth else "variance drop"
        print(f"{f'50x50x21, sequential, 21 steps x 5 samples, {label}':58s} {ms / 21:9.2f}  per step")

    n_big = 200 if args.short else 500
    big = Grid.from_box(100.0, 100.0 + 0.1 * n_big, -10.0, -10.0 + 0.1 * n_big, 0.1)
    xb_big = np.full((21, *big.shape), 26.0)
    s_big = _samples(big, times, 5, seed=11)[:100]
    loc = AssimilationConfig(localization_km=150.0)
    ms = _best_ms(lambda: analysis(xb_big, big, times, s_big, loc, compute_variance=False), repeat)
    label = f"{n_big}x{n_big}x21, 100 samples, localized 150 km, mean + tr(Pa)"
    print(f"{label:58s} {ms:9.2f}  < 1000 ms")
    ms = _best_ms(lambda: analysis(xb_big, big, times, s_big, loc), max(1, repeat // 3))
    print(f"{f'{n_big}x{n_big}x21, 100 samples, localized, + variance field':58s} {ms:9.2f}")
    flow_twin(args.twin, args.member_scenarios, repeat)


def flow_twin(twin: str, n_scenarios: int, repeat: int) -> None:
    """The ensemble / hybrid B of a flow twin on its held-out winter scenarios."""
    from sb3_ocean.assimilation.config import twin_assimilation_config
    from sb3_ocean.assimilation.ensemble import scenario_ensemble
    from sb3_ocean.assimilation.ensemble_sequential import EnsembleSequentialAnalysis
    from sb3_ocean.assimilation.metrics import analysis_members
    from sb3_ocean.evaluation.scenarios import eval_scenarios
    from sb3_ocean.ocean.generator import GeneratorConfig
    from sb3_ocean.ocean.preprocessing import interpolate_frames

    scenarios = eval_scenarios("winter", n_scenarios + 1, GeneratorConfig(twin=twin))
    cfg = twin_assimilation_config(GeneratorConfig(twin=twin))
    print(f"twin {twin}: {cfg.covariance} B, {cfg.n_members} members, ensemble localisation "
          f"{cfg.ensemble_localization_km:g} km; CPU seconds for the members, best wall time of the rest")
    t0 = time.process_time()
    scenario_ensemble(scenarios[0], cfg)
    first = time.process_time() - t0
    t0 = time.process_time()
    for sc in scenarios[1:]:
        scenario_ensemble(sc, cfg)
    each = (time.process_time() - t0) / n_scenarios
    label = f"members of a scenario, CPU ms (first of the grid: {first * 1e3:.0f})"
    print(f"{label:58s} {each * 1e3:9.2f}  <= 300 ms")
    sc = scenarios[1]
    members = analysis_members(sc, cfg)
    xb = interpolate_frames(sc.background, sc.background_times_h, sc.truth_times_h)
    for vessels in (1, 2, 5):
        s = _samples(sc.grid, sc.truth_times_h, vessels, seed=vessels)
        ms = _best_ms(lambda s=s: analysis(xb, sc.grid, sc.truth_times_h, s, cfg,
                                           sea=sc.sea, compute_variance=False, ensemble=members), repeat)
        print(f"{f'{cfg.covariance} B, {s.size} samples, mean + tr(Pa) + DFS':58s} {ms:9.2f}  <= 40 ms")
    ens = members
    floor(ens.x.shape[1], ens.x.shape[0], ens.n_members, 5 * sc.truth_times_h.size, repeat)
    s = _samples(sc.grid, sc.truth_times_h, 5, seed=9)

    def episode() -> None:
        seq = EnsembleSequentialAnalysis(sc, cfg, with_truth=True)
        for f in range(sc.truth_times_h.size):
            seq.add(s[s["frame"] == f])

    ms = _best_ms(episode, repeat)
    label = f"{cfg.covariance} B, sequential, 21 steps x 5 samples, + RMSE drop"
    print(f"{label:58s} {ms / 21:9.2f}  per step")


def floor(n_cells: int, n_frames: int, n_members: int, m: int, repeat: int) -> None:
    """What a batch analysis of m samples under an ensemble or hybrid B cannot do without: the columns of
    B_e H^T over every cell and frame (P T N m multiply-adds, one (T, N) @ (N, m) product per cell) and
    their Gram matrix behind tr(Pa) (P T m (m + 1) / 2), timed alone on random data of the same shapes,
    and at the rate of one large matrix product on this core."""
    rng = np.random.default_rng(0)
    x = rng.standard_normal((n_cells, n_frames, n_members))
    a = rng.standard_normal((n_cells, n_members, m))
    cols = rng.standard_normal((n_cells * n_frames, m))
    big = rng.standard_normal((2000, 2000))
    gemm_s = _best_ms(lambda: big @ big, max(1, repeat // 2)) / 1e3
    rate = 2 * 2000**3 / gemm_s / 1e9
    flop = 2.0 * n_cells * n_frames * m * (n_members + (m + 1) / 2)
    cols_ms = _best_ms(lambda: np.matmul(x, a), repeat)
    gram_ms = _best_ms(lambda: cols.T @ cols, repeat)
    print(f"{f'floor, {m} samples: columns + Gram, {flop / 1e9:.2f} GFLOP':58s} {cols_ms + gram_ms:9.2f}  "
          f"(columns {cols_ms:.1f} + Gram {gram_ms:.1f}; {flop / 1e9 / rate * 1e3:.1f} ms at the "
          f"{rate:.1f} GFLOP/s of a 2000 x 2000 product)")


if __name__ == "__main__":
    main()
