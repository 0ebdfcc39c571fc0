"""CPU cost of the reproduction's work items, the figures behind `estimate_cost` (experiments/reproduce.py).

Run (one torch thread, one BLAS thread, CPU time of this process; prints figures)::

    python benchmarks/bench_reproduce.py                       # the default twin, about 5 CPU minutes
    python benchmarks/bench_reproduce.py --twin homogeneous --steps 2000 --scenarios 10
    python benchmarks/bench_reproduce.py --skip-training --policies genetic  # one planner's evaluation

(a) Training: CPU seconds per environment step (summed over vessel slots) of each algorithm with its
    zoo config (the paper's Table 1), on the single-vessel and the two-vessel setting, measured after
    the replay warm-up so that every 4th step carries an update, as in most of a run; then the extra
    cost per step of the assimilation reward and of the learning recipe's env (the assimilation reward
    and the information observation; D3QN with Table 1, single vessel, against the paper reward).
(b) Evaluation: CPU seconds per scenario and vessel (the twin's ensemble members, survey,
    assimilation, scoring; the scenarios generated beforehand) of a learned policy and of each
    planner, through the reproduction's own evaluation cells.

Compare the printed figures with ``TRAIN_STEP_COST_S`` and the twin's ``TWIN_COSTS`` entry.
"""

from __future__ import annotations

import argparse
import platform
import tempfile
import time
from pathlib import Path

import torch
from threadpoolctl import threadpool_limits

from sb3_ocean.assimilation.ensemble import _member_cache
from sb3_ocean.experiments import costs as cost_model
from sb3_ocean.experiments import training
from sb3_ocean.experiments.grid import GridCell, cell_evaluator, cell_policy
from sb3_ocean.ocean.twins import DEFAULT_TWIN, TWINS
from sb3_ocean.registry import PAPER_ALGORITHMS, algorithm_class, setting_of_row
from sb3_ocean.zoo import zoo_hyperparameters

#: The policies whose evaluation cost is timed: the planners, then a learned (untrained) D3RQN.
EVAL_POLICIES = ("random", "lawnmower", "greedy_eta", "greedy_variance", "genetic", "learned")


def cpu_name() -> str:
    """The processor's model name (Linux), else what :mod:`platform` says."""
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def train_cost(
    algo: str, row: str, steps: int, twin: str, reward: str = "paper", recipe: str = "paper"
) -> float:
    setting = setting_of_row(row)
    base = training.VARIANTS[algo][0] if algo in training.VARIANTS else algo
    entry = tuple(sorted(zoo_hyperparameters(base, setting.env_id).items()))
    run = training.TrainRun(row, "winter", algo, 0, episodes=1, twin=twin, reward=reward,
                            hyperparameters=entry, recipe=recipe)
    env = training._train_env(run, monitor_file=None)
    kwargs = run.constructor_kwargs()  # the zoo entry, then the variant's overrides
    model = algorithm_class(run.base_algo)("MlpPolicy", env, seed=0, device="cpu", **kwargs)
    model.learn(max(kwargs.get("learning_starts", 200), 200) + 100)  # past the warm-up
    start = time.process_time()
    model.learn(steps, reset_num_timesteps=False)
    return (time.process_time() - start) / steps


