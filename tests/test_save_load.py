"""save/load of every algorithm: parameters, predictions, policy, replay buffer, set_env (SB3's matrix)."""

from __future__ import annotations

import numpy as np
import pytest
import torch as th
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.envs import SimpleMultiObsEnv

from sb3_ocean.d3qn import D3QN
from sb3_ocean.d3rqn import D3RQN
from sb3_ocean.drqn import DRQN

th.set_num_threads(1)

MODEL_LIST = [D3QN, DRQN, D3RQN]
RECURRENT = (DRQN, D3RQN)


def make_model(algo: type, env, policy: str = "MlpPolicy", **extra):
    kwargs: dict = dict(learning_starts=20, batch_size=8, buffer_size=300, seed=0)
    if algo in RECURRENT:
        kwargs.update(window_length=5, policy_kwargs=dict(lstm_hidden_size=8, n_lstm_layers=2, net_arch=[16]))
    else:
        kwargs.update(policy_kwargs=dict(net_arch=[16]))
    kwargs.update(extra)
    return algo(policy, env, **kwargs)


def rollout_actions(model, env, n_steps: int = 15) -> np.ndarray:
    """Deterministic actions over a fixed rollout (the window state threaded as evaluate_policy does)."""
    obs = env.reset()
    state, starts, actions = None, np.ones(env.num_envs, dtype=bool), []
    for _ in range(n_steps):
        action, state = model.predict(obs, state=state, episode_start=starts, deterministic=True)
        obs, _, starts, _ = env.step(action)
        actions.append(action)
    return np.array(actions)


@pytest.mark.parametrize("algo", MODEL_LIST)
@pytest.mark.parametrize("policy", ["MlpPolicy", "MultiInputPolicy"])
def test_save_load_parameters_and_predictions(tmp_path, algo, policy):
    env_id = "CartPole-v1" if policy == "MlpPolicy" else SimpleMultiObsEnv
    env = make_vec_env(env_id, n_envs=2, seed=0)
    model = make_model(algo, env, policy)
    model.learn(80)
    params = {k: v.clone() for k, v in model.policy.state_dict().items()}
    eval_env = make_vec_env(env_id, n_envs=2, seed=5)
    before = rollout_actions(model, eval_env)
    model.save(tmp_path / "model.zip")
    del model
    loaded = algo.load(tmp_path / "model.zip", env=env)
    for key, value in loaded.policy.state_dict().items():
        assert th.equal(value, params[key]), key
    eval_env = make_vec_env(env_id, n_envs=2, seed=5)
    np.testing.assert_array_equal(rollout_actions(loaded, eval_env), before)
    # Training goes on after loading (optimizer state restored, buffer rebuilt empty).
    loaded.learn(40, reset_num_timesteps=False)
    assert loaded.num_timesteps >= 120


@pytest.mark.parametrize("algo", MODEL_LIST)
def test_save_load_policy(tmp_path, algo):
    env = make_vec_env("CartPole-v1", n_envs=1, seed=0)
    model = make_model(algo, env)
    model.learn(40)
    obs = env.reset()
    action, _ = model.policy.predict(obs, deterministic=True)
    model.policy.save(tmp_path / "policy.pkl")
    policy = type(model.policy).load(tmp_path / "policy.pkl")
    loaded_action, _ = policy.predict(obs, deterministic=True)
    np.testing.assert_array_equal(loaded_action, action)
    for (name, p), q in zip(model.policy.state_dict().items(), policy.state_dict().values(), strict=True):
        assert th.equal(p, q), name
    if algo in RECURRENT:
        assert policy.window_length == 5 and policy.q_net.lstm.num_layers == 2


@pytest.mark.parametrize("algo", MODEL_LIST)
def test_save_load_replay_buffer(tmp_path, algo):
    env = make_vec_env("CartPole-v1", n_envs=2, seed=0)
    model = make_model(algo, env)
    model.learn(100)
    buffer = model.replay_buffer
    model.save_replay_buffer(tmp_path / "buffer.pkl")
    fresh = make_model(algo, env)
    fresh.load_replay_buffer(tmp_path / "buffer.pkl")
    loaded = fresh.replay_buffer
    assert type(loaded) is type(buffer) and loaded.pos == buffer.pos and loaded.full == buffer.full
    np.testing.assert_array_equal(loaded.observations, buffer.observations)
    np.testing.assert_array_equal(loaded.dones, buffer.dones)
    if algo in RECURRENT:
        np.testing.assert_array_equal(loaded.episode_steps, buffer.episode_steps)
        np.random.seed(7)  # noqa: NPY002 (the buffers sample with NumPy's global generator, as SB3's)
        a = buffer.sample(16)
        np.random.seed(7)  # noqa: NPY002
        b = loaded.sample(16)
        assert th.equal(a.observations, b.observations) and th.equal(a.lengths, b.lengths)
        # The loaded buffer starts a new episode when the new run resets the env.
        first_new = loaded.pos
        assert (loaded.episode_steps[first_new - 1] > 0).any()
        fresh.learn(10)
        assert (loaded.episode_steps[first_new] == 0).all()


@pytest.mark.parametrize("algo", MODEL_LIST)
def test_set_env_with_other_number_of_envs(algo):
    model = make_model(algo, make_vec_env("CartPole-v1", n_envs=2, seed=0))
    model.learn(40)
    model.set_env(make_vec_env("CartPole-v1", n_envs=2, seed=3))
    model.learn(40)
    assert model.num_timesteps >= 40
    if algo in RECURRENT:
        assert model._last_window_state.lengths.shape == (2,)


@pytest.mark.parametrize("algo", RECURRENT)
def test_excluded_runtime_state(tmp_path, algo):
    model = make_model(algo, make_vec_env("CartPole-v1", n_envs=1, seed=0))
    model.learn(30)
    model.save(tmp_path / "model.zip")
    from stable_baselines3.common.save_util import load_from_zip_file

    data, _, _ = load_from_zip_file(tmp_path / "model.zip")
    assert "_last_window_state" not in data and "q_net" not in data and "replay_buffer" not in data
    assert data["window_length"] == 5


@pytest.mark.parametrize("algo", [DRQN, D3RQN])
def test_load_with_the_policy_kwargs_of_training(tmp_path, algo):
    # SB3's load compares policy_kwargs= with the saved ones; the window the algorithm adds to them
    # must not make the training dict differ (DQN.load accepts its own), while another dict is refused.
    kwargs = dict(net_arch=[32])
    model = algo("MlpPolicy", "CartPole-v1", buffer_size=10, window_length=5, policy_kwargs=kwargs)
    model.save(tmp_path / "m")
    loaded = algo.load(tmp_path / "m", policy_kwargs=kwargs)
    assert loaded.window_length == loaded.policy.window_length == 5
    assert kwargs == dict(net_arch=[32])  # the caller's dict is not changed
    with pytest.raises(ValueError, match="do not equal the stored policy kwargs"):
        algo.load(tmp_path / "m", policy_kwargs=dict(net_arch=[64]))
