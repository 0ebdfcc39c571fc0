"""Experiments: assimilation evaluation of policies, the paper's experiment grid, paper-style tables.

:class:`AssimilationEvalCallback`, the SB3 callback built on this evaluation, lives with the other
callbacks in :mod:`sb3_ocean.common.callbacks`, so that this package imports neither torch nor SB3.
"""

from sb3_ocean.experiments.evaluation import (
    METRICS,
    AssimilationEvaluation,
    AssimilationEvaluator,
    MetricSummary,
    ScenarioScore,
    bind_policy,
    episode_seed,
    eval_scenarios,
    evaluate_assimilation,
)
from sb3_ocean.experiments.grid import (
    ALGORITHMS,
    CellResult,
    GridCell,
    evaluate_cell,
    experiment_grid,
    grid_tables,
    run_grid,
)
from sb3_ocean.experiments.tables import (
    PAPER_COLUMNS,
    PAPER_ROWS,
    PaperTable,
    TableEntry,
    build_tables,
    tables_markdown,
)

__all__ = [
    "ALGORITHMS",
    "METRICS",
    "PAPER_COLUMNS",
    "PAPER_ROWS",
    "AssimilationEvaluation",
    "AssimilationEvaluator",
    "CellResult",
    "GridCell",
    "MetricSummary",
    "PaperTable",
    "ScenarioScore",
    "TableEntry",
    "bind_policy",
    "build_tables",
    "episode_seed",
    "eval_scenarios",
    "evaluate_assimilation",
    "evaluate_cell",
    "experiment_grid",
    "grid_tables",
    "run_grid",
    "tables_markdown",
]
