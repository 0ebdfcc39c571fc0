"""CPU cost of the reproduction's work items, the figures behind `estimate_cost` (experiments/reproduce.py).

Run (one torch thread, CPU time of this process; prints figures)::

    python benchmarks/bench_reproduce.py                 # about 5 CPU minutes
    python benchmarks/bench_reproduce.py --steps 2000 --scenarios 10

(a) Training: CPU seconds per environment step (summed over vessel slots) of each algorithm with its
    zoo config (the paper's Table 1), on the single-vessel and the two-vessel setting, measured after
    the replay warm-up so that every 4th step carries an update, as in most of a run.
(b) Evaluation: CPU seconds per scenario and vessel (survey, assimilation, scoring) of a learned
    policy and of each planner.

Compare the printed figures with ``TRAIN_STEP_COST_S`` and ``EVAL_SCENARIO_COST_S``.
"""

from __future__ import annotations

import argparse
import platform
import time

import torch

from sb3_ocean.evaluation import evaluate_assimilation
from sb3_ocean.experiments import reproduce as rp
from sb3_ocean.registry import PAPER_ALGORITHMS, algorithm_class, setting_of_row
from sb3_ocean.zoo import zoo_hyperparameters


def train_cost(algo: str, row: str, steps: int) -> float:
    setting = setting_of_row(row)
    run = rp.TrainRun(row, "winter", algo, 0, episodes=1)
    env = rp._train_env(run, monitor_file=None)
    kwargs = zoo_hyperparameters(algo, setting.env_id)
    model = algorithm_class(algo)("MlpPolicy", env, seed=0, device="cpu", **kwargs)
    model.learn(max(kwargs.get("learning_starts", 200), 200) + 100)  # past the warm-up
    start = time.process_time()
    model.learn(steps, reset_num_timesteps=False)
    return (time.process_time() - start) / steps


def eval_cost(policy: object, row: str, n: int) -> float:
    start = time.process_time()
    evaluate_assimilation(policy, setting=setting_of_row(row).setting, season="winter", n_scenarios=n)
    return (time.process_time() - start) / n / setting_of_row(row).n_vessels


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=int, default=1000, help="timed training steps per algorithm")
    parser.add_argument("--scenarios", type=int, default=5, help="timed evaluation scenarios")
    args = parser.parse_args()
    torch.set_num_threads(1)
    print(f"CPU: {platform.processor() or platform.machine()}, torch threads 1; CPU seconds of this process")
    print("(a) training, s per env step (paper reward)")
    for algo in PAPER_ALGORITHMS:
        single = train_cost(algo, "single", args.steps)
        dual = train_cost(algo, "dual", args.steps)
        print(f"  {algo:6s} single {single * 1000:6.2f} ms  dual {dual * 1000:6.2f} ms per slot step  "
              f"(estimate uses {rp.TRAIN_STEP_COST_S[algo] * 1000:.2f} ms)")
    print("(b) evaluation, s per scenario and vessel")
    for planner in ("random", "lawnmower", "greedy_variance", "genetic"):
        cost = eval_cost(planner, "single", args.scenarios if planner != "genetic" else 2)
        print(f"  {planner:16s} {cost:6.3f} s")
    env = rp._train_env(rp.TrainRun("single", "winter", "d3rqn", 0, episodes=1), monitor_file=None)
    model = algorithm_class("d3rqn")("MlpPolicy", env, seed=0, device="cpu")
    print(f"  {'d3rqn (untrained)':16s} {eval_cost(model, 'single', args.scenarios):6.3f} s")


if __name__ == "__main__":
    main()