def eval_cost(policy: str, row: str, n: int, twin: str, model_path: str | None = None) -> float:
    """CPU seconds per scenario and vessel of one evaluation cell of ``n`` scenarios.

    The scenarios are generated beforehand (a worker generates a season's once, in-process, and the
    paper's 100 per cell stay in that cache); the member cache is cleared first, so the figure includes
    drawing every scenario's ensemble members (an upper bound: a worker's member cache,
    ``MEMBER_CACHE_BYTES``, keeps them for its later cells while they fit).
    """
    cell = GridCell(row, "winter", policy, n_scenarios=n, twin=twin, model_path=model_path)
    evaluator = cell_evaluator(cell)  # generates (or reads) the scenarios
    _member_cache.clear()
    start = time.process_time()
    evaluator.evaluate(cell_policy(cell))
    return (time.process_time() - start) / n / setting_of_row(row).n_vessels


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=int, default=1000, help="timed training steps per algorithm")
    parser.add_argument("--scenarios", type=int, default=5, help="timed evaluation scenarios")
    parser.add_argument("--twin", default=DEFAULT_TWIN, choices=TWINS, help="the generator's error model")
    parser.add_argument("--skip-training", action="store_true", help="time the evaluation only")
    parser.add_argument("--policies", nargs="+", choices=EVAL_POLICIES, default=list(EVAL_POLICIES),
                        help="the policies whose evaluation is timed (learned: an untrained D3RQN)")
    parser.add_argument("--rewards-only", action="store_true",
                        help="time only the assimilation reward's and the recipe's extra cost per step")
    args = parser.parse_args()
    torch.set_num_threads(1)
    costs = cost_model.twin_costs(args.twin)
    print(f"CPU: {cpu_name()}, torch threads 1, one BLAS thread; "
          f"CPU seconds of this process; twin {args.twin}")
    with threadpool_limits(1, user_api="blas"):
        if not args.skip_training:
            print("(a) training, s per env step (paper reward)")
            for algo in () if args.rewards_only else (*PAPER_ALGORITHMS, *training.VARIANTS):
                single = train_cost(algo, "single", args.steps, args.twin)
                dual = train_cost(algo, "dual", args.steps, args.twin)
                est_single, est_dual = cost_model.TRAIN_STEP_COST_S[algo]
                print(f"  {algo:6s} single {single * 1000:6.2f} ms  dual {dual * 1000:6.2f} ms "
                      f"per slot step (estimate uses {est_single * 1000:.2f} / {est_dual * 1000:.2f} ms)")
            paper = train_cost("d3qn", "single", args.steps, args.twin)
            assim = train_cost("d3qn", "single", args.steps, args.twin, reward="assimilation")
            print(f"  assimilation reward: +{(assim - paper) * 1000:.2f} ms per step "
                  f"(D3QN single {assim * 1000:.2f} vs {paper * 1000:.2f} ms; estimate uses "
                  f"{costs.assimilation_reward_step_s * 1000:.2f} ms)")
            survey = train_cost("d3qn", "single", args.steps, args.twin, recipe="survey")
            print(f"  the recipe's env: +{(survey - paper) * 1000:.2f} ms per step "
                  f"(D3QN single {survey * 1000:.2f} vs {paper * 1000:.2f} ms; estimate uses "
                  f"{costs.survey_step_s * 1000:.2f} ms)")
            if args.rewards_only:
                return
        print(f"(b) evaluation, s per scenario and vessel ({args.scenarios} scenarios; genetic 2)")
        # The first scenario of a grid builds the localisation taper (once per worker): not timed.
        cell_evaluator(GridCell("single", "winter", "lawnmower", n_scenarios=1, twin=args.twin)).evaluate(
            "lawnmower")
        for planner in (p for p in EVAL_POLICIES if p != "learned" and p in args.policies):
            cost = eval_cost(planner, "single", args.scenarios if planner != "genetic" else 2, args.twin)
            print(f"  {planner:16s} {cost:6.3f} s  (estimate uses {costs.eval_scenario_s[planner]:.2f} s)")
        if "learned" not in args.policies:
            return
        run = training.TrainRun("single", "winter", "d3rqn", 0, episodes=1, twin=args.twin)
        env = training._train_env(run, monitor_file=None)
        with tempfile.TemporaryDirectory() as tmp:
            path = str(Path(tmp) / "d3rqn.zip")
            algorithm_class("d3rqn")("MlpPolicy", env, seed=0, device="cpu").save(path)
            cost = eval_cost("d3rqn", "single", args.scenarios, args.twin, model_path=path)
        print(f"  {'d3rqn (untrained)':16s} {cost:6.3f} s  "
              f"(estimate uses {costs.eval_scenario_s['learned']:.2f} s)")


if __name__ == "__main__":
    main()
