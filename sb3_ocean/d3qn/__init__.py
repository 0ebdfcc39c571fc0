"""D3QN: Dueling Double Deep Q-Network, a drop-in Stable-Baselines3 algorithm."""

from sb3_ocean.d3qn.d3qn import D3QN
from sb3_ocean.d3qn.policies import CnnPolicy, D3QNPolicy, DuelingQNetwork, MlpPolicy, MultiInputPolicy

__all__ = ["D3QN", "CnnPolicy", "D3QNPolicy", "DuelingQNetwork", "MlpPolicy", "MultiInputPolicy"]
