"""Greedy planners: each step, each vessel takes the safe move whose next sample scores best.

- :class:`GreedyEtaPlanner` scores a move by the paper's eq. (10) reward of eta at its next sample;
- :class:`GreedyVariancePlanner` by the drop in total analysis error variance tr(Pa) its sample brings
  given every sample so far, under the configured B (static, ensemble or hybrid: the flow-dependent B
  of the flow twins), from the incremental analysis's ``candidate_variance_drops`` (the
  assimilation's own numerics);
- :class:`OraclePlanner` by the drop in analysis RMSE against the *truth* its (noise-free) sample
  would bring: unattainable at sea, it measures how much a one-step planner could gain at most.

Fleets choose vessel by vessel (vessel 0 first): a vessel keeps ``safety_distance_cells`` clear of
where the earlier ones chose to go, and the variance planner counts their chosen samples as taken.
Both only take moves after which a legal move remains for ``lookahead`` steps, so they never make an
illegal move unless every move from a state is illegal.
"""

from __future__ import annotations

import copy
from typing import Any

import numpy as np

from sb3_ocean.assimilation.config import AssimilationConfig
from sb3_ocean.assimilation.ensemble_sequential import sequential_analysis
from sb3_ocean.envs.assimilation_reward import assimilation_config_for
from sb3_ocean.envs.rewards import gradient_reward
from sb3_ocean.planners.base import BasePlanner, register_planner
from sb3_ocean.planners.moves import MoveProbe, pick_moves, ranked_moves


def _check_lookahead(name: str, lookahead: Any) -> int:
    if isinstance(lookahead, bool) or not isinstance(lookahead, (int, np.integer)) or lookahead < 0:
        raise ValueError(f"{name} lookahead must be an int >= 0 (steps), got {lookahead!r}")
    return int(lookahead)


@register_planner
class GreedyEtaPlanner(BasePlanner):
    """Each vessel takes the safe move with the largest eq. (10) reward of eta at its next sample.

    :param env: the env it acts in
    :param lookahead: steps for which a legal move must remain after the chosen one, >= 0
    """

    name = "greedy_eta"

    def __init__(self, env: Any, lookahead: int = 2) -> None:
        super().__init__(env)
        self.lookahead = _check_lookahead("GreedyEtaPlanner", lookahead)
        self._probe = MoveProbe(self.survey)

    def act(self, n: int, deterministic: bool) -> np.ndarray:
        """The greedy-on-eta actions, (n,).

        :param n: vessels (the bound survey's)
        :param deterministic: ignored: the planner is deterministic
        """
        survey = self.survey
        moves, preferred = ranked_moves(self._probe, self.lookahead)
        r_grad = gradient_reward(moves.eta)
        return pick_moves(moves, preferred, lambda v, chosen: r_grad[v], survey.config.safety_distance_cells)


class _Lookahead:
    """The episode's analysis plus this step's already chosen samples, copied on the first addition."""

    def __init__(self, analysis: Any) -> None:
        self.analysis = analysis
        self.added = 0
        self._copied = False

    def add(self, sample: np.ndarray) -> None:
        if not self._copied:
            self.analysis, self._copied = copy.deepcopy(self.analysis), True
        self.analysis.add(sample)
        self.added += 1


