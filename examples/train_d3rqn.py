"""Train D3RQN (the paper's algorithm) on one survey vessel, then judge its paths by assimilation.

Command (a quick run; the paper trains 10,000 episodes = 200,000 steps)::

    python examples/train_d3rqn.py --timesteps 5000 --out runs/example_d3rqn

What it does, end to end:

1. trains :class:`sb3_ocean.D3RQN` (causal BiLSTM over the episode window, dueling head eq. 8,
   double-Q target eq. 9) on ``sb3_ocean/USVSampling-v0`` with the paper's Table 1 settings;
2. saves the model, loads it back, and checks that the loaded policy acts like the trained one;
3. scores the greedy policy with SB3's ``evaluate_policy`` (the paper's reward, eq. 13);
4. runs it on held-out scenarios (the ``"eval"`` seed stream), assimilates each survey into the
   background and prints the analysis RMSE beside the random planner's (the paper's baseline).

With a few thousand steps the agent is barely trained: the figures show the pipeline, not the
paper's result.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.sb2_compat.rmsprop_tf_like import RMSpropTFLike

import sb3_ocean  # noqa: F401  (registers the env ids)
from sb3_ocean import D3RQN
from sb3_ocean.evaluation import evaluate_assimilation

ENV_ID = "sb3_ocean/USVSampling-v0"

#: Table 1's "min squared gradient" 0.01: RMSProp with the floor inside the square root, as DeepMind's
#: DQN (SB3's RMSpropTFLike; torch's RMSprop adds eps outside). zoo_configs/*.yml use the same.
TABLE1_OPTIMIZER = dict(optimizer_class=RMSpropTFLike, optimizer_kwargs=dict(alpha=0.95, eps=0.01))


def parse_args() -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--timesteps", type=int, default=5000, help="training steps (20 per episode)")
    parser.add_argument("--season", default="winter", help="winter, spring, summer or autumn")
    parser.add_argument("--eval-episodes", type=int, default=5, help="episodes for evaluate_policy")
    parser.add_argument("--eval-scenarios", type=int, default=5, help="held-out scenarios to assimilate")
    parser.add_argument("--pool-size", type=int, default=16, help="training scenarios in the env's pool")
    parser.add_argument("--seed", type=int, default=0, help="seed of training and evaluation")
    parser.add_argument("--out", type=Path, default=Path("runs/example_d3rqn"), help="output folder")
    return parser.parse_args()


def main() -> None:
    args = parse_args()
    # Small networks on one vector env: more threads only add synchronisation.
    torch.set_num_threads(1)
    args.out.mkdir(parents=True, exist_ok=True)

    env = Monitor(gym.make(ENV_ID, season=args.season, scenario_pool_size=args.pool_size))
    model = D3RQN(
        "MlpPolicy",
        env,
        # Table 1 of the paper (zoo_configs/d3rqn.yml gives the same values to `sb3-ocean train`).
        batch_size=64,
        buffer_size=20_000,
        learning_starts=200,
        gamma=0.99,
        learning_rate=5e-4,
        exploration_initial_eps=1.0,
        exploration_final_eps=0.1,
        # Table 1: epsilon reaches 0.1 after 180 episodes (3,600 steps); a short run decays over at
        # most half its budget, so that it ends mostly greedy.
        exploration_fraction=min(0.5, 3600 / max(args.timesteps, 1)),
        tau=0.003,
        target_update_interval=1,
        window_length=21,  # the whole 21-sample survey: Q_t reads o_0..o_t
        policy_kwargs=TABLE1_OPTIMIZER,
        seed=args.seed,
        verbose=0,
    )
    model.learn(total_timesteps=args.timesteps, progress_bar=True)
    path = args.out / "d3rqn_usv.zip"
    model.save(path)
    print(f"saved model: {path}")

    loaded = D3RQN.load(path, env=env)
    obs, _ = env.reset(seed=args.seed)
    a_trained, _ = model.predict(obs[None], episode_start=np.ones(1, dtype=bool), deterministic=True)
    a_loaded, _ = loaded.predict(obs[None], episode_start=np.ones(1, dtype=bool), deterministic=True)
    if not np.array_equal(a_trained, a_loaded):
        raise RuntimeError(f"the reloaded model acts differently: {a_loaded} != {a_trained}")
    print("reloaded model acts like the trained one")

    # evaluate_policy threads the recurrent window through predict(state, episode_start).
    mean_return, std_return = evaluate_policy(loaded, env, n_eval_episodes=args.eval_episodes)
    n = args.eval_episodes
    print(f"evaluate_policy: return {mean_return:.1f} +/- {std_return:.1f} over {n} episodes")

    print(f"assimilation on {args.eval_scenarios} held-out {args.season} scenarios:")
    for name, policy in (("d3rqn", loaded), ("random", "random")):
        result = evaluate_assimilation(
            policy, season=args.season, n_scenarios=args.eval_scenarios, seed=args.seed
        )
        s = result.summary
        print(
            f"  {name:<8} background RMSE {s['background_rmse'].mean:.4f} K  "
            f"analysis RMSE {s['analysis_rmse'].mean:.4f} +/- {s['analysis_rmse'].sem:.4f} K  "
            f"reduction {s['reduction_percent'].mean:.2f} %  "
            f"illegal moves {s['illegal_moves'].mean:.1f}"
        )


if __name__ == "__main__":
    main()
