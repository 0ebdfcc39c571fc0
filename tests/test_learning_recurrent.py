"""Learning tests (slow): recurrent agents solve what a one-frame DQN cannot.

1. The cue-memory task of tests/envs_pomdp.py, as long as a survey episode (cue at step 0, answer at
   step 20): DRQN and D3RQN reach >= 95% correct within 20k steps; SB3's DQN cannot beat 50% by
   construction and stays <= 60%.
2. The constructor defaults, no hyperparameter arguments: a cue recalled 5 steps later (a 6-step
   CueMemoryEnv) >= 95% correct after 5k steps, for DRQN and D3RQN.
3. A memory task no default was chosen on (DelayedChoiceEnv: one of 3 cues at a random early step,
   answered at step 11): the constructor defaults >= 90 % right after 10k steps (chance 33 %).
4. CartPole with the velocities masked (rl_zoo3's CartPoleNoVel-v1): the recurrent agents' best
   evaluation reaches >= 150 (SB3's memoryless DQN peaks near 47 there, docs/drqn.md).
"""

from __future__ import annotations

import numpy as np
import pytest
import torch as th
from envs_pomdp import CueMemoryEnv, DelayedChoiceEnv  # tests/ is on sys.path (pytest's import mode)
from stable_baselines3 import DQN
from stable_baselines3.common.callbacks import EvalCallback, StopTrainingOnRewardThreshold
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.evaluation import evaluate_policy

from sb3_ocean.d3rqn import D3RQN
from sb3_ocean.drqn import DRQN
from sb3_ocean.zoo import zoo_hyperparameters

pytestmark = pytest.mark.slow

#: The masked-CartPole settings live in zoo_configs/{drqn,d3rqn}.yml (research/learn_cartpole_novel.py and
#: `sb3-ocean train` read the same entries). DRQN's entry turns the double-Q target on: measured with
#: seed 0, best evaluation 179 by 30k steps with it, 153 by 45k without.
ZOO_ENV_ID = "CartPoleNoVel-v1"

#: Steps of the constructor-defaults test. In research/recurrent_defaults.py (learn(50_000), so epsilon
#: decays over 5k steps) seeds 0 and 1 of both algorithms were at 100% at 2,000 and 4,000 steps; here
#: epsilon decays over 500 steps, and seed 0 passes (DRQN 25 s, D3RQN 35 s on the 2-core machine).
CUE6_STEPS = 5_000

#: Best mean evaluation return (10 episodes) the recurrent agents must reach on masked CartPole.
CARTPOLE_THRESHOLD = 150

MEMORY_KWARGS = dict(
    learning_rate=1e-3,
    buffer_size=20_000,
    learning_starts=1000,
    batch_size=64,
    train_freq=4,
    target_update_interval=500,
    exploration_fraction=0.3,
    exploration_final_eps=0.05,
)


def fraction_correct(model, seed: int, n_episodes: int = 200, episode_length: int = 21) -> float:
    """Deterministic evaluation on held-out episodes: reward +1 right, -1 wrong."""
    env = make_vec_env(
        CueMemoryEnv, n_envs=1, seed=10_000 + seed, env_kwargs=dict(episode_length=episode_length)
    )
    mean, _ = evaluate_policy(model, env, n_eval_episodes=n_episodes, deterministic=True)
    return (mean + 1.0) / 2.0


@pytest.fixture(autouse=True)
def one_thread():
    threads = th.get_num_threads()
    th.set_num_threads(1)
    yield
    th.set_num_threads(threads)


@pytest.mark.timeout(600)
@pytest.mark.parametrize("algo", [DRQN, D3RQN])
def test_recurrent_agents_remember_the_cue(algo):
    model = algo(
        "MlpPolicy",
        make_vec_env(CueMemoryEnv, n_envs=1, seed=0),
        window_length=21,
        policy_kwargs=dict(lstm_hidden_size=32),
        seed=0,
        **MEMORY_KWARGS,
    )
    # 8k steps: both seeds tried of each algorithm were at 100% by then (the target is 20k).
    model.learn(8_000)
    assert fraction_correct(model, seed=0) >= 0.95


@pytest.mark.timeout(300)
@pytest.mark.parametrize("algo", [DRQN, D3RQN])
def test_constructor_defaults_remember_a_cue(algo):
    """No hyperparameter arguments at all: the constructor defaults learn to recall a cue 5 steps later.

    A policy of the current observation answers 50% right by construction; 95% needs the cue carried
    through the LSTM. Measured in docs/drqn.md "Defaults".
    """
    env = make_vec_env(CueMemoryEnv, n_envs=1, seed=0, env_kwargs=dict(episode_length=6))
    model = algo("MlpPolicy", env, seed=0)
    model.learn(CUE6_STEPS)
    assert fraction_correct(model, seed=0, episode_length=6) >= 0.95


@pytest.mark.timeout(600)
@pytest.mark.parametrize("algo", [DRQN, D3RQN])
def test_constructor_defaults_learn_a_memory_task_they_were_not_chosen_on(algo):
    """The threshold and budget were fixed before the first run (which gave 100 % for both, seed 0)."""
    env = make_vec_env(DelayedChoiceEnv, n_envs=1, seed=0)
    model = algo("MlpPolicy", env, seed=0)
    model.learn(10_000)
    held_out = make_vec_env(DelayedChoiceEnv, n_envs=1, seed=10_000)
    mean, _ = evaluate_policy(model, held_out, n_eval_episodes=300, deterministic=True)
    assert (mean + 1.0) / 2.0 >= 0.90


@pytest.mark.timeout(300)
def test_dqn_cannot_beat_chance_on_the_memory_task():
    model = DQN("MlpPolicy", make_vec_env(CueMemoryEnv, n_envs=1, seed=0), seed=0, **MEMORY_KWARGS)
    model.learn(8_000)
    assert fraction_correct(model, seed=0) <= 0.60


@pytest.mark.timeout(1200)
@pytest.mark.parametrize("algo", [DRQN, D3RQN])
def test_recurrent_agents_beat_dqn_on_masked_cartpole(algo):
    import rl_zoo3.import_envs  # noqa: F401  (registers CartPoleNoVel-v1)

    env = make_vec_env("CartPoleNoVel-v1", n_envs=1, seed=0)
    eval_env = make_vec_env("CartPoleNoVel-v1", n_envs=1, seed=10_000)
    # Training stops at the first evaluation that reaches the threshold (the assertion needs no more),
    # so a run that learns costs only the steps it needs; one that does not runs the full 40k and fails.
    stop = StopTrainingOnRewardThreshold(reward_threshold=CARTPOLE_THRESHOLD, verbose=0)
    callback = EvalCallback(
        eval_env, n_eval_episodes=10, eval_freq=2500, callback_on_new_best=stop, verbose=0
    )
    model = algo("MlpPolicy", env, seed=0, **zoo_hyperparameters(algo.__name__.lower(), ZOO_ENV_ID))
    model.learn(40_000, callback=callback)
    assert callback.best_mean_reward >= CARTPOLE_THRESHOLD, f"best evaluation {callback.best_mean_reward}"
    assert np.isfinite(model.logger.name_to_value["train/loss"])
