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

import inspect
from abc import ABC, abstractmethod
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, ClassVar, Protocol, TypeVar, runtime_checkable

import numpy as np

if TYPE_CHECKING:
    from sb3_ocean.envs.survey import Survey

_REGISTRY: dict[str, type[BasePlanner]] = {}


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


def env_attribute(env: Any, name: str, kind: type) -> Any:
    """The first attribute ``name`` of type ``kind`` on ``env`` or the envs it wraps, or None.

    :param env: an env, possibly wrapped (gymnasium and PettingZoo wrappers both lead to ``unwrapped``
        or ``env``)
    :param name: the attribute, e.g. ``"survey"``
    :param kind: the type it must have
    """
    candidate = env
    for _ in range(32):
        value = getattr(candidate, name, None)
        if isinstance(value, kind):
            return value
        inner = getattr(candidate, "unwrapped", None)
        if inner is None or inner is candidate:
            inner = getattr(candidate, "env", None)
        if inner is None or inner is candidate:
            break
        candidate = inner
    return None


def survey_of(env: Any) -> Survey:
    """The survey core behind ``env``: a USVSamplingEnv (wrapped or not) or a USVFleetEnv.

    :param env: the environment the planner acts in
    :raises ValueError: when ``env`` has no survey core
    """
    from sb3_ocean.envs.survey import Survey

    survey = env_attribute(env, "survey", Survey)
    if survey is not None:
        return survey
    raise ValueError(
        f"env must be a USVSamplingEnv or USVFleetEnv (or a wrapper of one) with a survey core, "
        f"got {type(env).__name__}"
    )


class BasePlanner(ABC):
    """A planner bound to one env: checks the observation, asks :meth:`act`, shapes the answer.

    Each registered subclass declares its name and capabilities as class attributes, which
    :func:`make_planner` and the evaluation read (nothing is found out by trying):

    - ``name``: the registry name (:func:`register_planner`);
    - ``needs_env``: whether it must be bound to an env (only the random baseline needs none);
    - ``accepts_seed``: whether its constructor takes a ``seed`` (a stochastic planner); the others
      are deterministic;
    - ``needs_truth``: whether it reads the nature run (unattainable at sea: measured for headroom,
      never part of the default tables).

    :param env: the env whose survey the planner reads (None only for planners that need none)
    """

    name: ClassVar[str] = ""
    needs_env: ClassVar[bool] = True
    accepts_seed: ClassVar[bool] = False
    needs_truth: ClassVar[bool] = False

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


PlannerT = TypeVar("PlannerT", bound=type[BasePlanner])


def register_planner(cls: PlannerT) -> PlannerT:
    """Class decorator: make ``cls`` buildable by :func:`make_planner` under ``cls.name``.

    :param cls: a :class:`BasePlanner` subclass with a non-empty, unused ``name``
    """
    if not cls.name or not isinstance(cls.name, str):
        raise ValueError(f"{cls.__name__}.name must be a non-empty string, got {cls.name!r}")
    if cls.name in _REGISTRY and _REGISTRY[cls.name] is not cls:
        raise ValueError(f"planner name {cls.name!r} is already registered by {_REGISTRY[cls.name].__name__}")
    if cls.accepts_seed and "seed" not in inspect.signature(cls.__init__).parameters:
        raise ValueError(f"{cls.__name__}.accepts_seed is True but its constructor takes no seed")
    _REGISTRY[cls.name] = cls
    return cls


def planner_names(keep: Callable[[type[BasePlanner]], bool] | None = None) -> tuple[str, ...]:
    """Registered planner names: the attainable ones in registration order, then the truth-aware ones.

    :param keep: only the classes for which ``keep(cls)`` is true (e.g. ``lambda c: c.needs_truth``)
    """
    classes = sorted(_REGISTRY.values(), key=lambda c: c.needs_truth)  # stable: registration order kept
    return tuple(c.name for c in classes if keep is None or keep(c))


def planner_class(name: str) -> type[BasePlanner]:
    """The class registered under ``name``.

    :param name: one of :func:`planner_names`
    :raises ValueError: an unknown name
    """
    cls = _REGISTRY.get(name) if isinstance(name, str) else None
    if cls is None:
        raise ValueError(f"planner name must be one of {list(planner_names())}, got {name!r}")
    return cls


def planner_parameters(name: str) -> tuple[str, ...]:
    """The keyword parameters of planner ``name`` besides ``env`` (``seed`` included where it takes one).

    :param name: one of :func:`planner_names`
    """
    signature = inspect.signature(planner_class(name).__init__)
    return tuple(p for p in signature.parameters if p not in ("self", "env"))


def make_planner(name: str, env: Any, *, seed: int | None = None, **kwargs: Any) -> BasePlanner:
    """Build the planner ``name`` bound to ``env``.

    :param name: one of :func:`planner_names` (``sb3_ocean.planners.PLANNERS``)
    :param env: the env it acts in
    :param seed: seed of a stochastic planner (``accepts_seed``); a deterministic planner takes none
    :param kwargs: the planner's own parameters (e.g. ``population``, ``spacing_cells``), see
        :func:`planner_parameters`
    :raises ValueError: an unknown name, a seed for a deterministic planner, or an unknown parameter
    """
    cls = planner_class(name)
    allowed = planner_parameters(name)
    if seed is not None:
        if not cls.accepts_seed:
            raise ValueError(
                f"planner {name!r} is deterministic and takes no seed; its parameters: {list(allowed)}"
            )
        kwargs["seed"] = seed
    unknown = sorted(set(kwargs) - set(allowed))
    if unknown:
        raise ValueError(f"planner {name!r} takes no parameter(s) {unknown}; allowed: {list(allowed)}")
    return cls(env, **kwargs)
