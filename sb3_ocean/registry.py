"""The paper's settings and the algorithms, listed once.

Every other module reads these tables: the env ids registered with gymnasium (``envs/registration.py``),
the rl_zoo3 glue (``zoo``), the command line, the paper's tables and grid, the demo. This module imports
nothing of the package, so every layer may read it; classes are named by import path and loaded only
when asked for (:func:`algorithm_class`), so reading the tables costs no torch.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from typing import Any

__all__ = [
    "ALGORITHMS",
    "PAPER_ALGORITHMS",
    "PAPER_SETTINGS",
    "SETTINGS",
    "SURVEY_SETTINGS",
    "AlgorithmSpec",
    "PaperSetting",
    "algorithm_class",
    "fleet_settings",
    "setting_of_env",
    "setting_of_row",
    "survey_setting_of_row",
]


@dataclass(frozen=True)
class PaperSetting:
    """One row of the paper's Tables 3-6 and the env it runs on.

    :param row: the table row key (``"single"``, ``"single_obs"``, ...)
    :param setting: the scenario setting, ``envs/<setting>.yaml``
    :param env_id: the id registered with gymnasium (a fleet id exists there only for rl_zoo3's id
        check: the fleet is a PettingZoo env)
    :param n_vessels: vessels of the fleet, >= 1
    :param barrier: whether the setting has the paper's barrier
    :param recipe: whether this is the learning recipe's version of the row (assimilation reward,
        information observation, random starts) rather than the paper's own setting
    """

    row: str
    setting: str
    env_id: str
    n_vessels: int
    barrier: bool
    recipe: bool = False

    def __post_init__(self) -> None:
        if self.n_vessels < 1:
            raise ValueError(f"PaperSetting.n_vessels must be >= 1, got {self.n_vessels}")
        if not self.env_id.startswith("sb3_ocean/"):
            raise ValueError(f"PaperSetting.env_id must be in the sb3_ocean namespace, got {self.env_id!r}")

    @property
    def is_fleet(self) -> bool:
        """True for the PettingZoo settings (two or more vessels)."""
        return self.n_vessels > 1


#: The paper's six settings (Sec. 4.1), in its table order.
PAPER_SETTINGS: tuple[PaperSetting, ...] = (
    PaperSetting("single", "single_barrier_free", "sb3_ocean/USVSampling-v0", 1, False),
    PaperSetting("single_obs", "single_barrier", "sb3_ocean/USVSamplingBarrier-v0", 1, True),
    PaperSetting("dual", "dual_barrier_free", "sb3_ocean/USVFleet2-v0", 2, False),
    PaperSetting("dual_obs", "dual_barrier", "sb3_ocean/USVFleet2Barrier-v0", 2, True),
    PaperSetting("five", "five_barrier_free", "sb3_ocean/USVFleet5-v0", 5, False),
    PaperSetting("five_obs", "five_barrier", "sb3_ocean/USVFleet5Barrier-v0", 5, True),
)


#: The same six rows with the learning recipe (``envs/survey_*.yaml``): the assimilation reward, the
#: information observation, random starts and headings, 64 training scenarios. The ids users start from.
SURVEY_SETTINGS: tuple[PaperSetting, ...] = (
    PaperSetting("single", "survey_single", "sb3_ocean/USVSurvey-v0", 1, False, True),
    PaperSetting("single_obs", "survey_single_barrier", "sb3_ocean/USVSurveyBarrier-v0", 1, True, True),
    PaperSetting("dual", "survey_dual", "sb3_ocean/USVSurveyFleet2-v0", 2, False, True),
    PaperSetting("dual_obs", "survey_dual_barrier", "sb3_ocean/USVSurveyFleet2Barrier-v0", 2, True, True),
    PaperSetting("five", "survey_five", "sb3_ocean/USVSurveyFleet5-v0", 5, False, True),
    PaperSetting("five_obs", "survey_five_barrier", "sb3_ocean/USVSurveyFleet5Barrier-v0", 5, True, True),
)
#: Every registered setting: the paper's, then the recipe's.
SETTINGS: tuple[PaperSetting, ...] = PAPER_SETTINGS + SURVEY_SETTINGS


def setting_of_row(row: str) -> PaperSetting:
    """The paper's setting of a table row; ValueError naming the rows for an unknown one."""
    for setting in PAPER_SETTINGS:
        if setting.row == row:
            return setting
    raise ValueError(f"row must be one of {[s.row for s in PAPER_SETTINGS]}, got {row!r}")


def survey_setting_of_row(row: str) -> PaperSetting:
    """The learning recipe's version of a table row; ValueError naming the rows for an unknown one."""
    for setting in SURVEY_SETTINGS:
        if setting.row == row:
            return setting
    raise ValueError(f"row must be one of {[s.row for s in SURVEY_SETTINGS]}, got {row!r}")


def setting_of_env(env_id: str) -> PaperSetting | None:
    """The setting (the paper's or the recipe's) registered under ``env_id``, None for any other id."""
    for setting in SETTINGS:
        if setting.env_id == env_id:
            return setting
    return None


def fleet_settings() -> dict[str, PaperSetting]:
    """env id -> setting of the fleet (PettingZoo) settings, the paper's and the recipe's."""
    return {s.env_id: s for s in SETTINGS if s.is_fleet}


@dataclass(frozen=True)
class AlgorithmSpec:
    """One algorithm: where its class lives and what it is called where.

    :param name: the rl_zoo3 name (``--algo``, the key of ``zoo_configs/<name>.yml``) and the name
        used in grid cells, result files and table columns
    :param module: import path of the module holding the class
    :param class_name: the class; SB3 also names TensorBoard runs after it (``<class_name>_<n>``)
    :param recurrent: whether its policy reads a window of observations (``predict`` carries a state)
    :param ours: whether this package implements it (SB3's DQN is not ours)
    """

    name: str
    module: str
    class_name: str
    recurrent: bool
    ours: bool

    @property
    def label(self) -> str:
        """The column heading of the paper's tables."""
        return self.class_name


#: Every algorithm the package trains, evaluates or tabulates, in the paper's column order.
ALGORITHMS: dict[str, AlgorithmSpec] = {
    spec.name: spec
    for spec in (
        AlgorithmSpec("d3rqn", "sb3_ocean.d3rqn", "D3RQN", recurrent=True, ours=True),
        AlgorithmSpec("drqn", "sb3_ocean.drqn", "DRQN", recurrent=True, ours=True),
        AlgorithmSpec("d3qn", "sb3_ocean.d3qn", "D3QN", recurrent=False, ours=True),
        AlgorithmSpec("dqn", "stable_baselines3", "DQN", recurrent=False, ours=False),
    )
}
#: The algorithms of the paper's tables, in its column order.
PAPER_ALGORITHMS: tuple[str, ...] = tuple(ALGORITHMS)


def algorithm_class(name: str) -> Any:
    """Import and return the class of algorithm ``name`` (a key of :data:`ALGORITHMS`)."""
    if name not in ALGORITHMS:
        raise ValueError(f"algorithm must be one of {list(ALGORITHMS)}, got {name!r}")
    spec = ALGORITHMS[name]
    return getattr(importlib.import_module(spec.module), spec.class_name)
