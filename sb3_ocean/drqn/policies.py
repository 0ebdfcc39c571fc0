"""Recurrent Q-networks over a window of observations: LSTM or causal BiLSTM, plain or dueling head."""

from __future__ import annotations

from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.torch_layers import (
    BaseFeaturesExtractor,
    CombinedExtractor,
    FlattenExtractor,
    NatureCNN,
    create_mlp,
)
from stable_baselines3.common.type_aliases import PyTorchObs, Schedule
from torch import nn
from torch.nn.utils.rnn import pack_padded_sequence

from sb3_ocean.common.recurrent.policies import RecurrentWindowPolicy
from sb3_ocean.common.recurrent.type_aliases import TensorObs, WindowState
from sb3_ocean.common.torch_layers import DuelingHead


def _left_align(obs: TensorObs, lengths: th.Tensor) -> TensorObs:
    """Move each row's valid steps (right-aligned) to the front; padded slots repeat the last valid step.

    The padded slots hold copies of a real observation of the same row, so nothing downstream (even a
    features extractor with batch statistics) depends on the padding value.

    :param obs: shape (batch, L, *obs_shape) (dict for Dict spaces), valid steps right-aligned
    :param lengths: shape (batch,), 1..L, on the same device as ``obs``
    :return: same shapes, valid steps in slots 0..lengths-1
    """
    first = next(iter(obs.values())) if isinstance(obs, dict) else obs
    batch, length = first.shape[:2]
    steps = th.arange(length, device=lengths.device)
    source = th.where(
        steps[None, :] < lengths[:, None], steps[None, :] + (length - lengths)[:, None], length - 1
    )
    rows = th.arange(batch, device=lengths.device)[:, None]
    if isinstance(obs, dict):
        return {key: value[rows, source] for key, value in obs.items()}
    return obs[rows, source]


