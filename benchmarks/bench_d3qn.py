"""Training throughput of D3QN against SB3's DQN on CartPole-v1, same hyperparameters, same run.

Run::

    .venv/bin/python benchmarks/bench_d3qn.py            # 20 000 steps per run, 3 repeats
    .venv/bin/python benchmarks/bench_d3qn.py --short    # 3 000 steps, 1 repeat (a smoke check)

Hyperparameters are rl_zoo3's DQN CartPole-v1 entry (train_freq 256, gradient_steps 128, net_arch
[256, 256]), so the time is dominated by gradient steps, which is where D3QN differs from DQN: one more
forward pass of the online network per update for the double-Q target (eq. 7) and one more output
unit for the value stream (eq. 8). Runs alternate between the algorithms and the median of the
repeats is reported, to damp the noise of a shared machine; rates per CPU second of this process
are printed beside wall-clock rates because they are less sensitive to other load. One torch thread.
"""

from __future__ import annotations

import argparse
import statistics
import time
from typing import Any

import torch as th
from stable_baselines3 import DQN

from sb3_ocean.d3qn import D3QN
from sb3_ocean.zoo import zoo_hyperparameters

#: rl_zoo3's tuned CartPole-v1 settings, from zoo_configs/d3qn.yml; both algorithms run with them.
ZOO_CARTPOLE: dict[str, Any] = {**zoo_hyperparameters("d3qn", "CartPole-v1"), "device": "cpu"}


def steps_per_second(algo: type[DQN], steps: int, seed: int, **extra: Any) -> tuple[float, float]:
    """Environment steps per second of ``learn(steps)``, collection and training together.

    :param algo: ``DQN`` or ``D3QN``
    :param steps: environment steps to train for
    :param seed: random seed
    :param extra: further constructor arguments (``double_q`` for D3QN)
    :return: steps per second of this process's CPU time, and steps per wall-clock second
    """
    model = algo("MlpPolicy", "CartPole-v1", seed=seed, **ZOO_CARTPOLE, **extra)
    cpu, wall = time.process_time(), time.perf_counter()
    model.learn(steps)
    return steps / (time.process_time() - cpu), steps / (time.perf_counter() - wall)


def main() -> None:
    """Parse arguments, time both algorithms alternately, print the table and the ratio."""
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--steps", type=int, default=20_000, help="environment steps per run")
    parser.add_argument("--repeats", type=int, default=3, help="runs per algorithm (median reported)")
    parser.add_argument("--short", action="store_true", help="3 000 steps, 1 repeat")
    args = parser.parse_args()
    steps, repeats = (3_000, 1) if args.short else (args.steps, args.repeats)
    if steps <= ZOO_CARTPOLE["learning_starts"] or repeats < 1:
        parser.error(f"--steps must exceed learning_starts={ZOO_CARTPOLE['learning_starts']}; --repeats >= 1")
    th.set_num_threads(1)

    variants: dict[str, tuple[type[DQN], dict[str, Any]]] = {
        "DQN (SB3)": (DQN, {}),
        "D3QN": (D3QN, {}),
    }
    cpu_rates: dict[str, list[float]] = {name: [] for name in variants}
    wall_rates: dict[str, list[float]] = {name: [] for name in variants}
    for repeat in range(repeats):
        for name, (algo, extra) in variants.items():
            cpu_rate, wall_rate = steps_per_second(algo, steps, seed=repeat, **extra)
            cpu_rates[name].append(cpu_rate)
            wall_rates[name].append(wall_rate)

    print(f"CartPole-v1, rl_zoo3 DQN hyperparameters, {steps} steps x {repeats} repeats, 1 torch thread")
    print(f"{'algorithm':<12} {'steps/CPU-s':>12} {'steps/wall-s':>13}   runs (steps/CPU-s)")
    for name in variants:
        runs = ", ".join(f"{v:.0f}" for v in cpu_rates[name])
        cpu_median, wall_median = statistics.median(cpu_rates[name]), statistics.median(wall_rates[name])
        print(f"{name:<12} {cpu_median:>12.0f} {wall_median:>13.0f}   {runs}")
    for label, rates in (("CPU", cpu_rates), ("wall", wall_rates)):
        ratio = statistics.median(rates["D3QN"]) / statistics.median(rates["DQN (SB3)"])
        print(f"ratio D3QN / DQN ({label} time): {ratio:.3f} (aim >= 0.9)")


if __name__ == "__main__":
    main()
