"""Cost of DRQN / D3RQN: one gradient update against a plain-PyTorch floor, acting, whole training.

Run (one torch thread; prints figures)::

    python benchmarks/bench_recurrent.py            # short defaults, about a minute
    python benchmarks/bench_recurrent.py --updates 500 --steps 20000

(a) One D3RQN (and DRQN) update, ``model.train(1, 64)``, sampling included, against a plain-PyTorch
    update of the same shapes in the same process: batch 64, window 21, the same hidden size, full
    windows, target and double-Q forward passes, Huber loss, Adam; the aim is within 1.3x.
(b) Acting: ``model.predict`` on one env with a full window of 21 (ms per step); whole training on
    CartPole-v1 with window 21, batch 64, one update per 4 steps (env steps/s; aims DRQN >= 400,
    D3RQN >= 150), beside SB3's DQN with its defaults.
(c) Sampling: one ``sample(64)`` from 2,000 and from 500,000 stored steps (O(batch * L), not O(buffer)).
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3 import DQN
from torch import nn
from torch.nn import functional as F

from sb3_ocean.common.recurrent.buffers import SequenceReplayBuffer
from sb3_ocean.d3rqn import D3RQN
from sb3_ocean.drqn import DRQN

WINDOW = 21
BATCH = 64
HIDDEN = 64


def recurrent_model(algo: type, learning_starts: int = 1000) -> DRQN:
    return algo(
        "MlpPolicy",
        "CartPole-v1",
        window_length=WINDOW,
        batch_size=BATCH,
        train_freq=4,
        learning_starts=learning_starts,
        buffer_size=100_000,
        policy_kwargs=dict(lstm_hidden_size=HIDDEN),
        seed=0,
    )


class PlainQNet(nn.Module):
    """The floor: (bi)LSTM over full windows and the same head shapes, no packing, no features extractor."""

    def __init__(self, obs_dim: int, n_actions: int, bidirectional: bool) -> None:
        super().__init__()
        self.lstm = nn.LSTM(obs_dim, HIDDEN, batch_first=True, bidirectional=bidirectional)
        encoding = HIDDEN * (2 if bidirectional else 1)
        self.value = nn.Sequential(nn.Linear(encoding, 64), nn.ReLU(), nn.Linear(64, 1))
        self.advantage = nn.Sequential(nn.Linear(encoding, 64), nn.ReLU(), nn.Linear(64, n_actions))
        self.bidirectional = bidirectional

    def forward(self, obs: th.Tensor) -> th.Tensor:
        _, (h_n, _) = self.lstm(obs)
        encoding = th.cat([h_n[-2], h_n[-1]], dim=1) if self.bidirectional else h_n[-1]
        advantage = self.advantage(encoding)
        return self.value(encoding) + advantage - advantage.mean(dim=1, keepdim=True)


def time_plain_update(bidirectional: bool, n_updates: int, obs_dim: int = 4, n_actions: int = 2) -> float:
    """Seconds per plain-PyTorch update: target + double-Q forward, online forward/backward, Adam."""
    online, target = (
        PlainQNet(obs_dim, n_actions, bidirectional),
        PlainQNet(obs_dim, n_actions, bidirectional),
    )
    target.load_state_dict(online.state_dict())
    optimizer = th.optim.Adam(online.parameters(), lr=1e-4)
    windows = th.randn(BATCH, WINDOW + 1, obs_dim)
    actions = th.randint(n_actions, (BATCH, 1))
    rewards, dones = th.randn(BATCH, 1), th.zeros(BATCH, 1)

    def update() -> None:
        with th.no_grad():
            next_q = target(windows[:, 1:])
            best = online(windows[:, 1:]).argmax(dim=1, keepdim=True)
            y = rewards + (1 - dones) * 0.99 * next_q.gather(1, best)
        q = online(windows[:, :-1]).gather(1, actions)
        loss = F.smooth_l1_loss(q, y)
        optimizer.zero_grad()
        loss.backward()
        nn.utils.clip_grad_norm_(online.parameters(), 10)
        optimizer.step()

    for _ in range(10):
        update()
    start = time.perf_counter()
    for _ in range(n_updates):
        update()
    return (time.perf_counter() - start) / n_updates


def time_model_update(algo: type, n_updates: int) -> float:
    """Seconds per ``model.train(1, 64)`` on a buffer filled by 3,000 random CartPole steps."""
    model = recurrent_model(algo, learning_starts=10_000)
    model.learn(3000)  # random warm-up only: fills the buffer with episodes of varied lengths
    model.train(gradient_steps=10, batch_size=BATCH)
    start = time.perf_counter()
    model.train(gradient_steps=n_updates, batch_size=BATCH)
    return (time.perf_counter() - start) / n_updates


def time_acting(algo: type, n_steps: int = 500) -> float:
    """Seconds per ``predict`` on one env with a full window."""
    model = recurrent_model(algo)
    obs = np.zeros(4, dtype=np.float32)
    state = None
    for _ in range(WINDOW):
        _, state = model.predict(obs, state, deterministic=True)
    start = time.perf_counter()
    for _ in range(n_steps):
        _, state = model.predict(obs, state, deterministic=True)
    return (time.perf_counter() - start) / n_steps


def time_sampling(n_stored: int, n_samples: int = 200) -> float:
    """Seconds per ``sample(64)`` from a buffer holding ``n_stored`` steps of 21-step episodes."""
    space = spaces.Box(-1, 1, shape=(20,), dtype=np.float32)
    buffer = SequenceReplayBuffer(n_stored, space, spaces.Discrete(7), device="cpu", window_length=WINDOW)
    rng = np.random.default_rng(0)
    buffer.observations[:] = rng.normal(size=buffer.observations.shape).astype(np.float32)
    buffer.next_observations[:] = buffer.observations
    buffer.episode_steps[:, 0] = np.arange(n_stored) % 21
    buffer.full = True
    start = time.perf_counter()
    for _ in range(n_samples):
        buffer.sample(BATCH)
    return (time.perf_counter() - start) / n_samples


def training_rate(model, n_steps: int) -> float:
    """Env steps per second of ``learn(n_steps)`` after the warm-up."""
    start = time.perf_counter()
    model.learn(n_steps)
    return n_steps / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--updates", type=int, default=100, help="gradient updates timed per case")
    parser.add_argument("--steps", type=int, default=4000, help="env steps of the whole-training runs")
    args = parser.parse_args()
    th.set_num_threads(1)
    print(f"torch {th.__version__}, 1 thread; batch {BATCH}, window {WINDOW}, hidden {HIDDEN}")

    print("\n(a) one gradient update (ms)")
    for algo, bidirectional in ((DRQN, False), (D3RQN, True)):
        ours = time_model_update(algo, args.updates)
        floor = time_plain_update(bidirectional, args.updates)
        kind = "BiLSTM" if bidirectional else "LSTM"
        print(
            f"  {algo.__name__:6s} {ours * 1e3:7.2f}   plain PyTorch {kind:6s} {floor * 1e3:7.2f}   "
            f"ratio {ours / floor:4.2f} (aim <= 1.3)"
        )

    print("\n(b) acting and whole training")
    for algo in (DRQN, D3RQN):
        print(f"  {algo.__name__:6s} predict, window {WINDOW}: {time_acting(algo) * 1e3:6.3f} ms/step")
    aims = {"DRQN": 400, "D3RQN": 150}
    for algo in (DRQN, D3RQN):
        rate = training_rate(recurrent_model(algo, learning_starts=500), args.steps)
        print(f"  {algo.__name__:6s} training: {rate:7.0f} env steps/s (aim >= {aims[algo.__name__]})")
    rate = training_rate(DQN("MlpPolicy", "CartPole-v1", seed=0), args.steps)
    print(f"  DQN    training (SB3 defaults): {rate:7.0f} env steps/s")

    print("\n(c) sampling 64 windows of 21 x 20 floats (ms): the cost must not grow with the buffer")
    for n_stored in (2_000, 500_000):
        print(f"  {n_stored:9d} stored steps: {time_sampling(n_stored) * 1e3:6.3f}")


if __name__ == "__main__":
    main()