class RecurrentQNetwork(BasePolicy):
    """Q-network over a window: per-step features, an (bi)LSTM over the valid steps, then a Q head.

    The encoding of a window o_{t-n+1..t} (n = its length) is the final state of the LSTM's last layer:
    for one direction the state after o_t; for two directions that state concatenated with the
    backward direction's state after reading o_t back to o_{t-n+1}. The window holds no o_{>t}, so Q_t is
    causal whichever the direction. Only the n valid steps are read (packed sequences), so results do
    not depend on the padding.

    :param observation_space: observation space
    :param action_space: discrete action space
    :param features_extractor: per-step features extractor
    :param features_dim: its output size
    :param lstm_hidden_size: LSTM hidden size per direction
    :param n_lstm_layers: number of stacked LSTM layers
    :param bidirectional: read the window in both directions (D3RQN)
    :param dueling: dueling head, eq. (8), instead of a plain MLP head
    :param net_arch: hidden sizes of the head (of each stream when dueling)
    :param activation_fn: activation of the head
    :param normalize_images: divide image observations by 255
    """

    action_space: spaces.Discrete

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Discrete,
        features_extractor: BaseFeaturesExtractor,
        features_dim: int,
        lstm_hidden_size: int = 64,
        n_lstm_layers: int = 1,
        bidirectional: bool = False,
        dueling: bool = False,
        net_arch: list[int] | None = None,
        activation_fn: type[nn.Module] = nn.ReLU,
        normalize_images: bool = True,
    ) -> None:
        super().__init__(
            observation_space,
            action_space,
            features_extractor=features_extractor,
            normalize_images=normalize_images,
        )
        self.features_dim = features_dim
        self.lstm_hidden_size = lstm_hidden_size
        self.n_lstm_layers = n_lstm_layers
        self.bidirectional = bidirectional
        self.dueling = dueling
        self.net_arch = [64] if net_arch is None else list(net_arch)
        self.activation_fn = activation_fn
        self.lstm = nn.LSTM(
            features_dim,
            lstm_hidden_size,
            num_layers=n_lstm_layers,
            batch_first=True,
            bidirectional=bidirectional,
        )
        encoding_dim = lstm_hidden_size * (2 if bidirectional else 1)
        n_actions = int(action_space.n)
        self.head: nn.Module
        if dueling:
            self.head = DuelingHead(encoding_dim, n_actions, self.net_arch, activation_fn)
        else:
            self.head = nn.Sequential(*create_mlp(encoding_dim, n_actions, self.net_arch, activation_fn))

    def encode(self, obs: TensorObs, lengths: th.Tensor) -> th.Tensor:
        """Encoding of each window, shape (batch, lstm_hidden_size * n_directions).

        :param obs: windows, shape (batch, L, *obs_shape), valid steps right-aligned (dict for Dict spaces)
        :param lengths: shape (batch,), int64, valid steps per window, 1..L (any device)
        """
        first = next(iter(obs.values())) if isinstance(obs, dict) else obs
        batch, length = first.shape[:2]
        lengths_cpu = lengths.to("cpu", dtype=th.int64)
        shortest, longest = int(lengths_cpu.min()), int(lengths_cpu.max())
        if shortest < 1 or longest > length:
            raise ValueError(
                f"lengths must lie in 1..{length} (the window length), got {shortest}..{longest}"
            )
        equal = shortest == longest
        if equal:
            # All windows equally long (acting in lockstep, or full windows): the valid steps are the last
            # `longest` slots of every row; no packing needed.
            steps: TensorObs = (
                {key: value[:, length - longest :] for key, value in obs.items()}
                if isinstance(obs, dict)
                else obs[:, length - longest :]
            )
        else:
            steps = _left_align(obs, lengths.to(first.device))
        steps_len = longest if equal else length
        flat: Any = (
            {key: value.reshape(batch * steps_len, *value.shape[2:]) for key, value in steps.items()}
            if isinstance(steps, dict)
            else steps.reshape(batch * steps_len, *steps.shape[2:])
        )
        features = self.extract_features(flat, self.features_extractor).reshape(batch, steps_len, -1)
        if equal:
            _, (h_n, _) = self.lstm(features)
        else:
            packed = pack_padded_sequence(features, lengths_cpu, batch_first=True, enforce_sorted=False)
            _, (h_n, _) = self.lstm(packed)
        if self.bidirectional:
            # h_n rows are (layer, direction); the last two are the last layer's forward and backward states.
            return th.cat([h_n[-2], h_n[-1]], dim=1)
        return h_n[-1]

    def forward(self, obs: TensorObs, lengths: th.Tensor) -> th.Tensor:  # type: ignore[override]
        """Q-values of the windows, shape (batch, n_actions).

        :param obs: windows, shape (batch, L, *obs_shape), valid steps right-aligned
        :param lengths: shape (batch,), int64, valid steps per window, 1..L
        """
        return self.head(self.encode(obs, lengths))

    def _predict(self, observation: PyTorchObs, deterministic: bool = True) -> th.Tensor:
        """Greedy actions at the first step of an episode: each observation is a window of length one.

        :param observation: shape (batch, *obs_shape)
        :param deterministic: unused (greedy)
        """
        if isinstance(observation, dict):
            window: TensorObs = {key: value.unsqueeze(1) for key, value in observation.items()}
            batch = next(iter(observation.values())).shape[0]
        else:
            window = observation.unsqueeze(1)
            batch = observation.shape[0]
        return self(window, th.ones(batch, dtype=th.int64)).argmax(dim=1).reshape(-1)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(
            dict(
                features_extractor=self.features_extractor,
                features_dim=self.features_dim,
                lstm_hidden_size=self.lstm_hidden_size,
                n_lstm_layers=self.n_lstm_layers,
                bidirectional=self.bidirectional,
                dueling=self.dueling,
                net_arch=self.net_arch,
                activation_fn=self.activation_fn,
            )
        )
        return data


