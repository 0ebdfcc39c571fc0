"""Assimilation of survey samples (numpy/scipy only): optimal interpolation / 3D-Var over the window,
its diagnostics (posterior variance, tr(Pa)/tr(B), DFS), scores against the truth, and the incremental
form behind the assimilation-aware reward.
"""

from sb3_ocean.assimilation.config import CORRELATIONS, AssimilationConfig
from sb3_ocean.assimilation.localization import gaspari_cohn
from sb3_ocean.assimilation.metrics import AssimilationResult, assimilate, reduction_percent, rmse
from sb3_ocean.assimilation.oi import Analysis, analysis
from sb3_ocean.assimilation.sequential import SequentialAnalysis

__all__ = [
    "CORRELATIONS",
    "Analysis",
    "AssimilationConfig",
    "AssimilationResult",
    "SequentialAnalysis",
    "analysis",
    "assimilate",
    "gaspari_cohn",
    "reduction_percent",
    "rmse",
]
