"""DRQN: Deep Recurrent Q-Network on windows of the episode, a drop-in Stable-Baselines3 algorithm."""

from sb3_ocean.drqn.drqn import DRQN
from sb3_ocean.drqn.policies import CnnPolicy, DRQNPolicy, MlpPolicy, MultiInputPolicy, RecurrentQNetwork

__all__ = ["DRQN", "CnnPolicy", "DRQNPolicy", "MlpPolicy", "MultiInputPolicy", "RecurrentQNetwork"]
