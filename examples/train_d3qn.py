"""Train D3QN on the barrier setting, keeping the model whose surveys assimilate best.

Command (a quick run; the paper trains 10,000 episodes = 200,000 steps)::

    python examples/train_d3qn.py --timesteps 5000 --eval-freq 1000 --out runs/example_d3qn

What it does, end to end:

1. trains :class:`sb3_ocean.D3QN` (dueling head eq. 8, double-Q target eq. 7) on
   ``sb3_ocean/USVSamplingBarrier-v0`` (one vessel, the paper's barrier map) with Table 1's settings;
2. every ``--eval-freq`` steps, :class:`~sb3_ocean.common.callbacks.AssimilationEvalCallback`
   flies the greedy policy over validation scenarios, assimilates the samples and keeps the model
   with the lowest mean analysis RMSE (``<out>/best/best_model.zip``); its scores are in
   ``<out>/eval/evaluations.npz`` and, with ``--tensorboard``, in TensorBoard (``eval/analysis_rmse``,
   ``eval/paths``);
3. loads that best model and compares it with the random and lawnmower planners on held-out test
   scenarios, which the choice of the best model never saw, counting the moves the barriers
   refused (eq. 12).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.sb2_compat.rmsprop_tf_like import RMSpropTFLike

import sb3_ocean  # noqa: F401  (registers the env ids)
from sb3_ocean import D3QN
from sb3_ocean.common.callbacks import AssimilationEvalCallback
from sb3_ocean.evaluation import evaluate_assimilation

ENV_ID = "sb3_ocean/USVSamplingBarrier-v0"

#: Table 1's "min squared gradient" 0.01: RMSProp with the floor inside the square root, as DeepMind's
#: DQN (SB3's RMSpropTFLike; torch's RMSprop adds eps outside). zoo_configs/*.yml use the same.
TABLE1_OPTIMIZER = dict(optimizer_class=RMSpropTFLike, optimizer_kwargs=dict(alpha=0.95, eps=0.01))


def parse_args() -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--timesteps", type=int, default=5000, help="training steps (20 per episode)")
    parser.add_argument("--eval-freq", type=int, default=1000, help="steps between assimilation evaluations")
    parser.add_argument("--eval-scenarios", type=int, default=5, help="held-out scenarios per evaluation")
    parser.add_argument("--season", default="summer", help="winter, spring, summer or autumn")
    parser.add_argument("--pool-size", type=int, default=16, help="training scenarios in the env's pool")
    parser.add_argument("--seed", type=int, default=0, help="seed of training and evaluation")
    parser.add_argument("--tensorboard", action="store_true", help="log to <out>/tb")
    parser.add_argument("--out", type=Path, default=Path("runs/example_d3qn"), help="output folder")
    return parser.parse_args()


def main() -> None:
    args = parse_args()
    torch.set_num_threads(1)  # a small MLP: extra threads only add synchronisation
    args.out.mkdir(parents=True, exist_ok=True)

    env = Monitor(gym.make(ENV_ID, season=args.season, scenario_pool_size=args.pool_size))
    model = D3QN(
        "MlpPolicy",
        env,
        batch_size=64,
        buffer_size=20_000,
        learning_starts=200,
        gamma=0.99,
        learning_rate=5e-4,
        exploration_final_eps=0.1,
        # Table 1: epsilon reaches 0.1 after 180 episodes (3,600 steps); a short run decays over at
        # most half its budget, so that it ends mostly greedy.
        exploration_fraction=min(0.5, 3600 / max(args.timesteps, 1)),
        tau=0.003,
        target_update_interval=1,
        double_q=True,  # eq. (7); the default, written out to show the flag
        # eq. (8); dueling=False with double_q=False is SB3's DQN, bit for bit
        policy_kwargs=dict(dueling=True, **TABLE1_OPTIMIZER),
        tensorboard_log=str(args.out / "tb") if args.tensorboard else None,
        seed=args.seed,
        verbose=0,
    )
    # The callback reads the survey setting (barrier map, start cell) from the training env and draws
    # its validation scenarios from the "eval" seed stream at VALIDATION_START on: they never meet the
    # training stream, nor the test scenarios (the stream's first ones) scored below.
    callback = AssimilationEvalCallback(
        env,
        season=args.season,
        n_eval_scenarios=args.eval_scenarios,
        eval_freq=args.eval_freq,
        best_model_save_path=str(args.out / "best"),
        log_path=str(args.out / "eval"),
        seed=args.seed,
        verbose=0,
    )
    model.learn(total_timesteps=args.timesteps, callback=callback, progress_bar=True)
    model.save(args.out / "d3qn_final.zip")

    evaluations = np.load(args.out / "eval" / "evaluations.npz")
    for step, rmse in zip(evaluations["timesteps"], evaluations["analysis_rmse"].mean(axis=1), strict=True):
        print(f"step {int(step):>6}: eval analysis RMSE {rmse:.4f} K")
    best_path = args.out / "best" / "best_model.zip"
    best = D3QN.load(best_path)
    # Flown again over the validation scenarios it was chosen on, the best model scores its best
    # evaluation (the evaluation is deterministic); the test below uses other scenarios.
    assert callback.evaluator is not None
    again = callback.evaluator.evaluate(best).mean("analysis_rmse")
    print(f"best model: {best_path}, validation analysis RMSE {again:.4f} K")

    print(f"held-out {args.season} test scenarios ({args.eval_scenarios}), barrier setting:")
    for name, policy in (("d3qn", best), ("random", "random"), ("lawnmower", "lawnmower")):
        result = evaluate_assimilation(
            policy,
            setting="single_barrier",
            season=args.season,
            n_scenarios=args.eval_scenarios,
            seed=args.seed,
        )
        s = result.summary
        print(
            f"  {name:<10} analysis RMSE {s['analysis_rmse'].mean:.4f} K "
            f"(background {s['background_rmse'].mean:.4f} K)  tr(Pa)/tr(B) {s['trace_ratio'].mean:.4f}  "
            f"refused moves {s['illegal_moves'].mean:.1f}"
        )


if __name__ == "__main__":
    main()
