"""Information features of the observation: what each move's sample would add to the analysis.

With ``SurveyConfig(information=True)`` each vessel's vector observation ends with, per action, the drop
in total analysis error variance tr(Pa) that the sample of that move would bring given every sample so
far (the look-ahead of the greedy-variance planner), under the survey's B
(:func:`~sb3_ocean.envs.assimilation_reward.assimilation_config_for`: the flow-dependent ensemble B of
the flow twins). Units: the reward's reference sample (a fresh sample in open water is about 1),
clipped to [0, 1]. A vessel then sees where the forecast is uncertain, which the eta field of the paper
does not tell it. The drops are computed vessel by vessel against the samples taken so far (not the
other vessels' choices of the same step).

When the reward is the variance assimilation reward with the same B, its analysis of the episode is
read, not rebuilt.

With ``observation="dict"`` the patch gains a fourth channel: the analysis error std of the next frame
given every sample so far, exact at each cell of the patch (not on the reward's verification lattice),
as ``clip(std / (2 std_ref), 0, 1) * 255`` with ``std_ref`` the window's mean background error std
(``sqrt(tr(B) / (T P))``; 128 is a cell as uncertain as the average cell before any sample), 0 on land
and off the box. A map of where the forecast is still uncertain, for a ``CnnPolicy``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from sb3_ocean.assimilation.ensemble_sequential import sequential_analysis
from sb3_ocean.envs.assimilation_reward import AssimilationReward, assimilation_config_for, reference_sample
from sb3_ocean.ocean.scenario import TRUTH_FRAMES

if TYPE_CHECKING:
    from sb3_ocean.envs.config import SurveyConfig
    from sb3_ocean.envs.rewards import StepOutcome
    from sb3_ocean.envs.survey import Survey


class InformationFeatures:
    """The per-action variance drops of a survey's episode.

    :param config: the survey configuration
    """

    def __init__(self, config: SurveyConfig) -> None:
        self.assimilation = assimilation_config_for(config)
        self._analysis: Any = None
        self._own = True
        self.norm = float("nan")
        self._state_index = np.zeros(0, dtype=np.int64)
        self._std_ref = float("nan")

    def reset(self, survey: Survey, reward: Any) -> None:
        """Start the episode's analysis (or share the reward's) from the frame-0 samples."""
        data = survey.data
        if data is None:
            raise RuntimeError("InformationFeatures.reset needs a survey after reset")
        shared = (
            isinstance(reward, AssimilationReward)
            and reward.metric == "variance"
            and reward.assimilation == self.assimilation
        )
        if shared:
            self._analysis, self._own = reward.analysis, False
        else:
            self._analysis, self._own = sequential_analysis(data.scenario, self.assimilation), True
        space = self._analysis.space
        self._state_index = space.state_index
        n_state = self._analysis.times_h.size * space.n_cells
        self._std_ref = float(np.sqrt(self._analysis.prior_trace / n_state))
        if self._own:
            self.norm = float(self._analysis.candidate_variance_drops(reference_sample(survey))[0])
            self._analysis.add(survey.tracks)
        else:
            self.norm = reward.norm

    def step(self, outcome: StepOutcome) -> None:
        """Assimilate the step's samples (the reward's analysis already has them)."""
        if self._own:
            self._analysis.add(outcome.samples)

    def std_patches(self, survey: Survey) -> np.ndarray:
        """The posterior-std channel of each vessel's patch (see the module doc), uint8 (n, 1, P, P)."""
        data = survey.data
        assert data is not None
        p = survey.config.patch_size
        ny, nx = data.scenario.grid.shape
        frame = min(survey.frame + 1, TRUTH_FRAMES - 1)
        corner = survey.patch_corners()  # (n, 2) grid x, y
        gx = corner[:, 0, None, None] + np.arange(p)[None, None, :]  # (n, 1, P)
        gy = corner[:, 1, None, None] + np.arange(p)[None, :, None]  # (n, P, 1)
        inside = (gx >= 0) & (gx < nx) & (gy >= 0) & (gy < ny)  # (n, P, P)
        flat = np.where(inside, np.clip(gy, 0, ny - 1) * nx + np.clip(gx, 0, nx - 1), 0)
        position = self._state_index[flat]
        sea = inside & (position >= 0)
        wanted, inverse = np.unique(position[sea], return_inverse=True)
        std = np.sqrt(self._analysis.posterior_variance(frame, wanted))
        out = np.zeros((survey.n, 1, p, p), dtype=np.uint8)
        scaled = np.clip(std / (2.0 * self._std_ref), 0.0, 1.0) * 255.0
        out[:, 0][sea] = np.rint(scaled[inverse]).astype(np.uint8)
        return out

    def relative_drops(self, survey: Survey) -> np.ndarray:
        """Each vessel's per-action variance drops in units of the reference sample, before the
        observation's clip to [0, 1], (n, actions)."""
        drops = self._analysis.candidate_variance_drops(survey.candidate_samples()) / self.norm
        return drops.reshape(survey.n, -1)

    def fill(self, vectors: np.ndarray, survey: Survey) -> None:
        """Write the drops into the observation vectors (n, obs_dim) in place; zeros once done."""
        where = survey.layout["variance_drop"]
        if survey.done:
            vectors[:, where] = 0.0
            return
        vectors[:, where] = np.clip(self.relative_drops(survey), 0.0, 1.0)
