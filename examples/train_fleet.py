"""Train one shared D3QN policy for a two-vessel fleet (the paper's dual setting) and plot its paths.

Command (a quick run; the paper trains 10,000 episodes = 400,000 slot steps for two vessels)::

    python examples/train_fleet.py --timesteps 8000 --setting dual_barrier --out runs/example_fleet

What it does, end to end:

1. builds an SB3 VecEnv over the PettingZoo fleet with
   :func:`sb3_ocean.common.vec_env.make_fleet_vec_env`: one slot per vessel (vessel v of fleet copy c
   is slot ``2 c + v``), so every vessel's transitions train the same network (parameter sharing);
2. trains :class:`sb3_ocean.D3QN` on it; steps are counted over slots, as SB3 does, so one fleet step
   adds two;
3. evaluates the fleet policy and the random planner on held-out scenarios of the same setting
   (assimilation of both vessels' samples together; collisions and refused moves counted);
4. draws both fleets' paths of the first held-out scenario over its truth SST and barriers into
   ``<out>/fleet_paths.png``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # draw to a file; no display needed

import matplotlib.pyplot as plt
import torch
from stable_baselines3.common.sb2_compat.rmsprop_tf_like import RMSpropTFLike
from stable_baselines3.common.vec_env import VecMonitor

from sb3_ocean import D3QN
from sb3_ocean.common.vec_env import make_fleet_vec_env
from sb3_ocean.envs import load_setting, plot_survey
from sb3_ocean.envs.settings import barrier_mask
from sb3_ocean.evaluation import AssimilationEvaluator

#: Table 1's "min squared gradient" 0.01: RMSProp with the floor inside the square root, as DeepMind's
#: DQN (SB3's RMSpropTFLike; torch's RMSprop adds eps outside). zoo_configs/*.yml use the same.
TABLE1_OPTIMIZER = dict(optimizer_class=RMSpropTFLike, optimizer_kwargs=dict(alpha=0.95, eps=0.01))


def parse_args() -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--timesteps", type=int, default=8000, help="training steps, summed over vessel slots"
    )
    parser.add_argument(
        "--setting", default="dual_barrier", help="a two-vessel setting: dual_barrier or dual_barrier_free"
    )
    parser.add_argument("--season", default="winter", help="winter, spring, summer or autumn")
    parser.add_argument("--n-fleets", type=int, default=2, help="fleet copies stepped side by side")
    parser.add_argument("--eval-scenarios", type=int, default=5, help="held-out scenarios to assimilate")
    parser.add_argument("--pool-size", type=int, default=16, help="training scenarios in the env's pool")
    parser.add_argument("--seed", type=int, default=0, help="seed of training and evaluation")
    parser.add_argument("--out", type=Path, default=Path("runs/example_fleet"), help="output folder")
    return parser.parse_args()


def main() -> None:
    args = parse_args()
    torch.set_num_threads(1)  # a small MLP: extra threads only add synchronisation
    args.out.mkdir(parents=True, exist_ok=True)
    setting = load_setting(args.setting)
    n_vessels = setting.n_vessels
    print(f"setting {args.setting}: {n_vessels} vessels, barrier map {setting.barrier_map}")

    vec_env = VecMonitor(
        make_fleet_vec_env(
            n_vessels,
            setting=args.setting,
            n_envs=args.n_fleets,
            seed=args.seed,
            season=args.season,
            scenario_pool_size=args.pool_size,
        )
    )
    print(f"VecEnv slots: {vec_env.num_envs} ({args.n_fleets} fleets x {n_vessels} vessels)")
    model = D3QN(
        "MlpPolicy",
        vec_env,
        batch_size=64,
        buffer_size=20_000,
        learning_starts=200,
        gamma=0.99,
        learning_rate=5e-4,
        exploration_final_eps=0.1,
        # Table 1: epsilon reaches 0.1 after 180 episodes (3,600 steps); a short run decays over at
        # most half its budget, so that it ends mostly greedy.
        exploration_fraction=min(0.5, 3600 * n_vessels / max(args.timesteps, 1)),
        tau=0.003,
        # SB3 divides target_update_interval by the number of slots: this is one soft update per
        # fleet step, as the single-vessel setting has one per env step.
        target_update_interval=vec_env.num_envs,
        # SB3 trains every train_freq calls of env.step, each adding num_envs transitions.
        train_freq=max(4 // vec_env.num_envs, 1),
        policy_kwargs=TABLE1_OPTIMIZER,
        seed=args.seed,
        verbose=0,
    )
    model.learn(total_timesteps=args.timesteps, progress_bar=True)
    model.save(args.out / "d3qn_fleet.zip")
    print(f"saved model: {args.out / 'd3qn_fleet.zip'}")

    # One evaluator: the held-out scenarios are generated once and every policy flies the same ones.
    evaluator = AssimilationEvaluator(
        setting=args.setting, season=args.season, n_scenarios=args.eval_scenarios, seed=args.seed
    )
    results = {
        "d3qn": evaluator.evaluate(model, keep_tracks=True),
        "random": evaluator.evaluate("random", keep_tracks=True),
    }
    for name, result in results.items():
        s = result.summary
        print(
            f"{name:<7} analysis RMSE {s['analysis_rmse'].mean:.4f} K "
            f"(background {s['background_rmse'].mean:.4f} K), reduction {s['reduction_percent'].mean:.2f} %, "
            f"refused moves {s['illegal_moves'].mean:.1f}, collisions {s['collisions'].mean:.1f}"
        )

    scenario = evaluator.scenarios[0]
    # The setting's barrier map is not part of the generated scenario: rasterise it onto its grid.
    blocked = scenario.barrier | barrier_mask(setting, scenario.grid)
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.5), constrained_layout=True)
    for ax, (name, result) in zip(axes, results.items(), strict=True):
        assert result.tracks is not None  # keep_tracks=True
        rmse = result.rows[0].analysis_rmse
        plot_survey(
            scenario, result.tracks[0], ax=ax, barrier=blocked, title=f"{name}: analysis RMSE {rmse:.4f} K"
        )
    figure_path = args.out / "fleet_paths.png"
    fig.savefig(figure_path, dpi=100)
    print(f"paths figure: {figure_path}")


if __name__ == "__main__":
    main()
