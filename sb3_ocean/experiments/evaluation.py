"""Compatibility re-export: the evaluation moved to the torch-free :mod:`sb3_ocean.evaluation` layer."""

from sb3_ocean.evaluation import (
    METRICS,
    SCENARIO_CACHE_SIZE,
    AssimilationEvaluation,
    AssimilationEvaluator,
    MetricSummary,
    PlannerFactory,
    ScenarioScore,
    bind_policy,
    clear_scenario_cache,
    episode_seed,
    eval_scenarios,
    evaluate_assimilation,
)

__all__ = [
    "METRICS",
    "SCENARIO_CACHE_SIZE",
    "AssimilationEvaluation",
    "AssimilationEvaluator",
    "MetricSummary",
    "PlannerFactory",
    "ScenarioScore",
    "bind_policy",
    "clear_scenario_cache",
    "episode_seed",
    "eval_scenarios",
    "evaluate_assimilation",
]
