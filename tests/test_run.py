"""Tiny learn() runs for every algorithm of the package (SB3's test_run matrix)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3.common.callbacks import EvalCallback
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.envs import SimpleMultiObsEnv
from stable_baselines3.common.evaluation import evaluate_policy

from sb3_ocean.d3qn import D3QN
from sb3_ocean.d3rqn import D3RQN
from sb3_ocean.drqn import DRQN

th.set_num_threads(1)

MODEL_LIST = [D3QN, DRQN, D3RQN]
RECURRENT = (DRQN, D3RQN)


def tiny_kwargs(algo: type) -> dict:
    kwargs: dict = dict(learning_starts=20, batch_size=8, buffer_size=500, seed=0)
    if algo in RECURRENT:
        kwargs.update(window_length=4, policy_kwargs=dict(lstm_hidden_size=8, net_arch=[16]))
    else:
        kwargs.update(policy_kwargs=dict(net_arch=[16]))
    return kwargs


class TinyImageEnv(gym.Env):
    """36 x 36 frames (NatureCNN's minimum), greyscale channel-first unless ``shape`` says otherwise,
    Discrete(2), 10-step episodes."""

    action_space = spaces.Discrete(2)

    def __init__(self, shape: tuple[int, ...] = (1, 36, 36)) -> None:
        self.observation_space = spaces.Box(0, 255, shape=shape, dtype=np.uint8)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        return self.observation_space.sample(), {}

    def step(self, action):
        self.t += 1
        return self.observation_space.sample(), float(action), self.t >= 10, False, {}


@pytest.mark.parametrize("algo", MODEL_LIST)
def test_tiny_learn_with_eval_callback(algo, tmp_path):
    eval_env = make_vec_env("CartPole-v1", n_envs=1, seed=1)
    callback = EvalCallback(eval_env, n_eval_episodes=2, eval_freq=50, log_path=str(tmp_path), verbose=0)
    model = algo("MlpPolicy", "CartPole-v1", **tiny_kwargs(algo))
    model.learn(150, callback=callback)
    assert model.num_timesteps >= 150
    assert model._n_updates > 0
    assert len(callback.evaluations_results) == 3
    mean, _ = evaluate_policy(model, eval_env, n_eval_episodes=2)
    assert mean > 0


@pytest.mark.parametrize("algo", MODEL_LIST)
def test_multi_env(algo):
    env = make_vec_env("CartPole-v1", n_envs=4, seed=0)
    model = algo("MlpPolicy", env, train_freq=2, gradient_steps=2, **tiny_kwargs(algo))
    model.learn(200)
    assert model.num_timesteps >= 200
    obs = env.reset()
    actions, _ = model.predict(obs, deterministic=True)
    assert actions.shape == (4,)


@pytest.mark.parametrize("algo", MODEL_LIST)
def test_dict_observations(algo):
    env = make_vec_env(SimpleMultiObsEnv, n_envs=2, seed=0)
    model = algo("MultiInputPolicy", env, **tiny_kwargs(algo))
    model.learn(60)
    obs = env.reset()
    actions, state = model.predict(obs)
    assert actions.shape == (2,)
    single = {key: value[0] for key, value in obs.items()}
    action, _ = model.predict(single)
    assert np.asarray(action).shape == ()
    if algo in RECURRENT:
        assert state.observations["img"].shape == (2, 4, *model.observation_space["img"].shape)


@pytest.mark.parametrize("algo", MODEL_LIST)
def test_cnn_policy(algo):
    model = algo("CnnPolicy", TinyImageEnv(), **{**tiny_kwargs(algo), "policy_kwargs": None})
    model.learn(40)
    action, _ = model.predict(TinyImageEnv().observation_space.sample())
    assert np.asarray(action).shape == ()


@pytest.mark.parametrize("algo", RECURRENT)
def test_channel_last_images_are_transposed_not_reshaped(algo):
    # SB3 wraps an image env in VecTransposeImage, so the policy sees (3, 36, 36); predict on the raw
    # env's (36, 36, 3) observations must transpose them, as SB3's obs_to_tensor does.
    model = algo("CnnPolicy", TinyImageEnv((36, 36, 3)), buffer_size=100, window_length=3, seed=0,
                 policy_kwargs=dict(features_extractor_kwargs=dict(features_dim=16)), device="cpu")
    assert model.observation_space.shape == (3, 36, 36)
    hwc = TinyImageEnv((36, 36, 3)).observation_space.sample()
    chw = np.transpose(hwc, (2, 0, 1))
    _, from_hwc = model.predict(hwc)
    _, from_chw = model.predict(chw)
    np.testing.assert_array_equal(from_hwc.observations[0, -1], chw)
    np.testing.assert_array_equal(from_hwc.observations, from_chw.observations)
    _, batch = model.predict(np.stack([hwc, hwc]))
    np.testing.assert_array_equal(batch.observations[:, -1], np.stack([chw, chw]))


@pytest.mark.parametrize("algo", MODEL_LIST)
def test_episodic_train_freq(algo):
    model = algo("MlpPolicy", "CartPole-v1", train_freq=(1, "episode"), **tiny_kwargs(algo))
    model.learn(100)
    assert model._n_updates > 0


@pytest.mark.parametrize("algo", RECURRENT)
@pytest.mark.parametrize("device", ["cpu", "auto", "cuda"])
def test_devices(algo, device):
    if device == "cuda" and not th.cuda.is_available():
        pytest.skip("no CUDA device")
    model = algo("MlpPolicy", "CartPole-v1", device=device, **tiny_kwargs(algo))
    model.learn(60)
    expected = "cuda" if device != "cpu" and th.cuda.is_available() else "cpu"
    assert model.device.type == expected
    assert next(model.policy.parameters()).device.type == expected
    assert model.replay_buffer.sample(4).lengths.device.type == expected
