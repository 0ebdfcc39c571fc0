"""D3QN solves CartPole-v1 (slow: about 80 s of CPU on one core, seed 0).

Hyperparameters are rl_zoo3's DQN CartPole-v1 entry. Training with them is fast but the greedy policy
oscillates late in training (seed 1 ends at a mean return of 33 after 5e4 steps although it passed 500
before), so the check is SB3's: an ``EvalCallback`` every 2 500 steps on 10 deterministic episodes,
stopping at the first evaluation with mean return >= 475, then a fresh 10-episode evaluation of that
policy on other episode seeds. Seeds tried and times are in docs/d3qn.md.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import pytest
import torch as th
from stable_baselines3.common.callbacks import EvalCallback, StopTrainingOnRewardThreshold
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.monitor import Monitor

from sb3_ocean.d3qn import D3QN
from sb3_ocean.zoo import zoo_hyperparameters

THRESHOLD = 475.0

#: rl_zoo3's tuned CartPole-v1 settings, from zoo_configs/d3qn.yml (what `sb3-ocean train` uses).
ZOO_CARTPOLE: dict[str, Any] = zoo_hyperparameters("d3qn", "CartPole-v1")


def train_until_solved(seed: int, total_timesteps: int = 50_000) -> tuple[D3QN, EvalCallback]:
    """Train D3QN on CartPole-v1 until an evaluation reaches ``THRESHOLD`` or the budget runs out.

    :param seed: seed of the algorithm and of the evaluation env
    :param total_timesteps: training budget (environment steps)
    :return: the model (as it was at the stop) and the evaluation callback
    """
    th.set_num_threads(1)
    eval_env = Monitor(gym.make("CartPole-v1"))
    eval_env.reset(seed=seed + 1000)
    callback = EvalCallback(
        eval_env,
        callback_on_new_best=StopTrainingOnRewardThreshold(reward_threshold=THRESHOLD),
        n_eval_episodes=10,
        eval_freq=2_500,
        deterministic=True,
        verbose=0,
    )
    model = D3QN("MlpPolicy", "CartPole-v1", seed=seed, device="cpu", **ZOO_CARTPOLE)
    model.learn(total_timesteps, callback=callback)
    return model, callback


@pytest.mark.slow
@pytest.mark.timeout(600)
def test_d3qn_solves_cartpole() -> None:
    model, callback = train_until_solved(seed=0)
    assert callback.best_mean_reward >= THRESHOLD, f"best evaluation {callback.best_mean_reward:.1f}"
    # The stopping evaluation chose this policy; judge it again on episodes it was not chosen on.
    fresh_env = Monitor(gym.make("CartPole-v1"))
    fresh_env.reset(seed=12345)
    mean_return, _ = evaluate_policy(model, fresh_env, n_eval_episodes=10, deterministic=True)
    assert isinstance(mean_return, float) and mean_return >= THRESHOLD, f"fresh evaluation {mean_return:.1f}"
