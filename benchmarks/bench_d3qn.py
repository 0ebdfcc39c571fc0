"""Training throughput of D3QN against SB3's DQN on CartPole-v1, same hyperparameters, same run.

Run::

    .venv/bin/python benchmarks/bench_d3qn.py            # 20 000 steps per run, 3 repeats
    .venv/bin/python benchmarks/bench_d3qn.py --short    # 3 000 steps, 1 repeat (a smoke check)

Hyperparameters are rl_zoo3's DQN CartPole-v1 entry (train_freq 256, gradient_steps 128, net_arch
[256, 256]), so the time is dominated by gradient steps, which is where D3QN differs from DQN: one more
forward pass of the online network per update for the double-Q target (eq. 7) and one more output
unit for the value stream (eq. 8). Runs alternate between the algorithms and the median of the
repeats is reported, to damp the noise of a shared machine. One torch thread.
"""

from __future__ import annotations

import argparse
import statistics
import time
from typing import Any

import torch as th
from stable_baselines3 import DQN

from sb3_ocean.d3qn import D3QN

ZOO_CARTPOLE: dict[str, Any] = dict(
    learning_rate=2.3e-3,
    batch_size=64,
    buffer_size=100_000,
    learning_starts=1000,
    gamma=0.99,
    target_update_interval=10,
    train_freq=256,
    gradient_steps=128,
    exploration_fraction=0.16,
    exploration_final_eps=0.04,
    policy_kwargs=dict(net_arch=[256, 256]),
    device="cpu",
)


def steps_per_second(algo: type[DQN], steps: int, seed: int, **extra: Any) -> float:
    """Environment steps per wall-clock second of ``learn(steps)``, collection and training together.

    :param algo: ``DQN`` or ``D3QN``
    :param steps: environment steps to train for
    :param seed: random seed
    :param extra: further constructor arguments (``double_q`` for D3QN)
    :return: steps per second
    """
    model = algo("MlpPolicy", "CartPole-v1", seed=seed, **ZOO_CARTPOLE, **extra)
    start = time.perf_counter()
    model.learn(steps)
    return steps / (time.perf_counter() - start)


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
    rates: dict[str, list[float]] = {name: [] for name in variants}
    for repeat in range(repeats):
        for name, (algo, extra) in variants.items():
            rates[name].append(steps_per_second(algo, steps, seed=repeat, **extra))

    print(f"CartPole-v1, rl_zoo3 DQN hyperparameters, {steps} steps x {repeats} repeats, 1 torch thread")
    print(f"{'algorithm':<12} {'median steps/s':>15} {'runs':>30}")
    for name, values in rates.items():
        runs = ", ".join(f"{v:.0f}" for v in values)
        print(f"{name:<12} {statistics.median(values):>15.0f} {runs:>30}")
    ratio = statistics.median(rates["D3QN"]) / statistics.median(rates["DQN (SB3)"])
    print(f"ratio D3QN / DQN: {ratio:.3f} (aim >= 0.9)")


if __name__ == "__main__":
    main()
