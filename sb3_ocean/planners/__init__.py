"""Classical planners, the baselines beside the learned policies, all behind SB3's ``predict``.

``make_planner(name, env, *, seed=None, **kwargs)`` with ``name`` one of :data:`PLANNERS`:
``"random"`` (the paper's baseline), ``"lawnmower"`` (boustrophedon), ``"greedy_eta"`` (eq. 10 at the
next sample), ``"greedy_variance"`` (largest drop of tr(Pa)), ``"genetic"`` (a GA over heading
sequences) and the truth-aware ``"oracle"`` (:data:`TRUTH_AWARE_PLANNERS`). Each planner module
registers its classes (:func:`~sb3_ocean.planners.base.register_planner`) with their declared
capabilities (``accepts_seed``, ``needs_truth``, ``needs_env``); importing this package imports them all.

:class:`~sb3_ocean.planners.rollout.RolloutPlanner` (one vessel) improves a base policy, a trained model
or one of these planners, by simulating each move with it to the end of the episode in a copy of the
env that believes the forecast; it is built directly, not by name.
"""

from sb3_ocean.planners.base import (
    BasePlanner,
    Planner,
    make_planner,
    planner_class,
    planner_names,
    planner_parameters,
    register_planner,
    survey_of,
)

# Import order is registration order, the order of PLANNERS: the paper's baseline first, then by
# sophistication (the truth-aware oracle goes last whatever the order).
# isort: off
from sb3_ocean.planners.random_planner import RandomPlanner
from sb3_ocean.planners.lawnmower import LawnmowerPlanner
from sb3_ocean.planners.greedy import GreedyEtaPlanner, GreedyVariancePlanner, OraclePlanner
from sb3_ocean.planners.genetic import GeneticPlanner

# isort: on
from sb3_ocean.planners.rollout import RolloutPlanner  # not registered: it wraps a base policy

#: The names :func:`make_planner` accepts: the attainable planners, then the truth-aware ones.
PLANNERS: tuple[str, ...] = planner_names()
#: Planners that read the truth (unattainable at sea): measured for headroom, never in default tables.
TRUTH_AWARE_PLANNERS: tuple[str, ...] = planner_names(lambda cls: cls.needs_truth)

__all__ = [
    "PLANNERS",
    "TRUTH_AWARE_PLANNERS",
    "BasePlanner",
    "GeneticPlanner",
    "GreedyEtaPlanner",
    "GreedyVariancePlanner",
    "LawnmowerPlanner",
    "OraclePlanner",
    "Planner",
    "RandomPlanner",
    "RolloutPlanner",
    "make_planner",
    "planner_class",
    "planner_names",
    "planner_parameters",
    "register_planner",
    "survey_of",
]
