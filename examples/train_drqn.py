"""Train DRQN on one survey vessel and fly one survey by hand, carrying the recurrent window.

Command (a quick run; the paper trains 10,000 episodes = 200,000 steps)::

    python examples/train_drqn.py --timesteps 5000 --window-length 8 --out runs/example_drqn

What it does, end to end:

1. trains :class:`sb3_ocean.DRQN` (an LSTM over the last ``--window-length`` observations of the
   episode) on ``sb3_ocean/USVSampling-v0`` with Table 1's settings, and saves it;
2. loads it and flies one held-out survey step by step: ``predict(obs, state, episode_start)``
   returns the action and the updated window (the ``state``), which goes into the next call, exactly
   as SB3's ``evaluate_policy`` does it; it prints each heading change and sample;
3. assimilates the 21 samples of that survey into the background with
   :func:`sb3_ocean.assimilation.assimilate` and prints background and analysis RMSE, tr(Pa)/tr(B)
   and the degrees of freedom for signal.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3.common.sb2_compat.rmsprop_tf_like import RMSpropTFLike

import sb3_ocean  # noqa: F401  (registers the env ids)
from sb3_ocean import DRQN
from sb3_ocean.assimilation import assimilate
from sb3_ocean.envs import HEADING_CHANGES_DEG, USVSamplingEnv

ENV_ID = "sb3_ocean/USVSampling-v0"

#: Table 1's "min squared gradient" 0.01: RMSProp with the floor inside the square root, as DeepMind's
#: DQN (SB3's RMSpropTFLike; torch's RMSprop adds eps outside). zoo_configs/*.yml use the same.
TABLE1_OPTIMIZER = dict(optimizer_class=RMSpropTFLike, optimizer_kwargs=dict(alpha=0.95, eps=0.01))


def parse_args() -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--timesteps", type=int, default=5000, help="training steps (20 per episode)")
    parser.add_argument("--window-length", type=int, default=8, help="observations the LSTM reads (<= 21)")
    parser.add_argument("--season", default="spring", help="winter, spring, summer or autumn")
    parser.add_argument("--pool-size", type=int, default=16, help="training scenarios in the env's pool")
    parser.add_argument("--seed", type=int, default=0, help="seed of training and the survey flown")
    parser.add_argument("--out", type=Path, default=Path("runs/example_drqn"), help="output folder")
    return parser.parse_args()


def main() -> None:
    args = parse_args()
    torch.set_num_threads(1)  # a small LSTM: extra threads only add synchronisation
    args.out.mkdir(parents=True, exist_ok=True)

    train_env = gym.make(ENV_ID, season=args.season, scenario_pool_size=args.pool_size)
    model = DRQN(
        "MlpPolicy",
        train_env,
        window_length=args.window_length,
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
        policy_kwargs=dict(lstm_hidden_size=64, **TABLE1_OPTIMIZER),
        seed=args.seed,
        verbose=0,
    )
    model.learn(total_timesteps=args.timesteps, progress_bar=True)
    path = args.out / "drqn_usv.zip"
    model.save(path)
    print(f"saved model: {path}")
    model = DRQN.load(path)

    # A held-out scenario: split="eval" draws from the seed stream training never sees.
    env = gym.make(ENV_ID, season=args.season, split="eval", scenario_pool_size=1)
    obs, _ = env.reset(seed=args.seed)
    state = None
    episode_start = np.ones(1, dtype=bool)
    terminated = truncated = False
    episode_return = 0.0
    while not (terminated or truncated):
        action, state = model.predict(obs[None], state=state, episode_start=episode_start, deterministic=True)
        episode_start[:] = False
        obs, reward, terminated, truncated, info = env.step(int(action[0]))
        episode_return += float(reward)
        s = info["sample"]
        print(
            f"turn {HEADING_CHANGES_DEG[int(action[0])]:+4.0f} deg -> frame {s['frame']:2d} "
            f"({s['lon']:.2f} E, {s['lat']:.2f} N): {s['value']:.3f} degC, "
            f"background {s['background']:.3f}, reward {float(reward):+.1f}"
            + (" (move refused: the vessel stays)" if info["refused"] else "")
        )

    survey = env.unwrapped  # the USVSamplingEnv under gymnasium's wrappers: scenario and tracks
    assert isinstance(survey, USVSamplingEnv)
    result = assimilate(survey.scenario, survey.tracks)
    print(f"episode return {episode_return:.1f}, {survey.tracks.size} samples")
    print(
        f"background RMSE {result.background_rmse:.4f} K, analysis RMSE {result.analysis_rmse:.4f} K, "
        f"reduction {result.reduction_percent:.2f} %, tr(Pa)/tr(B) {result.trace_ratio:.4f}, "
        f"DFS {result.dfs:.2f}"
    )


if __name__ == "__main__":
    main()
