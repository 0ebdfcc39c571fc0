"""D3QN: SB3's run / save-load matrix, DQN equivalence, and eq. (7) / (8) checked on hand-made values."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from stable_baselines3 import DQN
from stable_baselines3.common.buffers import ReplayBufferSamples
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.envs import FakeImageEnv, IdentityEnv, SimpleMultiObsEnv
from stable_baselines3.common.logger import configure
from stable_baselines3.dqn.policies import DQNPolicy, QNetwork
from torch import nn
from torch.nn import functional as F

from sb3_ocean.common.torch_layers import dueling_q_values
from sb3_ocean.d3qn import D3QN, CnnPolicy, D3QNPolicy, DuelingQNetwork, MlpPolicy, MultiInputPolicy

th.set_num_threads(1)

# Small, fast settings shared by the run matrix: learning starts early so that train() runs.
TINY: dict[str, Any] = dict(
    learning_starts=50,
    buffer_size=500,
    batch_size=16,
    train_freq=4,
    gradient_steps=1,
    target_update_interval=20,
    device="cpu",
)


def _make_env(policy: str) -> gym.Env:
    """A small env for each policy: CartPole (Mlp), a 40x40 image (Cnn, NatureCNN's minimum is 36), Dict."""
    if policy == "MlpPolicy":
        return gym.make("CartPole-v1")
    if policy == "CnnPolicy":
        return FakeImageEnv(screen_height=40, screen_width=40, n_channels=1, discrete=True)
    return SimpleMultiObsEnv(random_start=True)


def _policy_kwargs(policy: str, **extra: Any) -> dict[str, Any]:
    # Small CNN features so the image policies stay fast.
    base: dict[str, Any] = dict(net_arch=[16])
    if policy == "CnnPolicy":
        base["features_extractor_kwargs"] = dict(features_dim=32)
    if policy == "MultiInputPolicy":
        base["features_extractor_kwargs"] = dict(cnn_output_dim=16)
    base.update(extra)
    return base


POLICIES = ["MlpPolicy", "CnnPolicy", "MultiInputPolicy"]


# --------------------------------------------------------------------------------------------- run matrix
@pytest.mark.parametrize("policy", POLICIES)
@pytest.mark.parametrize(("dueling", "double_q"), [(True, True), (False, True), (True, False)])
def test_learn_runs_and_logs(policy: str, dueling: bool, double_q: bool) -> None:
    model = D3QN(
        policy,
        _make_env(policy),
        double_q=double_q,
        policy_kwargs=_policy_kwargs(policy, dueling=dueling),
        seed=0,
        **TINY,
    )
    expected_net = DuelingQNetwork if dueling else QNetwork
    assert type(model.q_net) is expected_net and type(model.q_net_target) is expected_net
    before = [p.detach().clone() for p in model.q_net.parameters()]
    model.learn(148)
    assert model.num_timesteps == 148
    # Rollouts of 4 steps end at 4, 8, ..., 148; the 25 that end past learning_starts=50 train once each.
    assert model._n_updates == 25
    assert any(not th.equal(b, p) for b, p in zip(before, model.q_net.parameters(), strict=True))
    logged = model.logger.name_to_value
    for key in ("train/loss", "train/q_values", "train/n_updates", "rollout/exploration_rate"):
        assert key in logged
    assert np.isfinite(logged["train/loss"]) and np.isfinite(logged["train/q_values"])


def test_policy_aliases_are_d3qn_policies() -> None:
    assert D3QN.policy_aliases == {
        "MlpPolicy": MlpPolicy,
        "CnnPolicy": CnnPolicy,
        "MultiInputPolicy": MultiInputPolicy,
    }
    assert MlpPolicy is D3QNPolicy
    assert issubclass(CnnPolicy, D3QNPolicy) and issubclass(MultiInputPolicy, D3QNPolicy)


def test_cnn_policy_uses_nature_cnn_and_empty_trunk() -> None:
    model = D3QN("CnnPolicy", _make_env("CnnPolicy"), policy_kwargs=dict(dueling_net_arch=[8]), **TINY)
    q_net = model.q_net
    assert isinstance(q_net, DuelingQNetwork)
    # SB3's default after NatureCNN is no hidden layer; the streams get the requested width.
    assert q_net.net_arch == [] and q_net.dueling_net_arch == [8]
    assert q_net.head.value_stream[0].in_features == q_net.features_dim == 512


@pytest.mark.parametrize("n_steps", [1, 3])
def test_multi_env(n_steps: int) -> None:
    env = make_vec_env("CartPole-v1", n_envs=4, seed=0)
    model = D3QN("MlpPolicy", env, n_steps=n_steps, policy_kwargs=dict(net_arch=[16]), seed=0, **TINY)
    model.learn(400)
    assert model.n_envs == 4 and model.num_timesteps == 400
    assert model.replay_buffer is not None and model.replay_buffer.n_envs == 4
    # 100 env.step calls, train every 4 after 50 transitions (13 calls): 22 rollouts of 1 step each.
    assert model._n_updates == 22
    action, _ = model.predict(env.reset(), deterministic=True)
    assert action.shape == (4,)


def test_train_freq_in_episodes_and_all_gradient_steps() -> None:
    # IdentityEnv episodes are exactly 10 steps: train after every 2 episodes, one step per transition.
    model = D3QN(
        "MlpPolicy",
        IdentityEnv(dim=3, ep_length=10),
        **{**TINY, "train_freq": (2, "episode"), "gradient_steps": -1, "learning_starts": 20},
    )
    model.learn(100)
    assert model.num_timesteps == 100
    # Rollouts of 20 steps end at 20, 40, ..., 100; the four past learning_starts train 20 steps each.
    assert model._n_updates == 80


@pytest.mark.parametrize("device", ["cpu", "auto"])
def test_device(device: str) -> None:
    model = D3QN("MlpPolicy", "CartPole-v1", policy_kwargs=dict(net_arch=[8]), **{**TINY, "device": device})
    expected = th.device("cuda" if device == "auto" and th.cuda.is_available() else "cpu")
    assert model.device.type == expected.type
    assert all(p.device.type == expected.type for p in model.policy.parameters())
    model.learn(80)


def test_tensorboard_run_is_named_d3qn(tmp_path: Path) -> None:
    pytest.importorskip("tensorboard")
    model = D3QN("MlpPolicy", "CartPole-v1", tensorboard_log=str(tmp_path), **TINY)
    model.learn(60)
    assert [p.name for p in tmp_path.iterdir()] == ["D3QN_1"]


# ------------------------------------------------------------------------------------ DQN equivalence
@pytest.mark.parametrize(
    ("policy", "n_steps", "n_envs"),
    [("MlpPolicy", 1, 1), ("MlpPolicy", 3, 1), ("MlpPolicy", 1, 2), ("CnnPolicy", 1, 1)],
)
def test_both_flags_off_is_sb3_dqn_bitwise(policy: str, n_steps: int, n_envs: int) -> None:
    def seeded_env() -> gym.Env:
        env = _make_env(policy)
        # FakeImageEnv draws its frames from observation_space.sample(), which reset(seed) does not seed.
        env.observation_space.seed(7)
        return env

    def env() -> Any:
        return make_vec_env(seeded_env, n_envs=n_envs, seed=7)

    kwargs: dict[str, Any] = dict(TINY, n_steps=n_steps, exploration_fraction=0.5, seed=7)
    # Each model is built and trained before the next: the seed resets numpy's and torch's global RNGs,
    # which learn() draws from (epsilon-greedy, minibatch indices).
    dqn = DQN(policy, env(), policy_kwargs=_policy_kwargs(policy), **kwargs)
    initial = {k: v.clone() for k, v in dqn.policy.state_dict().items()}
    dqn.learn(300)
    d3qn = D3QN(policy, env(), double_q=False, policy_kwargs=_policy_kwargs(policy, dueling=False), **kwargs)
    d3qn.learn(300)
    ref, ours = dqn.policy.state_dict(), d3qn.policy.state_dict()
    assert list(ref) == list(ours)
    assert all(th.equal(ref[k], ours[k]) for k in ref)
    # Not vacuous: training moved the weights.
    assert any(not th.equal(initial[k], ref[k]) for k in ref)
    assert d3qn._n_updates == dqn._n_updates > 0


def test_double_q_changes_the_update() -> None:
    """Same seed, same data until the first update; the double target must give other weights.

    A large learning rate and a rare target update let the online network's argmax drift from the
    target's, which is where eq. (7) and the plain max differ.
    """
    kwargs: dict[str, Any] = dict(
        TINY,
        seed=3,
        learning_rate=1e-2,
        target_update_interval=1000,
        policy_kwargs=dict(net_arch=[16], dueling=False),
    )
    plain = D3QN("MlpPolicy", "CartPole-v1", double_q=False, **kwargs).learn(300)
    double = D3QN("MlpPolicy", "CartPole-v1", double_q=True, **kwargs).learn(300)
    a, b = plain.policy.state_dict(), double.policy.state_dict()
    assert any(not th.equal(a[k], b[k]) for k in a)


# -------------------------------------------------------------------------- eq. (7) on hand-made tables
class _QTable(nn.Module):
    """A Q-network stand-in that returns a fixed table row per integer observation (B, n_actions)."""

    def __init__(self, table: list[list[float]]) -> None:
        super().__init__()
        self.table = th.tensor(table)

    def forward(self, obs: th.Tensor) -> th.Tensor:
        return self.table[obs.long().reshape(-1)]


def _identity_model(**kwargs: Any) -> D3QN:
    return D3QN("MlpPolicy", IdentityEnv(dim=3), gamma=0.9, **{**TINY, **kwargs})


@pytest.mark.parametrize("double_q", [True, False])
def test_target_equals_eq7_by_hand(double_q: bool, monkeypatch: pytest.MonkeyPatch) -> None:
    model = _identity_model(double_q=double_q)
    online = [[1.0, 5.0, 2.0], [3.0, 0.0, 4.0], [0.0, 0.0, 9.0]]
    target = [[10.0, 20.0, 30.0], [7.0, 8.0, 9.0], [1.0, 2.0, 3.0]]
    monkeypatch.setattr(model, "q_net", _QTable(online))
    monkeypatch.setattr(model, "q_net_target", _QTable(target))
    next_obs = th.tensor([[0.0], [1.0], [2.0]])
    rewards = th.tensor([[1.0], [-1.0], [0.5]])
    dones = th.tensor([[0.0], [0.0], [1.0]])
    y = model.compute_target_q_values(rewards, dones, model.gamma, next_obs)
    if double_q:
        # argmax of the online rows: 1, 2, 2 -> target entries 20, 9, 3; the last is terminal.
        expected = [1.0 + 0.9 * 20.0, -1.0 + 0.9 * 9.0, 0.5]
    else:
        # max of the target rows: 30, 9, 3.
        expected = [1.0 + 0.9 * 30.0, -1.0 + 0.9 * 9.0, 0.5]
    assert y.shape == (3, 1)
    assert th.allclose(y, th.tensor(expected).reshape(3, 1))
    # n-step: a per-sample discount gamma**k replaces gamma.
    discounts = th.tensor([[0.9**3], [0.9], [0.9**2]])
    y_n = model.compute_target_q_values(rewards, dones, discounts, next_obs)
    chosen = 20.0 if double_q else 30.0
    assert th.allclose(y_n, th.tensor([1.0 + 0.9**3 * chosen, -1.0 + 0.9 * 9.0, 0.5]).reshape(3, 1))


@pytest.mark.parametrize("td_loss", ["huber", "mse"])
def test_train_step_uses_eq7_target_and_eq6_loss(td_loss: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """One train() call on a fixed minibatch: the logged loss is the loss of eq. (6) against eq. (7)."""
    model = _identity_model(td_loss=td_loss, learning_rate=0.0, seed=0, policy_kwargs=dict(net_arch=[8]))
    model.set_logger(configure(None, []))
    obs = th.tensor([[0.0], [1.0], [2.0], [1.0]])
    next_obs = th.tensor([[1.0], [2.0], [0.0], [0.0]])
    actions = th.tensor([[2], [0], [1], [1]])
    rewards = th.tensor([[1.0], [0.0], [-2.0], [3.0]])
    dones = th.tensor([[0.0], [1.0], [0.0], [0.0]])
    batch = ReplayBufferSamples(obs, actions, next_obs, dones, rewards)
    assert model.replay_buffer is not None
    monkeypatch.setattr(model.replay_buffer, "sample", lambda batch_size, env=None: batch)
    # Make the target network prefer an action the online network does not pick for the first next
    # state, so that eq. (7) and the plain max disagree there.
    target_net = model.q_net_target
    assert isinstance(target_net, DuelingQNetwork)
    with th.no_grad():
        other = (int(model.q_net(next_obs[:1]).argmax()) + 1) % 3
        target_net.head.advantage_stream[-1].bias[other] += 100.0
    # IdentityEnv's Discrete(3) observation is one-hot encoded by SB3's preprocessing.
    with th.no_grad():
        q_online = model.q_net(obs)
        q_next_online = model.q_net(next_obs)
        q_next_target = model.q_net_target(next_obs)
    a_star = q_next_online.argmax(dim=1)
    assert (a_star != q_next_target.argmax(dim=1)).any(), "the batch must tell eq. (7) from the plain max"
    y = rewards[:, 0] + (1 - dones[:, 0]) * 0.9 * q_next_target[th.arange(4), a_star]
    q_taken = q_online[th.arange(4), actions[:, 0]]
    loss = F.smooth_l1_loss(q_taken, y) if td_loss == "huber" else F.mse_loss(q_taken, y)
    model.train(gradient_steps=1, batch_size=4)
    logged = model.logger.name_to_value
    assert logged["train/loss"] == pytest.approx(loss.item(), rel=1e-6)
    assert logged["train/q_values"] == pytest.approx(q_taken.mean().item(), rel=1e-6)
    assert logged["train/n_updates"] == 1


# -------------------------------------------------------------------------- eq. (8) on hand-set weights
def test_dueling_q_values_by_hand() -> None:
    value = th.tensor([[2.0], [-1.0]])
    advantage = th.tensor([[1.0, 2.0, 6.0], [0.0, 0.0, 3.0]])
    # mean advantages 3 and 1.
    expected = th.tensor([[0.0, 1.0, 5.0], [-2.0, -2.0, 1.0]])
    assert th.equal(dueling_q_values(value, advantage), expected)


def test_dueling_network_equals_eq8_with_set_weights() -> None:
    policy = D3QNPolicy(
        gym.spaces.Box(-1.0, 1.0, (2,), np.float32),
        gym.spaces.Discrete(3),
        lambda _: 1e-3,
        net_arch=[],
    )
    q_net = policy.q_net
    assert isinstance(q_net, DuelingQNetwork)
    value_layer, adv_layer = q_net.head.value_stream[0], q_net.head.advantage_stream[0]
    with th.no_grad():
        value_layer.weight.copy_(th.tensor([[1.0, -1.0]]))
        value_layer.bias.copy_(th.tensor([0.5]))
        adv_layer.weight.copy_(th.tensor([[1.0, 0.0], [0.0, 2.0], [-1.0, 1.0]]))
        adv_layer.bias.copy_(th.tensor([0.0, 1.0, -1.0]))
    obs = th.tensor([[1.0, 2.0], [0.0, -1.0]])
    # V = x0 - x1 + 0.5 = [-0.5, 1.5]; A = [x0, 2 x1 + 1, x1 - x0 - 1] = [[1, 5, 0], [0, -1, -2]],
    # mean A = [2, -1]; Q = V + A - mean A.
    expected = th.tensor([[-1.5, 2.5, -2.5], [2.5, 1.5, 0.5]])
    with th.no_grad():
        assert th.allclose(q_net(obs), expected)
        # Greedy actions follow Q.
        assert policy._predict(obs).tolist() == [1, 0]


def test_dueling_is_identifiable_mean_advantage_zero() -> None:
    th.manual_seed(0)
    policy = D3QNPolicy(
        gym.spaces.Box(-1.0, 1.0, (5,), np.float32), gym.spaces.Discrete(7), lambda _: 1e-3, net_arch=[32]
    )
    q_net = policy.q_net
    assert isinstance(q_net, DuelingQNetwork)
    obs = th.randn(64, 5)
    with th.no_grad():
        q = q_net(obs)
        value, advantage = q_net.value_and_advantage(obs)
        # The combined advantage Q - V averages to zero over actions, so V(s) = mean_a Q(s, a).
        assert th.allclose((q - value).mean(dim=1), th.zeros(64), atol=1e-6)
        assert th.allclose(q.mean(dim=1, keepdim=True), value, atol=1e-6)
        # A constant added to every advantage (the unidentified direction) leaves Q unchanged.
        q_net.head.advantage_stream[-1].bias.add_(3.0)
        assert th.allclose(q_net(obs), q, atol=1e-5)
        assert not th.allclose(q_net.value_and_advantage(obs)[1], advantage)


def test_dueling_false_builds_sb3_qnetwork() -> None:
    space, actions = gym.spaces.Box(-1.0, 1.0, (4,), np.float32), gym.spaces.Discrete(2)
    th.manual_seed(1)
    ours = D3QNPolicy(space, actions, lambda _: 1e-3, dueling=False)
    th.manual_seed(1)
    ref = DQNPolicy(space, actions, lambda _: 1e-3)
    assert type(ours.q_net) is QNetwork
    assert list(ours.state_dict()) == list(ref.state_dict())
    assert all(th.equal(v, ref.state_dict()[k]) for k, v in ours.state_dict().items())


# -------------------------------------------------------------------------------------- save and load
@pytest.mark.parametrize("policy", POLICIES)
def test_save_load(policy: str, tmp_path: Path) -> None:
    env = _make_env(policy)
    model = D3QN(
        policy,
        env,
        double_q=False,
        td_loss="mse",
        policy_kwargs=_policy_kwargs(policy, dueling_net_arch=[8]),
        seed=1,
        **TINY,
    )
    model.learn(120)
    observations = np.stack([env.observation_space.sample() for _ in range(8)])
    if policy == "MultiInputPolicy":
        samples = [env.observation_space.sample() for _ in range(8)]
        observations = {k: np.stack([s[k] for s in samples]) for k in samples[0]}  # type: ignore[assignment]
    actions, _ = model.predict(observations, deterministic=True)
    params = {k: v.clone() for k, v in model.policy.state_dict().items()}

    model.save(tmp_path / "d3qn.zip")
    model.save_replay_buffer(tmp_path / "buffer.pkl")
    del model
    loaded = D3QN.load(tmp_path / "d3qn.zip", env=env, device="cpu")

    assert loaded.double_q is False and loaded.td_loss == "mse"
    assert isinstance(loaded.policy, D3QNPolicy)
    assert loaded.policy.dueling is True and loaded.policy.dueling_net_arch == [8]
    new_params = loaded.policy.state_dict()
    assert list(new_params) == list(params)
    assert all(th.equal(params[k], new_params[k]) for k in params)
    new_actions, _ = loaded.predict(observations, deterministic=True)
    np.testing.assert_array_equal(actions, new_actions)

    # The policy alone round-trips its constructor parameters (dueling, stream widths) too.
    loaded.policy.save(str(tmp_path / "policy.pth"))
    policy_only = type(loaded.policy).load(str(tmp_path / "policy.pth"), device="cpu")
    assert policy_only.dueling is True and policy_only.dueling_net_arch == [8]
    np.testing.assert_array_equal(policy_only.predict(observations, deterministic=True)[0], actions)

    # Replay buffer round trip, then training continues from it.
    assert loaded.replay_buffer is not None and loaded.replay_buffer.size() == 0
    loaded.load_replay_buffer(tmp_path / "buffer.pkl")
    assert loaded.replay_buffer.size() == 120
    loaded.learn(40, reset_num_timesteps=False)
    assert loaded.num_timesteps == 160


def test_save_load_dueling_false_keeps_plain_network(tmp_path: Path) -> None:
    model = D3QN("MlpPolicy", "CartPole-v1", policy_kwargs=dict(dueling=False, net_arch=[8]), **TINY)
    model.save(tmp_path / "m.zip")
    loaded = D3QN.load(tmp_path / "m.zip", device="cpu")
    assert type(loaded.q_net) is QNetwork and loaded.double_q is True


# ----------------------------------------------------------------------------------------- predict
@pytest.mark.parametrize("policy", POLICIES)
def test_predict_shapes(policy: str) -> None:
    env = _make_env(policy)
    model = D3QN(policy, env, policy_kwargs=_policy_kwargs(policy), **TINY)
    obs, _ = env.reset(seed=0)
    action, state = model.predict(obs, deterministic=True)
    assert action.shape == () and state is None
    assert env.action_space.contains(int(action))
    if isinstance(obs, dict):
        batch: Any = {k: np.stack([v] * 5) for k, v in obs.items()}
    else:
        batch = np.stack([obs] * 5)
    actions, _ = model.predict(batch, deterministic=True)
    assert actions.shape == (5,)
    # Identical observations get identical greedy actions.
    assert len(set(actions.tolist())) == 1
    # Exploration: with epsilon 1 the actions are random but still valid and shaped.
    model.exploration_rate = 1.0
    random_actions, _ = model.predict(batch, deterministic=False)
    assert random_actions.shape == (5,)


# -------------------------------------------------------------------------------------- bad inputs
def test_bad_arguments_raise_value_error() -> None:
    with pytest.raises(ValueError, match="double_q"):
        D3QN("MlpPolicy", "CartPole-v1", double_q="yes", **TINY)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="td_loss"):
        D3QN("MlpPolicy", "CartPole-v1", td_loss="l2", **TINY)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="dueling_net_arch"):
        D3QN("MlpPolicy", "CartPole-v1", policy_kwargs=dict(dueling=False, dueling_net_arch=[8]), **TINY)
    with pytest.raises(ValueError, match="dueling_net_arch"):
        D3QN("MlpPolicy", "CartPole-v1", policy_kwargs=dict(dueling_net_arch=[0]), **TINY)
    with pytest.raises(ValueError, match="net_arch"):
        D3QN("MlpPolicy", "CartPole-v1", policy_kwargs=dict(net_arch=[16, -1]), **TINY)
    with pytest.raises(ValueError, match="dueling must be"):
        D3QN("MlpPolicy", "CartPole-v1", policy_kwargs=dict(dueling=1), **TINY)
