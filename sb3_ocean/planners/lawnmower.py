"""Lawnmower (boustrophedon) survey: east-west legs across the box, a fixed spacing apart.

Each vessel sweeps its own horizontal strip of the box (the fleet's strips split the box's height
evenly; vessels take strips in the order of their start latitude, so none crosses the fleet to reach
its own). Within the strip the legs lie ``spacing_cells`` apart; a vessel follows its leg by pure
pursuit (aiming ``2 speed`` cells ahead on the leg line) and, when the box edge or a blocked cell lies
within ``2 speed`` cells ahead on the leg, turns onto the next leg in the other direction, bouncing
between the strip's first and last legs. Every turn is one of the 7 actions (at most 45 degrees a step),
so a U-turn takes four steps and needs about 13 cells at the default speed of 5 cells per step: the
default spacing is never below that (a given smaller spacing is still followed, the turn overshooting
and coming back). Only moves that
keep a legal move for ``lookahead`` steps are taken (as the greedy planners do).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from sb3_ocean.envs.kinematics import HEADING_STEP_DEG
from sb3_ocean.ocean.scenario import TRUTH_FRAMES
from sb3_ocean.planners.base import BasePlanner, register_planner
from sb3_ocean.planners.moves import MoveProbe, pick_moves, ranked_moves


@register_planner
class LawnmowerPlanner(BasePlanner):
    """Boustrophedon legs across the box, each vessel in its own strip.

    :param env: the env it acts in
    :param spacing_cells: distance between legs, cells; None: the strip's height divided by the number
        of legs one episode's path covers (path length 20 x speed over the box width, at least 1), but
        at least the turning diameter (13 cells at 5 cells a step); a strip lower than the spacing
        gets one leg along its middle
    :param lookahead: steps for which a legal move must remain after the chosen one, >= 0
    """

    name = "lawnmower"

    def __init__(self, env: Any, spacing_cells: float | None = None, lookahead: int = 2) -> None:
        super().__init__(env)
        if spacing_cells is not None and (
            isinstance(spacing_cells, bool)
            or not isinstance(spacing_cells, (int, float))
            or not math.isfinite(spacing_cells)
            or spacing_cells <= 0
        ):
            raise ValueError(
                f"LawnmowerPlanner spacing_cells must be None or a number > 0 cells, got {spacing_cells!r}"
            )
        if isinstance(lookahead, bool) or not isinstance(lookahead, (int, np.integer)) or lookahead < 0:
            raise ValueError(f"LawnmowerPlanner lookahead must be an int >= 0 (steps), got {lookahead!r}")
        self.spacing_cells = spacing_cells
        self.lookahead = int(lookahead)
        self._probe = MoveProbe(self.survey)
        self._lines: list[np.ndarray] = []  # per vessel, the leg latitudes of its strip (y, cells)
        self._line = np.zeros(0, dtype=np.intp)  # per vessel, the leg it follows
        self._line_step = np.zeros(0, dtype=np.intp)  # per vessel, +1 or -1: where the next leg lies
        self._direction = np.zeros(0)  # per vessel, +1 east or -1 west
        self._frame = -1

    def _start(self) -> None:
        """Assign strips and legs from the fleet's start state."""
        survey = self.survey
        ny, nx = survey.grid.shape
        n = survey.n
        height = (ny - 1) / n
        legs = max(1, round((TRUTH_FRAMES - 1) * survey.config.speed_cells / (nx - 1)))
        # A U-turn of four 45-degree steps spans the turning circle's diameter, speed / sin(22.5 deg):
        # legs closer than that cannot be flown, so the default spacing is never below it.
        diameter = survey.config.speed_cells / math.sin(math.radians(22.5))
        spacing = self.spacing_cells if self.spacing_cells is not None else max(height / legs, diameter)
        rank = np.argsort(np.argsort(survey.pos[:, 1], kind="stable"), kind="stable")
        self._lines, self._line = [], np.zeros(n, dtype=np.intp)
        self._line_step = np.ones(n, dtype=np.intp)
        self._direction = np.where(survey.pos[:, 0] < (nx - 1) / 2, 1.0, -1.0)
        for v in range(n):
            lo = rank[v] * height
            count = max(1, math.floor(height / spacing + 1e-9))
            lines = lo + (height - (count - 1) * spacing) / 2 + spacing * np.arange(count)
            self._lines.append(np.clip(lines, 0.0, ny - 1.0))
            self._line[v] = int(np.argmin(np.abs(lines - survey.pos[v, 1])))
            if self._line[v] == count - 1:
                self._line_step[v] = -1

    def _blocked_ahead(self, v: int, reach: float) -> bool:
        """Whether the box edge or a blocked cell lies within ``reach`` cells ahead on vessel v's leg."""
        survey = self.survey
        data = survey.data
        assert data is not None
        ny, nx = survey.grid.shape
        x, y = survey.pos[v]
        for dist in np.arange(1.0, reach + 1e-9, 1.0):
            i, j = round(x + self._direction[v] * dist), round(y)
            if not (0 <= i <= nx - 1) or data.blocked[min(max(j, 0), ny - 1), i]:
                return True
        return False

    def act(self, n: int, deterministic: bool) -> np.ndarray:
        """The lawnmower actions, (n,).

        :param n: vessels (the bound survey's)
        :param deterministic: ignored: the planner is deterministic
        """
        survey = self.survey
        if survey.frame == 0 or self._frame < 0 or survey.frame < self._frame or self._line.size != n:
            self._start()
        self._frame = survey.frame
        reach = 2.0 * survey.config.speed_cells
        for v in range(n):
            if self._blocked_ahead(v, reach):
                self._direction[v] = -self._direction[v]
                count = self._lines[v].size
                if count > 1:
                    nxt = self._line[v] + self._line_step[v]
                    if not 0 <= nxt < count:
                        self._line_step[v] = -self._line_step[v]
                        nxt = self._line[v] + self._line_step[v]
                    self._line[v] = nxt
        moves, preferred = ranked_moves(self._probe, self.lookahead)
        heading_rad = np.deg2rad(moves.heading * HEADING_STEP_DEG)  # (n, 7)

        def score(v: int, chosen: np.ndarray) -> np.ndarray:
            target_y = self._lines[v][self._line[v]]
            aim = math.atan2(target_y - survey.pos[v, 1], self._direction[v] * reach)
            error = np.angle(np.exp(1j * (heading_rad[v] - aim)))
            return -np.abs(error)

        return pick_moves(moves, preferred, score, survey.config.safety_distance_cells)
