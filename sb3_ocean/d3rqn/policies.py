"""D3RQN policies: DRQN's network with a causal BiLSTM and a dueling head (eq. 8) by default."""

from __future__ import annotations

from typing import Any

from stable_baselines3.common.torch_layers import CombinedExtractor, NatureCNN

from sb3_ocean.drqn.policies import DRQNPolicy


class D3RQNPolicy(DRQNPolicy):
    """:class:`DRQNPolicy` with ``bidirectional=True`` and ``dueling=True`` as defaults.

    The BiLSTM reads the causal window o_{t-L+1..t}; the head gets the final state of both directions,
    so Q_t never sees o_{>t} (docs/d3rqn.md says why and how the tests check it). All parameters are
    :class:`DRQNPolicy`'s.

    :param args: positional arguments of :class:`DRQNPolicy`
    :param kwargs: keyword arguments of :class:`DRQNPolicy`; ``bidirectional`` (BiLSTM over the window)
        and ``dueling`` (eq. 8 head) default to True
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("bidirectional", True)
        kwargs.setdefault("dueling", True)
        super().__init__(*args, **kwargs)


MlpPolicy = D3RQNPolicy


class CnnPolicy(D3RQNPolicy):
    """D3RQN policy with SB3's NatureCNN per step; see :class:`D3RQNPolicy`."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("features_extractor_class", NatureCNN)
        super().__init__(*args, **kwargs)


class MultiInputPolicy(D3RQNPolicy):
    """D3RQN policy for Dict observations (SB3's CombinedExtractor per step); see :class:`D3RQNPolicy`."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("features_extractor_class", CombinedExtractor)
        super().__init__(*args, **kwargs)
