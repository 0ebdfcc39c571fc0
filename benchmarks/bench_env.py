"""Environment throughput: single-vessel and 5-vessel steps per second, resets included.

    python benchmarks/bench_env.py                         # 50,000 steps per case, best of 3
    python benchmarks/bench_env.py --steps 5000 --repeat 1 # quick look
    python benchmarks/bench_env.py --steps 0 --recipe-steps 400   # the twins' training envs only

Actions are uniform random from a seeded generator; episodes are 20 steps, and each reset draws a
scenario from an already filled pool (filling it, i.e. generating and preprocessing each scenario once,
is timed separately, as it happens once per pool entry, not per episode). Each case prints the
wall-clock rate and the rate per CPU second of this process: on a shared machine the second is the
figure one free core would give.
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import numpy as np


def run_single(env: Any, steps: int, seed: int) -> tuple[float, float]:
    """Steps per wall-clock second and per CPU second of this process, resets included."""
    rng = np.random.default_rng(seed)
    actions = rng.integers(7, size=steps)
    env.reset(seed=seed)
    wall, cpu = time.perf_counter(), time.process_time()
    for a in actions:
        _, _, terminated, truncated, _ = env.step(int(a))
        if terminated or truncated:
            env.reset()
    return steps / (time.perf_counter() - wall), steps / (time.process_time() - cpu)


def run_fleet(env: Any, steps: int, seed: int) -> tuple[float, float]:
    """Fleet steps (every vessel moves once) per wall-clock and per CPU second, resets included."""
    rng = np.random.default_rng(seed)
    n = len(env.possible_agents)
    actions = rng.integers(7, size=(steps, n))
    env.reset(seed=seed)
    wall, cpu = time.perf_counter(), time.process_time()
    for row in actions:
        _, _, terms, _, _ = env.step({a: int(row[v]) for v, a in enumerate(env.possible_agents)})
        if all(terms.values()):
            env.reset()
    return steps / (time.perf_counter() - wall), steps / (time.process_time() - cpu)


def best_of(repeat: int, run: Any, *args: Any) -> tuple[float, float]:
    """The best wall-clock and the best CPU-second rate over ``repeat`` runs (timeit's convention)."""
    rates = [run(*args) for _ in range(repeat)]
    return max(r[0] for r in rates), max(r[1] for r in rates)


def report(label: str, rates: tuple[float, float], unit: str = "steps/s") -> None:
    """One line: wall-clock rate and the rate per CPU second (what one free core would give)."""
    print(f"{label:<44}{rates[0]:>10,.0f} {unit} wall   {rates[1]:>10,.0f} {unit} per CPU second")


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--steps", type=int, default=50_000, help="env steps per case (default 50,000)")
    parser.add_argument("--pool", type=int, default=4, help="scenarios in the pool (default 4)")
    parser.add_argument("--repeat", type=int, default=3, help="runs per case, the best is reported")
    parser.add_argument(
        "--recipe-steps",
        type=int,
        default=400,
        help="steps per case of the twins' training envs (assimilation reward under the twin's B: "
        "ensemble or hybrid for the flow twins, static for homogeneous; information observation; "
        "70-150 per second); 0 skips them",
    )
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    if args.steps < 0 or args.recipe_steps < 0 or args.pool < 1 or args.repeat < 1:
        parser.error("--pool and --repeat must be >= 1, --steps and --recipe-steps >= 0")

    import gymnasium as gym

    from sb3_ocean.envs import USVFleetEnv, USVSamplingEnv
    from sb3_ocean.ocean.generator import GeneratorConfig

    for twin, reward in (
        ("fronts", "assimilation"),
        ("paper", "assimilation"),
        ("fronts", "assimilation_rmse"),
        ("homogeneous", "assimilation"),
    ):
        if not args.recipe_steps:
            break
        env = USVSamplingEnv(
            generator=GeneratorConfig(twin=twin),
            reward=reward,
            information=True,
            scenario_pool_size=args.pool,
        )
        for i in range(args.pool):
            env.reset(seed=i, options={"scenario_index": i})
        label = f"single vessel, {twin} twin, {reward} + information:"
        report(label, best_of(args.repeat, run_single, env, args.recipe_steps, args.seed))
    if not args.steps:
        return
    single = USVSamplingEnv(scenario_pool_size=args.pool, start_cells=None)
    start = time.perf_counter()
    for i in range(args.pool):
        single.reset(seed=i, options={"scenario_index": i})
    fill = (time.perf_counter() - start) / args.pool
    made = gym.make("sb3_ocean/USVSampling-v0", scenario_pool_size=args.pool)
    barrier = USVSamplingEnv(setting="single_barrier", scenario_pool_size=args.pool)
    fleet = USVFleetEnv(setting="five_barrier_free", scenario_pool_size=args.pool)

    print(f"pool entry (generate + preprocess + prepare): {fill * 1e3:.1f} ms")
    case = (args.repeat, run_single)
    report("single vessel, USVSamplingEnv:", best_of(*case, single, args.steps, args.seed))
    report("single vessel, barrier map:", best_of(*case, barrier, args.steps, args.seed))
    report("single vessel, gym.make (checker wrapped):", best_of(*case, made, args.steps, args.seed))
    fleet_rates = best_of(args.repeat, run_fleet, fleet, args.steps, args.seed)
    report("five vessels, USVFleetEnv:", fleet_rates, "fleet steps/s")
    print(f"{'five vessels, vessel steps:':<44}{5 * fleet_rates[0]:>10,.0f} vessel steps/s wall")


if __name__ == "__main__":
    main()
