"""Experiments, the top library layer: the paper's experiment grid, paper-style tables, the demo.

The evaluation by assimilation lives one layer down, in the torch-free :mod:`sb3_ocean.evaluation`
(re-exported here, and by :mod:`sb3_ocean.experiments.evaluation`, for code written against 0.1.0);
:class:`~sb3_ocean.common.callbacks.AssimilationEvalCallback` is built on it.
"""

from sb3_ocean.evaluation import (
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
