"""Where a training step goes: env, acting, buffer writes, updates, target update, the rest.

Run (one torch thread; prints figures)::

    python benchmarks/bench_training_split.py                       # D3RQN, 3,000 steps
    python benchmarks/bench_training_split.py --algo drqn --steps 6000

Trains the algorithm on ``sb3_ocean/USVSampling-v0`` with its ``zoo_configs/`` entry (the paper's Table 1
settings) for ``--warmup`` steps, then times ``--steps`` more, wrapping (on the model instance only) the
VecEnv's ``step``, the algorithm's ``_sample_action`` (acting: the window forward pass and epsilon), the
replay buffer's ``add``, ``train`` (gradient updates, sampling included) and ``_on_step`` (the soft target
update, every step at ``target_update_interval: 1``, and the exploration schedule). What is left of the
wall time is SB3's loop itself: callbacks, ``_update_info_buffer``, logging, ``_store_transition``'s
copies.

A second part times the soft target update alone in the same process: SB3's ``polyak_update`` (one
``mul_``/``add_`` pair per parameter tensor) against a fused ``torch._foreach`` form of the same sum,
both on the algorithm's own networks.
"""

from __future__ import annotations

import argparse
import platform
import time
from collections import defaultdict
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import torch as th
from stable_baselines3.common.utils import polyak_update

import sb3_ocean
from sb3_ocean.zoo import zoo_hyperparameters

ENV_ID = "sb3_ocean/USVSampling-v0"
CLASSES = {"d3rqn": sb3_ocean.D3RQN, "drqn": sb3_ocean.DRQN, "d3qn": sb3_ocean.D3QN}


def timed(function: Callable[..., Any], totals: dict[str, float], key: str) -> Callable[..., Any]:
    """``function`` with its wall time added to ``totals[key]`` on each call."""

    def wrapper(*args: Any, **kwargs: Any) -> Any:
        start = time.perf_counter()
        try:
            return function(*args, **kwargs)
        finally:
            totals[key] += time.perf_counter() - start

    return wrapper


def split(algo: str, warmup: int, steps: int, seed: int) -> dict[str, float]:
    """Milliseconds per env step by part, after ``warmup`` steps."""
    kwargs = zoo_hyperparameters(algo, ENV_ID)
    model = CLASSES[algo]("MlpPolicy", gym.make(ENV_ID), seed=seed, verbose=0, **kwargs)
    model.learn(warmup)
    totals: dict[str, float] = defaultdict(float)
    env = model.get_env()
    assert env is not None and model.replay_buffer is not None
    env.step = timed(env.step, totals, "env")  # type: ignore[method-assign]
    model._sample_action = timed(model._sample_action, totals, "acting")  # type: ignore[method-assign]
    model.replay_buffer.add = timed(model.replay_buffer.add, totals, "buffer")  # type: ignore[method-assign]
    model.train = timed(model.train, totals, "update")  # type: ignore[method-assign]
    model._on_step = timed(model._on_step, totals, "target+schedule")  # type: ignore[method-assign]
    start = time.perf_counter()
    model.learn(steps, reset_num_timesteps=False)
    wall = time.perf_counter() - start
    parts = {key: 1000 * value / steps for key, value in totals.items()}
    parts["rest (SB3 loop)"] = 1000 * wall / steps - sum(parts.values())
    parts["total"] = 1000 * wall / steps
    return parts


def target_update(algo: str, repeats: int, seed: int) -> tuple[float, float, int]:
    """Milliseconds per soft target update: SB3's polyak_update and a fused foreach form."""
    kwargs = zoo_hyperparameters(algo, ENV_ID)
    model = CLASSES[algo]("MlpPolicy", gym.make(ENV_ID), seed=seed, verbose=0, **kwargs)
    online = list(model.policy.q_net.parameters())
    target = list(model.policy.q_net_target.parameters())
    tau = model.tau

    def sb3() -> None:
        polyak_update(online, target, tau)

    def fused() -> None:
        with th.no_grad():
            th._foreach_mul_(target, 1.0 - tau)
            th._foreach_add_(target, online, alpha=tau)

    out = []
    for fn in (sb3, fused):
        fn()
        start = time.perf_counter()
        for _ in range(repeats):
            fn()
        out.append(1000 * (time.perf_counter() - start) / repeats)
    return out[0], out[1], len(online)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--algo", default="d3rqn", choices=sorted(CLASSES))
    parser.add_argument("--warmup", type=int, default=1000, help="untimed steps first (> learning_starts)")
    parser.add_argument("--steps", type=int, default=3000, help="timed env steps")
    parser.add_argument("--repeats", type=int, default=2000, help="target updates timed")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    th.set_num_threads(1)
    cpu = platform.processor() or platform.machine()
    print(f"{args.algo} on {ENV_ID}, zoo_configs settings, 1 torch thread, {cpu}")
    parts = split(args.algo, args.warmup, args.steps, args.seed)
    print(f"\nms per env step over {args.steps} steps after {args.warmup}:")
    for key, value in parts.items():
        print(f"  {key:<18} {value:7.3f}  ({100 * value / parts['total']:5.1f} %)")
    sb3_ms, fused_ms, n = target_update(args.algo, args.repeats, args.seed)
    print(
        f"\nsoft target update ({n} parameter tensors): polyak_update {sb3_ms:.3f} ms, "
        f"fused foreach {fused_ms:.3f} ms ({sb3_ms / fused_ms:.1f}x)"
    )


if __name__ == "__main__":
    main()
