"""What every planner shares: SB3's ``predict`` contract, binding to an env's survey, the factory.

A planner acts like a trained SB3 model, so one evaluation loop (``evaluate_policy``, the
assimilation evaluation) runs both::

    planner = make_planner("greedy_variance", env)
    obs, _ = env.reset(seed=0)
    action, state = planner.predict(obs, deterministic=True)

``observation`` is one vessel's vector ``(obs_dim,)`` (then the action is a 0-d array, as SB3 returns
for an unbatched observation) or the fleet's ``(n_vessels, obs_dim)`` (then ``(n_vessels,)``, one per
vessel, the shape an SB3 model trained on the fleet VecEnv returns); a Dict observation's ``"vector"``
entry is used. Planners that need more than the observation (positions, the forecast, earlier samples)
are bound to the env and read its survey core at predict time; they keep no recurrent ``state`` and
hand the one they are given back, as SB3's feed-forward policies do.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import numpy as np

if TYPE_CHECKING:
    from sb3_ocean.envs.survey import Survey

#: The names :func:`make_planner` accepts.
PLANNERS: tuple[str, ...] = ("random", "lawnmower", "greedy_eta", "greedy_variance", "genetic", "oracle")
#: Planners that read the truth (unattainable at sea): measured for headroom, never in default tables.
TRUTH_AWARE_PLANNERS: tuple[str, ...] = ("oracle",)


@runtime_checkable
class Planner(Protocol):
    """Anything with SB3's ``predict``: classical planners and trained models alike."""

    def predict(
        self,
        observation: np.ndarray | dict[str, np.ndarray],
        state: tuple[np.ndarray, ...] | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray, tuple[np.ndarray, ...] | None]:
        """Actions for ``observation`` and the next recurrent state.

        :param observation: (obs_dim,) or (n, obs_dim), or a Dict observation
        :param state: recurrent state (None for feed-forward policies)
        :param episode_start: (n,) flags of episodes that just started
        :param deterministic: SB3's flag (a learned policy's greedy action)
        """


def survey_of(env: Any) -> Survey:
    """The survey core behind ``env``: a USVSamplingEnv (wrapped or not) or a USVFleetEnv.

    :param env: the environment the planner acts in
    :raises ValueError: when ``env`` has no survey core
    """
    from sb3_ocean.envs.survey import Survey

    candidate = env
    for _ in range(32):  # gymnasium wrappers and PettingZoo wrappers both lead to ``unwrapped``
        survey = getattr(candidate, "survey", None)
        if isinstance(survey, Survey):
            return survey
        inner = getattr(candidate, "unwrapped", None)
        if inner is None or inner is candidate:
            inner = getattr(candidate, "env", None)
        if inner is None or inner is candidate:
            break
        candidate = inner
    raise ValueError(
        f"env must be a USVSamplingEnv or USVFleetEnv (or a wrapper of one) with a survey core, "
        f"got {type(env).__name__}"
    )


class BasePlanner(ABC):
    """A planner bound to one env: checks the observation, asks :meth:`act`, shapes the answer.

    :param env: the env whose survey the planner reads (None only for planners that need none)
    """

    needs_env: bool = True

    def __init__(self, env: Any = None) -> None:
        self.env = env
        self._survey: Survey | None = None
        if env is not None:
            self._survey = survey_of(env)
        elif self.needs_env:
            raise ValueError(f"{type(self).__name__} needs the env it plans for: pass env=")

    @property
    def survey(self) -> Survey:
        """The bound survey core."""
        if self._survey is None:
            raise ValueError(f"{type(self).__name__} is not bound to an env")
        return self._survey

    def predict(
        self,
        observation: np.ndarray | dict[str, np.ndarray],
        state: tuple[np.ndarray, ...] | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, tuple[np.ndarray, ...] | None]:
        """SB3's ``predict``: one action per vessel of ``observation``.

        :param observation: one vessel's vector (obs_dim,), the fleet's (n_vessels, obs_dim), or a Dict
            observation with a ``"vector"`` entry of those shapes
        :param state: handed back unchanged (planners keep their own episode state)
        :param episode_start: ignored: bound planners see the episode start in the survey itself
        :param deterministic: ignored by the deterministic planners; see each planner
        :return: actions, int64, shape () for a single observation or (n,) for a batch, and ``state``
        """
        vector = observation["vector"] if isinstance(observation, dict) else observation
        vector = np.asarray(vector)
        if vector.ndim not in (1, 2) or vector.shape[-1] == 0:
            raise ValueError(
                f"observation must have shape (obs_dim,) or (n_vessels, obs_dim), got {vector.shape}"
            )
        n = 1 if vector.ndim == 1 else vector.shape[0]
        if self._survey is not None:
            survey = self._survey
            if vector.shape[-1] != survey.obs_dim or n != survey.n:
                expected = f"({survey.obs_dim},)" if survey.n == 1 else f"({survey.n}, {survey.obs_dim})"
                raise ValueError(
                    f"observation must be the bound env's: shape {expected} for {survey.n} vessel(s), "
                    f"got {vector.shape}"
                )
            if survey.data is None:
                raise RuntimeError("the bound env has not been reset: call env.reset() before predict")
            if survey.done:
                raise RuntimeError("the bound env's episode is over: reset it before predict")
        actions = np.asarray(self.act(n, deterministic), dtype=np.int64).reshape(n)
        return (actions[0].reshape(()) if vector.ndim == 1 else actions), state

    @abstractmethod
    def act(self, n: int, deterministic: bool) -> np.ndarray:
        """One action per vessel for the bound survey's current state, (n,).

        :param n: vessels in the observation
        :param deterministic: SB3's flag, passed through
        """


def make_planner(name: str, env: Any, **kwargs: Any) -> BasePlanner:
    """Build the planner ``name`` bound to ``env``.

    :param name: one of :data:`PLANNERS`
    :param env: the env it acts in
    :param kwargs: the planner's own parameters (e.g. ``seed``, ``population``, ``spacing_cells``)
    """
    from sb3_ocean.planners.genetic import GeneticPlanner
    from sb3_ocean.planners.greedy import GreedyEtaPlanner, GreedyVariancePlanner, OraclePlanner
    from sb3_ocean.planners.lawnmower import LawnmowerPlanner
    from sb3_ocean.planners.random_planner import RandomPlanner

    classes: dict[str, type[BasePlanner]] = {
        "random": RandomPlanner,
        "lawnmower": LawnmowerPlanner,
        "greedy_eta": GreedyEtaPlanner,
        "greedy_variance": GreedyVariancePlanner,
        "genetic": GeneticPlanner,
        "oracle": OraclePlanner,
    }
    if name not in classes:
        raise ValueError(f"planner name must be one of {list(PLANNERS)}, got {name!r}")
    return classes[name](env, **kwargs)
