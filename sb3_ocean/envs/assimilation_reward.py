"""The assimilation-aware reward: a sample is worth what it does to the analysis.

Registered as ``reward="assimilation"`` (truth-free: the drop in total analysis error variance
tr(Pa)) and ``reward="assimilation_rmse"`` (the drop in analysis RMSE against the truth, an OSSE-only
signal). Every step the fleet's new samples are added to a
:class:`~sb3_ocean.assimilation.sequential.SequentialAnalysis` of the episode, so the update is
incremental and a sample that repeats what is already known (another vessel's sample nearby, or the
vessel's own earlier ones, the space-time background covariance links them) earns little by
construction. The penalties of eq. (11)-(12) and the collision term are those of
:class:`~sb3_ocean.envs.rewards.PaperReward`, read from its terms, not re-implemented.

Credit within a step (fleet). The vessels' samples are added one at a time and each vessel earns its
marginal contribution given every sample before it: the earlier frames' and those of the vessels
added before it in this step. The marginal drops telescope, so the fleet's per-step total equals the
joint drop of the step's samples exactly. The order rotates with the frame (frame ``f`` starts with
vessel ``f mod n``), so that no vessel is systematically first: being first is worth more when two
vessels sample close together.

Scale. Rewards are expressed in units of a *reference sample*: the drop a lone sample brings to the
prior, taken at the sea cell nearest the box centre at the middle frame (the most a single sample
removes in open water, since the middle frame has neighbours in time on both sides). So a fresh sample
far from the others earns about 1 and a repeated one near 0, per vessel and step:

- variance: ``r = (tr(Pa)_before - tr(Pa)_after) / norm`` with ``norm`` = the reference sample's
  variance drop, K^2 (about 226 sigma_b^2 on the default 50 x 50 x 21 window, L = 40 km, tau = 72 h);
- RMSE: ``r = (RMSE_before - RMSE_after) / norm`` with ``norm = sigma_b - sqrt(sigma_b^2 - v / N)``,
  the drop of the *expected* RMSE ``sqrt(tr(Pa) / N)`` that the reference variance drop ``v`` brings
  (N = sea cells x frames), K. This reward is negative when a sample's noise pulls the analysis away
  from the truth.

The frame-0 samples taken at reset are assimilated at reset and earn nothing (a reset has no reward),
so an episode's rewards without penalties sum to ``(tr(Pa_0) - tr(Pa_T)) / norm``, with ``Pa_0`` the
analysis of the frame-0 samples and ``Pa_T`` that of the whole track.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from sb3_ocean.assimilation.config import AssimilationConfig, twin_assimilation_config
from sb3_ocean.assimilation.ensemble_sequential import sequential_analysis
from sb3_ocean.envs.rewards import PaperReward, StepOutcome, register_reward
from sb3_ocean.ocean.samples import empty_samples

if TYPE_CHECKING:
    from sb3_ocean.envs.config import SurveyConfig
    from sb3_ocean.envs.survey import Survey

#: What the assimilation reward measures: ``"variance"`` (tr(Pa), truth-free) or ``"rmse"`` (vs truth).
METRICS: tuple[str, ...] = ("variance", "rmse")
#: The PaperReward terms that are penalties (everything but r_grad of eq. 10).
PENALTY_TERMS: tuple[str, ...] = ("meas", "obst", "collision")


def assimilation_config_for(config: SurveyConfig) -> AssimilationConfig:
    """The analysis error model matching a survey: its twin's B, with R from the sensor noise.

    B is the one that matches the scenario generator's twin in the survey's season
    (:func:`~sb3_ocean.assimilation.config.twin_assimilation_config`: static for the homogeneous twin,
    hybrid ensemble + static for the flow twins). The observation error of the analysis is the env's
    sensor noise ``obs_error_std`` when that is positive; with a noiseless sensor R keeps its default
    (0.1 K), which also carries the representativeness error of a point against a cell and keeps
    ``H B H^T + R`` well conditioned. The env's reward, the planners and the evaluator all use this.

    :param config: the survey configuration
    """
    sensor = float(config.obs_error_std)
    obs_error_std = sensor if sensor > 0 else AssimilationConfig().obs_error_std
    return twin_assimilation_config(config.generator, config.season, obs_error_std)


def reference_sample(survey: Survey) -> np.ndarray:
    """The reference sample of the reward's scale: the sea cell nearest the box centre, middle frame.

    :param survey: a survey after reset
    :return: one SAMPLE_DTYPE row, shape (1,)
    """
    data = survey.data
    if data is None:
        raise RuntimeError("reference_sample needs a survey after reset")
    scenario = data.scenario
    ny, nx = scenario.shape
    j, i = np.nonzero(scenario.sea)
    nearest = int(np.argmin((i - (nx - 1) / 2.0) ** 2 + (j - (ny - 1) / 2.0) ** 2))
    x, y = float(i[nearest]), float(j[nearest])
    frame = scenario.n_frames // 2
    row = empty_samples(1)
    lon, lat = scenario.grid.xy_to_lonlat(x, y)
    row["frame"] = frame
    row["time_h"] = scenario.truth_times_h[frame]
    row["lon"], row["lat"], row["x"], row["y"] = lon, lat, x, y
    row["value"] = row["background"] = data.forecast[frame, j[nearest] * nx + i[nearest]]
    return row


class AssimilationReward:
    """Reward of each vessel: the drop in analysis error variance (or RMSE) its sample brings.

    See the module docstring for the credit order and the scale. ``terms`` holds ``"assimilation"``
    (the scaled drop) and the paper reward's penalties ``"meas"``, ``"obst"``, ``"collision"``.

    :param config: the survey configuration (``penalty``, ``obs_error_std``)
    :param metric: one of :data:`METRICS`
    :param assimilation: the analysis error model; default :func:`assimilation_config_for`
    """

    def __init__(
        self, config: SurveyConfig, metric: str = "variance", assimilation: AssimilationConfig | None = None
    ) -> None:
        if metric not in METRICS:
            raise ValueError(f"AssimilationReward metric must be one of {list(METRICS)}, got {metric!r}")
        if assimilation is not None and not isinstance(assimilation, AssimilationConfig):
            raise ValueError(
                f"AssimilationReward assimilation must be an AssimilationConfig or None, "
                f"got {type(assimilation).__name__}"
            )
        self.metric = metric
        self.assimilation = assimilation_config_for(config) if assimilation is None else assimilation
        self._penalties = PaperReward(config)
        self._terms: dict[str, np.ndarray] = {}
        self._analysis: Any = None
        #: The reward's unit: the reference sample's variance drop (K^2) or expected-RMSE drop (K).
        self.norm = float("nan")

    @property
    def analysis(self) -> Any:
        """The episode's analysis of every sample so far (read-only use)."""
        if self._analysis is None:
            raise RuntimeError("AssimilationReward used before reset")
        return self._analysis

    def reset(self, survey: Survey) -> None:
        """Start the episode's analysis and assimilate the frame-0 samples (they earn nothing).

        :param survey: the survey state after reset
        """
        data = survey.data
        if data is None:
            raise RuntimeError("AssimilationReward.reset needs a survey after reset")
        scenario = data.scenario
        # The background on the truth frames is the forecast interpolated in time (what assimilate()
        # applies), and B is the configured one, so the episode's analysis is the one the evaluation
        # scores (on the verification lattice for an ensemble or hybrid B).
        analysis = sequential_analysis(scenario, self.assimilation, with_truth=self.metric == "rmse")
        # B depends only on the grid, sea, frames and error model, so the reference drop is the same for
        # every scenario on one grid without land; it is taken from the empty analysis, before any sample.
        v_ref = float(analysis.candidate_variance_drops(reference_sample(survey))[0])
        if self.metric == "variance":
            self.norm = v_ref
        else:
            n_state = scenario.sea.sum() * scenario.truth.shape[0]
            sigma_b2 = analysis.prior_trace / n_state  # the mean prior variance (sigma_b**2 for static B)
            self.norm = float(np.sqrt(sigma_b2) - np.sqrt(sigma_b2 - v_ref / n_state))
        analysis.add(survey.tracks)
        self._analysis = analysis
        self._terms = {}

    def __call__(self, survey: Survey, outcome: StepOutcome) -> np.ndarray:
        """Per-vessel scaled drop plus the paper's penalties, shape (n,).

        :param survey: the survey state after the step
        :param outcome: what the step did
        """
        analysis = self.analysis
        n = outcome.samples.size
        drop = np.zeros(n)
        # Marginal contributions in a rotating order: they telescope to the joint drop of the step.
        order = np.roll(np.arange(n), -(outcome.frame % n))
        if self.metric == "variance":
            # One joint update; its per-sample shares are the marginal drops in the order passed.
            drop[order] = analysis.add(outcome.samples[order])["variance_drops"]
        else:
            for v in order:  # the RMSE drop of each sample needs the mean after the ones before it
                drop[v] = analysis.add(outcome.samples[v : v + 1])["rmse_drop"]
        gain = drop / self.norm
        self._penalties(survey, outcome)
        paper = self._penalties.terms
        self._terms = {"assimilation": gain, **{name: paper[name] for name in PENALTY_TERMS}}
        return gain + sum(paper[name] for name in PENALTY_TERMS)

    @property
    def terms(self) -> dict[str, np.ndarray]:
        """The parts of the last reward: ``assimilation``, ``meas``, ``obst``, ``collision``, each (n,)."""
        return self._terms


def _variance_reward(config: SurveyConfig) -> AssimilationReward:
    return AssimilationReward(config, metric="variance")


def _rmse_reward(config: SurveyConfig) -> AssimilationReward:
    return AssimilationReward(config, metric="rmse")


register_reward("assimilation", _variance_reward)
register_reward("assimilation_rmse", _rmse_reward)
