"""A seeded, lazily filled pool of prepared scenarios, reused across episodes.

Generating a nature run and preprocessing it costs far more than an episode, so each pool entry is
generated and preprocessed once (on first use) and then drawn again and again. Entry ``i`` of a pool is
the scenario of ``scenario_seed(split, season, i)`` (``"validation"``: the ``"eval"`` stream from
``VALIDATION_START`` on): the three streams never share a scenario. Generated entries are also cached
per process, so the envs of a vector env share them.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from functools import lru_cache
from typing import Any

import numpy as np

from sb3_ocean.checks import check_items
from sb3_ocean.envs.config import SurveyConfig
from sb3_ocean.envs.settings import barrier_mask
from sb3_ocean.envs.starts import check_starts, fit_starts, start_stencils
from sb3_ocean.envs.survey import SurveyData, pad_width, scenario_grid
from sb3_ocean.ocean.grid import Grid
from sb3_ocean.ocean.preprocessing import Preprocessed, preprocess
from sb3_ocean.ocean.scenario import Scenario


@lru_cache(maxsize=512)
def _generated(season: str, split: str, index: int, generator: Any) -> tuple[Scenario, Preprocessed]:
    from sb3_ocean.ocean.generator import VALIDATION_START, generate_scenario, scenario_seed

    if split == "validation":  # the eval stream's validation scenarios
        split, index = "eval", VALIDATION_START + index
    scenario = generate_scenario(season, scenario_seed(split, season, index), generator)
    return scenario, preprocess(scenario)


class ScenarioPool:
    """Scenarios an env draws its episodes from.

    :param config: the survey configuration (season, split, pool size, generator, barrier map)
    :param scenarios: the user's own scenarios (e.g. read from netCDF) instead of generated ones; all on
        one grid with 21 six-hourly truth frames
    """

    def __init__(self, config: SurveyConfig, scenarios: Sequence[Scenario] | None = None) -> None:
        self._pad = pad_width(config)
        if scenarios is not None:
            scenarios = check_items(
                "scenarios",
                scenarios,
                Scenario,
                "scenarios must hold at least one Scenario (or be None for the generator)",
            )
            for i, s in enumerate(scenarios):
                if s.grid.shape != scenarios[0].grid.shape or not (
                    np.allclose(s.grid.lon, scenarios[0].grid.lon)
                    and np.allclose(s.grid.lat, scenarios[0].grid.lat)
                ):
                    raise ValueError(
                        f"scenarios[{i}] is on a different grid from scenarios[0]: one pool, one grid"
                    )
            self.grid: Grid = scenarios[0].grid
        else:
            self.grid = scenario_grid(config)
        self._scenarios = scenarios
        self._map = barrier_mask(config, self.grid)
        # Validate the fleet against the map (and the user's scenarios) now, so a bad config fails at
        # construction; a setting's default starts that do not fit become random ones, with a warning.
        #: The configuration the pool's surveys run with (``config``, or its copy with random starts).
        self.config = fit_starts(config, self.grid, self._map, scenarios or ())
        self._entries: dict[int, SurveyData] = {}
        if scenarios is not None:  # user scenarios are few and given: check them all up front
            for i in range(len(scenarios)):
                self.get(i)

    def __len__(self) -> int:
        return self.config.scenario_pool_size if self._scenarios is None else len(self._scenarios)

    def get(self, index: int) -> SurveyData:
        """Entry ``index``, prepared on first use.

        :param index: 0 <= index < len(self)
        """
        if not 0 <= index < len(self):
            raise ValueError(f"pool index must be in [0, {len(self)}), got {index}")
        entry = self._entries.get(index)
        if entry is None:
            if self._scenarios is not None:
                scenario = self._scenarios[index]
                pre = preprocess(scenario)
            else:
                cfg = self.config
                scenario, pre = _generated(cfg.season, cfg.split, index, cfg.generator)
            check_starts(self.config, self.grid, scenario.barrier | self._map)
            if (self._map & ~scenario.barrier).any():
                # The episode's scenario carries the setting's barrier map, so everything downstream
                # (env.unwrapped.scenario, plot_survey's default, evaluations) sees the cells blocked.
                scenario = dataclasses.replace(scenario, barrier=scenario.barrier | self._map)
            entry = SurveyData.build(scenario, pre, self._map, self._pad)
            if self.config.start_cells is not None:
                starts = np.asarray(self.config.start_cells, dtype=np.float64)
                start_stencils(self.grid, scenario.truth[0].reshape(-1), starts, f"scenario {index}")
            self._entries[index] = entry
        return entry

    def draw(self, rng: np.random.Generator) -> tuple[int, SurveyData]:
        """A uniformly drawn entry and its index.

        :param rng: the env's ``np_random``
        """
        index = int(rng.integers(len(self)))
        return index, self.get(index)
