"""Vessel kinematics: the action table, the heading lattice, the move tables, a fleet's state.

The public API that the survey core (:class:`~sb3_ocean.envs.survey.Survey`) and the planners share,
so that eq. (1) and the action table are written once:

- :data:`HEADING_CHANGES_DEG`: the paper's heading changes zeta, action ``a`` turns by entry ``a``;
- the heading lattice: headings are indices ``0..N_HEADINGS - 1``, ``HEADING_STEP_DEG`` degrees each,
  counter-clockwise from east; :data:`NEXT_HEADING` is the heading after each action;
- :func:`move_tables` and :func:`sector_tables`: what depends only on the heading, tabulated once;
- :class:`FleetState` (where b vessels stand) and :class:`Moves` (their 7 moves for the next frame),
  with :func:`advance` and :func:`successors` to step a state along its moves.

A survey tabulates the moves of its own fleet after every step (``Survey.moves``) and of any
hypothetical state on request (``Survey.moves_from``); legality (eq. 12) needs the scenario, so it is
the survey's, not this module's.

Numpy only: no gymnasium, no scenario.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import NamedTuple

import numpy as np

#: The paper's heading changes zeta (Sec. 3.2), degrees; action ``a`` turns by ``HEADING_CHANGES_DEG[a]``.
HEADING_CHANGES_DEG: tuple[float, ...] = (-45.0, -30.0, -15.0, 0.0, 15.0, 30.0, 45.0)
#: Actions of the Discrete(7) action space.
N_ACTIONS = len(HEADING_CHANGES_DEG)
#: Action that keeps the heading (0 degrees of turn).
STRAIGHT = N_ACTIONS // 2
#: Headings are kept on this lattice so that sector masks and segment offsets can be tabulated, degrees.
HEADING_STEP_DEG = 15.0
#: Headings on the lattice (24 at 15 degrees).
N_HEADINGS = round(360.0 / HEADING_STEP_DEG)
#: Action -> heading-index change (-3..3 steps of 15 degrees).
TURN_STEPS = np.array([round(d / HEADING_STEP_DEG) for d in HEADING_CHANGES_DEG], dtype=np.intp)
#: Heading index after each action, for every heading index: (24, 7).
NEXT_HEADING = (np.arange(N_HEADINGS)[:, None] + TURN_STEPS[None, :]) % N_HEADINGS
_ANGLES_RAD = np.deg2rad(np.arange(N_HEADINGS) * HEADING_STEP_DEG)
#: Unit vector (cos, sin) of every heading index, (24, 2) (x east, y north).
HEADING_VECTORS = np.stack([np.cos(_ANGLES_RAD), np.sin(_ANGLES_RAD)], axis=1)
#: Points tested along a move per cell of its length: 1/8 cell apart, so a barrier cell (1 x 1) is not
#: skipped except where the segment only clips one of its corners by less than 1/8 cell.
SEGMENT_POINTS_PER_CELL = 8

for _table in (TURN_STEPS, NEXT_HEADING, HEADING_VECTORS):
    _table.setflags(write=False)


def heading_index(heading_deg: float) -> int:
    """The lattice index of a heading, degrees counter-clockwise from east (rounded to the lattice).

    :param heading_deg: heading, degrees
    """
    return round(heading_deg / HEADING_STEP_DEG) % N_HEADINGS


class MoveTables(NamedTuple):
    """Per-heading move geometry at one speed (read-only arrays).

    :param step: move vector of eq. (1), ``v t (cos, sin)``, cells, (24, 2)
    :param segment: points along each move where legality is tested, offsets from the start, cells,
        (24, K, 2); the last point is the end point
    """

    step: np.ndarray
    segment: np.ndarray


class SectorTables(NamedTuple):
    """Per-heading sensing sector on a padded, flattened grid.

    :param offsets: for each heading, flat offsets (row-major, ``width`` columns) of the cells inside
        the sector (angle alpha centred on the heading, radius R, the vessel's own cell excluded)
    :param sizes: cells in each heading's sector, (24,) float64
    """

    offsets: tuple[np.ndarray, ...]
    sizes: np.ndarray


@lru_cache(maxsize=16)
def move_tables(speed: float) -> MoveTables:
    """The move vectors and segment points of every heading, for ``speed`` cells per step.

    :param speed: distance moved in one step, cells
    """
    step = speed * HEADING_VECTORS  # eq. (1): v t (cos, sin)
    n_pts = max(2, math.ceil(speed * SEGMENT_POINTS_PER_CELL))
    frac = np.arange(1, n_pts + 1) / n_pts
    segment = frac[None, :, None] * step[:, None, :]
    for table in (step, segment):
        table.setflags(write=False)
    return MoveTables(step, segment)


@lru_cache(maxsize=16)
def sector_tables(angle_deg: float, radius: float, width: int) -> SectorTables:
    """The sensing sector of every heading as flat offsets into a grid ``width`` cells wide.

    :param angle_deg: opening angle alpha, degrees, centred on the heading
    :param radius: radius R, cells
    :param width: columns of the (padded) grid the offsets index
    """
    r = math.ceil(radius)
    dy, dx = np.mgrid[-r : r + 1, -r : r + 1]
    dist = np.hypot(dx, dy)
    bearing = np.rad2deg(np.arctan2(dy, dx))
    offsets, sizes = [], []
    for h in range(N_HEADINGS):
        off = (bearing - h * HEADING_STEP_DEG + 180.0) % 360.0 - 180.0
        inside = (dist > 0) & (dist <= radius) & (np.abs(off) <= angle_deg / 2 + 1e-9)
        offsets.append((dy[inside] * width + dx[inside]).astype(np.intp))
        sizes.append(int(inside.sum()))
    return SectorTables(tuple(offsets), np.asarray(sizes, dtype=np.float64))


@dataclass(frozen=True)
class FleetState:
    """Where b vessels stand: what their next moves depend on.

    :param pos: positions, cell coordinates (x, y), (b, 2)
    :param heading: heading indices on the lattice, (b,)
    :param index: flat grid indices of the last sample's bilinear stencil, (b, 4) (a refused move
        samples there again)
    :param weight: its bilinear weights, (b, 4)
    :param frame: the frame last sampled, 0..20
    """

    pos: np.ndarray
    heading: np.ndarray
    index: np.ndarray
    weight: np.ndarray
    frame: int

    @property
    def size(self) -> int:
        """b, the vessel states held."""
        return int(self.heading.size)


@dataclass(frozen=True)
class Moves:
    """The 7 moves of each of b vessel states for the next frame.

    :param heading: heading index after the turn (15-degree lattice), (b, 7)
    :param end: where the vessel samples next: the move's end point if legal, else where it stands,
        cell coordinates (x, y), (b, 7, 2)
    :param legal: whether the move stays in the box, off blocked cells and off land, (b, 7)
    :param eta: observation efficiency at the next sample (bilinear), dimensionless, (b, 7)
    :param index: flat grid indices of the next sample's bilinear stencil, (b, 7, 4)
    :param weight: its bilinear weights, (b, 7, 4)
    """

    heading: np.ndarray
    end: np.ndarray
    legal: np.ndarray
    eta: np.ndarray
    index: np.ndarray
    weight: np.ndarray


def advance(state: FleetState, moves: Moves, actions: np.ndarray) -> tuple[FleetState, np.ndarray]:
    """The state after each vessel takes ``actions`` (a refused move turns and stays), and the refusals.

    :param state: the state the moves were tabulated from, b vessels
    :param moves: its moves
    :param actions: one action per vessel in 0..6, (b,)
    :return: the next state (frame + 1) and the refused flags, (b,)
    """
    rows = np.arange(actions.size)
    return (
        FleetState(
            pos=moves.end[rows, actions],
            heading=moves.heading[rows, actions],
            index=moves.index[rows, actions],
            weight=moves.weight[rows, actions],
            frame=state.frame + 1,
        ),
        ~moves.legal[rows, actions],
    )


def successors(state: FleetState, moves: Moves) -> FleetState:
    """The b * 7 states after every move of every state, state-major (row ``7 i + a``: state i, action a).

    :param state: the state the moves were tabulated from, b vessels
    :param moves: its moves
    """
    return FleetState(
        pos=moves.end.reshape(-1, 2),
        heading=moves.heading.reshape(-1),
        index=moves.index.reshape(-1, moves.index.shape[-1]),
        weight=moves.weight.reshape(-1, moves.weight.shape[-1]),
        frame=state.frame + 1,
    )
