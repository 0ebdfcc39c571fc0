"""Recurrent off-policy pieces: the sequence replay buffer, the window policy base, the algorithm base."""

from sb3_ocean.common.recurrent.buffers import SequenceReplayBuffer
from sb3_ocean.common.recurrent.off_policy_algorithm import RecurrentOffPolicyAlgorithm
from sb3_ocean.common.recurrent.policies import RecurrentWindowPolicy
from sb3_ocean.common.recurrent.type_aliases import SequenceReplayBufferSamples, WindowState

__all__ = [
    "RecurrentOffPolicyAlgorithm",
    "RecurrentWindowPolicy",
    "SequenceReplayBuffer",
    "SequenceReplayBufferSamples",
    "WindowState",
]