class DRQNPolicy(RecurrentWindowPolicy):
    """Online and target recurrent Q-networks, acting greedily on the window of the last L observations.

    :param observation_space: observation space
    :param action_space: discrete action space
    :param lr_schedule: learning-rate schedule (``lr_schedule(1)`` is the initial rate)
    :param window_length: number of observations L per window
    :param lstm_hidden_size: LSTM hidden size per direction
    :param n_lstm_layers: number of stacked LSTM layers
    :param bidirectional: BiLSTM over the causal window (D3RQN's default)
    :param dueling: dueling head, eq. (8) (D3RQN's default)
    :param net_arch: hidden sizes of the head after the LSTM (each stream when dueling); ``[64]`` by default,
        ``[]`` for NatureCNN features
    :param activation_fn: activation of the head
    :param features_extractor_class: per-step features extractor
    :param features_extractor_kwargs: its keyword arguments
    :param normalize_images: divide image observations by 255
    :param optimizer_class: optimizer of the online network
    :param optimizer_kwargs: its keyword arguments, without the learning rate
    """

    q_net: RecurrentQNetwork
    q_net_target: RecurrentQNetwork

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Discrete,
        lr_schedule: Schedule,
        window_length: int = 21,
        lstm_hidden_size: int = 64,
        n_lstm_layers: int = 1,
        bidirectional: bool = False,
        dueling: bool = False,
        net_arch: list[int] | None = None,
        activation_fn: type[nn.Module] = nn.ReLU,
        features_extractor_class: type[BaseFeaturesExtractor] = FlattenExtractor,
        features_extractor_kwargs: dict[str, Any] | None = None,
        normalize_images: bool = True,
        optimizer_class: type[th.optim.Optimizer] = th.optim.Adam,
        optimizer_kwargs: dict[str, Any] | None = None,
    ) -> None:
        if not isinstance(action_space, spaces.Discrete):
            raise ValueError(f"action_space must be Discrete, got {action_space}")
        for name, value in (("lstm_hidden_size", lstm_hidden_size), ("n_lstm_layers", n_lstm_layers)):
            if not isinstance(value, int | np.integer) or value < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
        if net_arch is not None and (
            not isinstance(net_arch, list) or not all(isinstance(u, int) and u > 0 for u in net_arch)
        ):
            raise ValueError(f"net_arch must be a list of positive layer sizes, got {net_arch!r}")
        super().__init__(
            observation_space,
            action_space,
            window_length=window_length,
            features_extractor_class=features_extractor_class,
            features_extractor_kwargs=features_extractor_kwargs,
            optimizer_class=optimizer_class,
            optimizer_kwargs=optimizer_kwargs,
            normalize_images=normalize_images,
        )
        if net_arch is None:
            net_arch = [] if features_extractor_class == NatureCNN else [64]
        self.net_arch = net_arch
        self.activation_fn = activation_fn
        self.lstm_hidden_size = int(lstm_hidden_size)
        self.n_lstm_layers = int(n_lstm_layers)
        self.bidirectional = bool(bidirectional)
        self.dueling = bool(dueling)
        self.net_args = {
            "observation_space": self.observation_space,
            "action_space": self.action_space,
            "lstm_hidden_size": self.lstm_hidden_size,
            "n_lstm_layers": self.n_lstm_layers,
            "bidirectional": self.bidirectional,
            "dueling": self.dueling,
            "net_arch": self.net_arch,
            "activation_fn": self.activation_fn,
            "normalize_images": normalize_images,
        }
        self._build(lr_schedule)

    def _build(self, lr_schedule: Schedule) -> None:
        self.q_net = self.make_q_net()
        self.q_net_target = self.make_q_net()
        self.q_net_target.load_state_dict(self.q_net.state_dict())
        self.q_net_target.set_training_mode(False)
        self.optimizer = self.optimizer_class(  # type: ignore[call-arg]
            self.q_net.parameters(), lr=lr_schedule(1), **self.optimizer_kwargs
        )

    def make_q_net(self) -> RecurrentQNetwork:
        """A fresh network with its own features extractor (online and target never share one)."""
        net_args = self._update_features_extractor(self.net_args, features_extractor=None)
        return RecurrentQNetwork(**net_args).to(self.device)

    def forward(self, obs: TensorObs, lengths: th.Tensor) -> th.Tensor:  # type: ignore[override]
        """Q-values of the online network, shape (batch, n_actions); see :meth:`RecurrentQNetwork.forward`.

        :param obs: windows, shape (batch, L, *obs_shape)
        :param lengths: shape (batch,), valid steps per window
        """
        return self.q_net(obs, lengths)

    def _predict(self, observation: PyTorchObs, deterministic: bool = True) -> th.Tensor:
        return self.q_net._predict(observation, deterministic=deterministic)

    def window_actions(self, state: WindowState, deterministic: bool = True) -> np.ndarray:
        """Greedy actions of the online network, shape (n,), int64.

        :param state: windows, every length >= 1
        :param deterministic: unused (greedy)
        """
        obs, lengths = self.window_to_tensor(state)
        with th.no_grad():
            q_values = self.q_net(obs, lengths)
        return q_values.argmax(dim=1).cpu().numpy()

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(
            dict(
                lstm_hidden_size=self.lstm_hidden_size,
                n_lstm_layers=self.n_lstm_layers,
                bidirectional=self.bidirectional,
                dueling=self.dueling,
                net_arch=self.net_arch,
                activation_fn=self.activation_fn,
                lr_schedule=self._dummy_schedule,
                optimizer_class=self.optimizer_class,
                optimizer_kwargs=self.optimizer_kwargs,
                features_extractor_class=self.features_extractor_class,
                features_extractor_kwargs=self.features_extractor_kwargs,
            )
        )
        return data


MlpPolicy = DRQNPolicy


class CnnPolicy(DRQNPolicy):
    """DRQN policy with SB3's NatureCNN per step; see :class:`DRQNPolicy` for the parameters."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("features_extractor_class", NatureCNN)
        super().__init__(*args, **kwargs)


class MultiInputPolicy(DRQNPolicy):
    """DRQN policy for Dict observations (SB3's CombinedExtractor per step); see :class:`DRQNPolicy`."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("features_extractor_class", CombinedExtractor)
        super().__init__(*args, **kwargs)
