"""A memory task as long as a survey episode, which a feed-forward Q-network cannot solve."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces


class CueMemoryEnv(gym.Env[np.ndarray, np.int64]):
    """T-maze style recall: a cue shown only at the first step, the answer asked at the last.

    ## Description
    At step 0 the observation shows a cue, left (-1) or right (+1), drawn uniformly. For the next
    ``episode_length - 2`` steps the agent walks a corridor that shows no cue; its actions there do not
    matter. At the last step (step ``episode_length - 1``, the 21st observation by default, as in a
    21-sample survey) the observation says "junction" and the agent must turn to the side of the cue.
    A policy of the current observation alone sees the same junction observation after both cues, so it
    cannot beat 50% correct; a window of ``episode_length`` observations holds the cue.

    ## Action Space
    ``Discrete(2)``: 0 turn left, 1 turn right (only read at the junction).

    ## Observation Space
    ``Box(-1, 1, (3,), float32)``:

    | index | meaning                                              |
    |-------|------------------------------------------------------|
    | 0     | cue: -1 left, +1 right at step 0; 0 afterwards       |
    | 1     | corridor progress, step / (episode_length - 1)       |
    | 2     | 1 at the junction (last step), 0 before              |

    ## Rewards
    0 in the corridor; at the junction +1 for the cue's side, -1 otherwise.

    ## Episode End
    Terminates after the answer at step ``episode_length - 1``; ``info["is_success"]`` tells whether it
    was right.

    ## Arguments
    :param episode_length: number of steps (observations) per episode, >= 2; 21 as a survey episode
    """

    metadata: dict[str, Any] = {"render_modes": []}

    def __init__(self, episode_length: int = 21) -> None:
        if not isinstance(episode_length, int) or episode_length < 2:
            raise ValueError(f"episode_length must be an integer >= 2, got {episode_length!r}")
        self.episode_length = episode_length
        self.observation_space = spaces.Box(-1.0, 1.0, shape=(3,), dtype=np.float32)
        self.action_space = spaces.Discrete(2)
        self._step = 0
        self._cue = 1

    def _obs(self) -> np.ndarray:
        cue = float(2 * self._cue - 1) if self._step == 0 else 0.0
        junction = float(self._step == self.episode_length - 1)
        return np.array([cue, self._step / (self.episode_length - 1), junction], dtype=np.float32)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        self._step = 0
        self._cue = int(self.np_random.integers(2))
        return self._obs(), {}

    def step(self, action: Any):
        if self._step == self.episode_length - 1:
            correct = int(action) == self._cue
            return self._obs(), 1.0 if correct else -1.0, True, False, {"is_success": correct}
        self._step += 1
        return self._obs(), 0.0, False, False, {}


class DelayedChoiceEnv(gym.Env[np.ndarray, np.int64]):
    """Recall one of several cues shown once at a random early step; a task no default was chosen on.

    ## Description
    At one step drawn uniformly from the first half of the episode the observation shows a one-hot cue
    among ``n_choices``; every other step shows none. At the last step (``episode_length - 1``) the
    observation says "junction" and the agent must take the cued action. A policy of the current
    observation alone answers ``1 / n_choices`` right; the cue's step varies, so a fixed lag does not
    help either.

    ## Action Space
    ``Discrete(n_choices)``: the answer (only read at the junction).

    ## Observation Space
    ``Box(0, 1, (n_choices + 2,), float32)``: the one-hot cue (zeros without one), the progress
    ``step / (episode_length - 1)``, and 1 at the junction.

    ## Rewards
    0 before the junction; there +1 for the cued action, -1 otherwise.

    ## Arguments
    :param n_choices: cues and actions, >= 2
    :param episode_length: steps per episode, >= 3
    """

    metadata: dict[str, Any] = {"render_modes": []}

    def __init__(self, n_choices: int = 3, episode_length: int = 12) -> None:
        if not isinstance(n_choices, int) or n_choices < 2:
            raise ValueError(f"n_choices must be an integer >= 2, got {n_choices!r}")
        if not isinstance(episode_length, int) or episode_length < 3:
            raise ValueError(f"episode_length must be an integer >= 3, got {episode_length!r}")
        self.n_choices, self.episode_length = n_choices, episode_length
        self.observation_space = spaces.Box(0.0, 1.0, shape=(n_choices + 2,), dtype=np.float32)
        self.action_space = spaces.Discrete(n_choices)
        self._step = self._cue = self._cue_step = 0

    def _obs(self) -> np.ndarray:
        obs = np.zeros(self.n_choices + 2, dtype=np.float32)
        if self._step == self._cue_step:
            obs[self._cue] = 1.0
        obs[-2] = self._step / (self.episode_length - 1)
        obs[-1] = float(self._step == self.episode_length - 1)
        return obs

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        self._step = 0
        self._cue = int(self.np_random.integers(self.n_choices))
        self._cue_step = int(self.np_random.integers(max(self.episode_length // 2, 1)))
        return self._obs(), {}

    def step(self, action: Any):
        if self._step == self.episode_length - 1:
            correct = int(action) == self._cue
            return self._obs(), 1.0 if correct else -1.0, True, False, {"is_success": correct}
        self._step += 1
        return self._obs(), 0.0, False, False, {}
