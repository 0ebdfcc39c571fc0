"""D3RQN: DRQN with a causal bidirectional LSTM, a dueling head (eq. 8) and the double-Q target (eq. 9)."""

from __future__ import annotations

from typing import Any, ClassVar

from stable_baselines3.common.policies import BasePolicy

from sb3_ocean.d3rqn.policies import CnnPolicy, D3RQNPolicy, MlpPolicy, MultiInputPolicy
from sb3_ocean.drqn.drqn import DRQN


class D3RQN(DRQN):
    """Dueling Double Deep Recurrent Q-Network with bidirectional recurrence (the seed paper's D3RQN).

    It is :class:`DRQN` with other defaults, no other code: the policy aliases build a BiLSTM over the
    causal window o_{t-L+1..t} with a dueling head (eq. 8), and ``double_q=True`` gives the target of
    eq. (9). The loss is eq. (6) over those; TensorBoard runs are named "D3RQN".

    The paper's setting (Table 1): ``batch_size=64, buffer_size=20_000, learning_starts=200,
    gamma=0.99, learning_rate=5e-4, exploration_initial_eps=1.0, exploration_final_eps=0.1, tau=0.003``.
    The other defaults are DRQN's (``learning_rate=1e-3, buffer_size=100_000, learning_starts=1000,
    batch_size=64, target_update_interval=1000``, the rest SB3's DQN values; see :class:`DRQN`).

    :param args: positional arguments of :class:`DRQN`
    :param kwargs: keyword arguments of :class:`DRQN`; ``double_q`` (the eq. 9 target) defaults to True
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {
        "MlpPolicy": MlpPolicy,
        "CnnPolicy": CnnPolicy,
        "MultiInputPolicy": MultiInputPolicy,
    }
    policy: D3RQNPolicy

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("double_q", True)
        super().__init__(*args, **kwargs)
