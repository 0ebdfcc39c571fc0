"""Classical planners, the baselines beside the learned policies, all behind SB3's ``predict``.

``make_planner(name, env, **kwargs)`` with ``name`` one of :data:`PLANNERS`: ``"random"`` (the paper's
baseline), ``"lawnmower"`` (boustrophedon), ``"greedy_eta"`` (eq. 10 at the next sample),
``"greedy_variance"`` (largest drop of tr(Pa)), ``"genetic"`` (a GA over heading sequences).
"""

from sb3_ocean.planners.base import PLANNERS, BasePlanner, Planner, make_planner, survey_of
from sb3_ocean.planners.genetic import GeneticPlanner
from sb3_ocean.planners.greedy import GreedyEtaPlanner, GreedyVariancePlanner
from sb3_ocean.planners.lawnmower import LawnmowerPlanner
from sb3_ocean.planners.random_planner import RandomPlanner

__all__ = [
    "PLANNERS",
    "BasePlanner",
    "GeneticPlanner",
    "GreedyEtaPlanner",
    "GreedyVariancePlanner",
    "LawnmowerPlanner",
    "Planner",
    "RandomPlanner",
    "make_planner",
    "survey_of",
]