@register_planner
class GreedyVariancePlanner(BasePlanner):
    """Each vessel takes the safe move whose sample most reduces tr(Pa) given all samples so far.

    The planner keeps its own truth-free :class:`SequentialAnalysis` of the episode's samples (read from
    the survey's tracks at each predict), so a step costs one incremental update plus one candidate
    look-ahead per vessel.

    :param env: the env it acts in
    :param lookahead: steps for which a legal move must remain after the chosen one, >= 0
    :param assimilation: the analysis error model (default: the env's, see
        :func:`~sb3_ocean.envs.assimilation_reward.assimilation_config_for`); use the evaluation's
    """

    name = "greedy_variance"

    def __init__(self, env: Any, lookahead: int = 2, assimilation: AssimilationConfig | None = None) -> None:
        super().__init__(env)
        self.lookahead = _check_lookahead("GreedyVariancePlanner", lookahead)
        if assimilation is not None and not isinstance(assimilation, AssimilationConfig):
            raise ValueError(
                f"GreedyVariancePlanner assimilation must be an AssimilationConfig or None, "
                f"got {type(assimilation).__name__}"
            )
        default = assimilation_config_for(self.survey.config)
        self.assimilation = default if assimilation is None else assimilation
        self._probe = MoveProbe(self.survey)
        self._analysis: Any = None
        self._seen = np.zeros(0)

    def _synced_analysis(self) -> Any:
        """The analysis of the survey's tracks so far, rebuilt when a new episode started."""
        survey = self.survey
        tracks = survey.tracks
        seen = self._seen.size
        if self._analysis is None or tracks.size < seen or not np.array_equal(tracks[:seen], self._seen):
            data = survey.data
            assert data is not None
            truth = self.needs_truth  # the oracle scores against the truth; the others never see it
            self._analysis = sequential_analysis(data.scenario, self.assimilation, with_truth=truth)
            seen = 0
        if tracks.size > seen:
            self._analysis.add(tracks[seen:])
        self._seen = tracks
        return self._analysis

    def act(self, n: int, deterministic: bool) -> np.ndarray:
        """The greedy-on-variance actions, (n,).

        :param n: vessels (the bound survey's)
        :param deterministic: ignored: the planner is deterministic
        """
        survey = self.survey
        analysis = self._synced_analysis()
        moves, preferred = ranked_moves(self._probe, self.lookahead)
        frame = survey.frame + 1
        work = _Lookahead(analysis)

        def score(v: int, chosen: np.ndarray) -> np.ndarray:
            # The earlier vessels' chosen samples count as taken: add them to a copy, one vessel at a time.
            for u in range(work.added, v):
                work.add(self._samples(moves.end[u, chosen[u]][None], frame, u))
            return self._gains(work.analysis, self._samples(moves.end[v], frame, v))

        return pick_moves(moves, preferred, score, survey.config.safety_distance_cells)

    def _samples(self, pos: np.ndarray, frame: int, vessel: int) -> np.ndarray:
        """The samples vessel ``vessel`` would take at ``pos`` (k, 2) on ``frame``: background values."""
        return self.survey.hypothetical_samples(pos, frame, vessel)

    def _gains(self, analysis: Any, candidates: np.ndarray) -> np.ndarray:
        """The score of each candidate sample given ``analysis``: its drop of tr(Pa), K^2."""
        return np.asarray(analysis.candidate_variance_drops(candidates))


@register_planner
class OraclePlanner(GreedyVariancePlanner):
    """Truth-aware one-step oracle: each vessel takes the safe move whose sample, at its true value,
    most lowers the analysis RMSE against the truth given every sample so far.

    **Unattainable**: it reads the nature run, which no vessel has. It measures the headroom of
    one-step adaptation (how much a planner that knew where the forecast is wrong could gain) and is
    never part of the default tables.

    :param env: the env it acts in
    :param lookahead: steps for which a legal move must remain after the chosen one, >= 0
    :param assimilation: the analysis error model (default: the env's)
    """

    name = "oracle"
    needs_truth = True

    def _samples(self, pos: np.ndarray, frame: int, vessel: int) -> np.ndarray:
        """The samples at their true (noise-free) values."""
        rows = super()._samples(pos, frame, vessel)
        data = self.survey.data
        assert data is not None
        rows["value"] = _bilinear(data.scenario.truth[frame], self.survey, pos)
        return rows

    def _gains(self, analysis: Any, candidates: np.ndarray) -> np.ndarray:
        """The drop of analysis RMSE against the truth each candidate alone would bring, K."""
        return np.array([copy.deepcopy(analysis).add(candidates[j : j + 1])["rmse_drop"]
                         for j in range(candidates.size)])


def _bilinear(field: np.ndarray, survey: Any, pos: np.ndarray) -> np.ndarray:
    from sb3_ocean.ocean.grid import bilinear_weights

    pos = np.asarray(pos, dtype=np.float64).reshape(-1, 2)
    index, weight = bilinear_weights(survey.grid, pos[:, 0], pos[:, 1])
    return (field.reshape(-1)[index] * weight).sum(axis=1)
