"""The survey core: N vessels stepping over one scenario, shared by the gymnasium and PettingZoo envs.

A :class:`Survey` owns the vessel state (positions in cell coordinates, headings, frame), moves the
vessels by eq. (1), refuses illegal moves (eq. 12), samples the truth with the one bilinear operator of
:mod:`sb3_ocean.ocean.grid`, records SAMPLE_DTYPE rows, and builds each vessel's observation. The
single-vessel env is its N = 1 view; the fleet env exposes all N.

Speed matters (the env is stepped millions of times): everything that depends only on the heading is
tabulated once per grid (move vectors, points along each move's segment, sensing-sector cell offsets),
and every scenario's fields are padded once per pool entry so that the per-step work is a handful of
small gathers with no bounds checks.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np
from scipy.ndimage import distance_transform_edt

from sb3_ocean.deprecation import moved_names
from sb3_ocean.envs.config import SurveyConfig, paper_grid
from sb3_ocean.envs.kinematics import (
    HEADING_CHANGES_DEG,
    HEADING_VECTORS,
    N_ACTIONS,
    N_HEADINGS,
    NEXT_HEADING,
    FleetState,
    Moves,
    heading_index,
    move_tables,
    sector_tables,
)
from sb3_ocean.envs.rewards import SAMPLING_INTERVAL_H, StepOutcome
from sb3_ocean.envs.starts import (
    legal_start_cells,
    pack_starts,
    start_stencils,
)
from sb3_ocean.ocean.grid import Grid, bilinear_weights
from sb3_ocean.ocean.preprocessing import N_QUALITY_CLASSES, Preprocessed
from sb3_ocean.ocean.samples import SAMPLE_DTYPE, empty_samples
from sb3_ocean.ocean.scenario import TRUTH_FRAMES, TRUTH_STEP_H, Scenario

__all__ = [
    "ETA_SCALE",
    "Survey",
    "SurveyData",
    "obs_layout",
    "pad_width",
    "scenario_grid",
]

#: RankGauss eta of a 50 x 50 x 20 window spans about +-4.3; dividing by 4 keeps it near [-1, 1].
ETA_SCALE = 4.0
#: Quality value stored in padded cells outside the box or blocked: outside 0..7, counted nowhere.
_NO_CLASS = N_QUALITY_CLASSES


def obs_layout(n_frames: int, n_vessels: int, information: bool = False) -> dict[str, slice]:
    """Where each field lies in a vessel's observation vector.

    :param n_frames: sampling frames T (21)
    :param n_vessels: vessels in the fleet
    :param information: with the per-action variance drops at the end (``SurveyConfig.information``)
    :return: field name -> slice
    """
    sizes = {
        "time": n_frames,
        "position": 2,
        "heading": 2,
        "eta_ahead": N_ACTIONS,
        "legal": N_ACTIONS,
        "quality_counts": N_QUALITY_CLASSES,
        "innovation": 1,
        "others": 2 * (n_vessels - 1),
    }
    if information:
        sizes["variance_drop"] = N_ACTIONS
    layout, start = {}, 0
    for name, size in sizes.items():
        layout[name] = slice(start, start + size)
        start += size
    return layout


def scenario_grid(config: SurveyConfig) -> Grid:
    """The grid the pool's generated scenarios use: the generator's box, or the paper's by default.

    :param config: the survey configuration
    """
    return paper_grid() if config.generator is None else config.generator.grid()


def pad_width(config: SurveyConfig) -> int:
    """Cells of padding around each scenario's fields, so that the per-step gathers need no bounds checks.

    Wide enough that a move's end point (<= speed cells out), the sensor sector (R) and the patch
    (patch_size // 2) never index past the padding.

    :param config: the survey configuration
    """
    return (
        int(max(math.ceil(config.speed_cells), math.ceil(config.sensor_radius_cells), config.patch_size // 2))
        + 2
    )


class BoxedInWarning(UserWarning):
    """A vessel starts where no move on any heading is legal: every step of it will be refused."""


@dataclass(frozen=True)
class SurveyData:
    """One scenario prepared for stepping: the fields the vessels read, flattened and padded.

    :param scenario: the scenario
    :param pre: its preprocessed fields
    :param blocked: cells a vessel may not enter (scenario barrier/land plus the barrier map), (ny, nx)
    :param pad: padding width, cells
    :param truth: truth frames, degC, (T, ny * nx)
    :param forecast: forecast at the sampling frames, degC, (T, ny * nx)
    :param eta: observation efficiency, dimensionless, (T, ny * nx)
    :param blocked_pad: ``blocked`` padded with True, (ny + 2 pad, nx + 2 pad)
    :param blocked_flat: ``blocked_pad`` flattened row-major, ((ny + 2 pad) (nx + 2 pad),)
    :param quality_pad: quality class, padded and blocked cells set to 8 (no class), int8 (T, H * W)
    :param start_cells: cells a vessel may start on (off blocked cells, bilinear stencil on sea), (m, 2)
    :param clearance: distance from each cell centre to the nearest blocked cell centre inside the box,
        cells, (ny, nx); inf without barriers (moves from cells with clearance > speed + 1.5 cannot touch
        a barrier, so their segment test is skipped)
    :param eta_pad: ``eta / ETA_SCALE`` clipped to [-1, 1] and mapped to 0..255 (128 where blocked or
        padded), uint8 (T, H, W)
    """

    scenario: Scenario
    pre: Preprocessed
    blocked: np.ndarray
    pad: int
    truth: np.ndarray
    forecast: np.ndarray
    eta: np.ndarray
    blocked_pad: np.ndarray
    blocked_flat: np.ndarray
    quality_pad: np.ndarray
    start_cells: np.ndarray
    clearance: np.ndarray
    eta_pad: np.ndarray

    @classmethod
    def build(cls, scenario: Scenario, pre: Preprocessed, extra_barrier: np.ndarray, pad: int) -> SurveyData:
        """Prepare ``scenario`` for stepping.

        :param scenario: the scenario (T = 21 six-hourly frames)
        :param pre: ``preprocess(scenario)``
        :param extra_barrier: cells blocked by the barrier map, bool (ny, nx)
        :param pad: padding width, cells
        """
        if scenario.n_frames != TRUTH_FRAMES or not np.allclose(
            np.diff(scenario.truth_times_h), TRUTH_STEP_H
        ):
            steps = np.unique(np.round(np.diff(scenario.truth_times_h), 6))
            spacing = " or ".join(f"{step:g}" for step in steps[:3]) + (" ..." if steps.size > 3 else "")
            raise ValueError(
                f"scenarios must have {TRUTH_FRAMES} truth frames {TRUTH_STEP_H:g} h apart (the env samples "
                f"every 6 h over 5 days), got {scenario.n_frames} frames {spacing} h apart; read the file "
                "with truth_step_h=6 and n_truth_frames=21 to resample it"
            )
        t = scenario.n_frames
        ny, nx = scenario.shape
        blocked = scenario.barrier | extra_barrier
        if blocked.all():
            raise ValueError("barrier_map blocks every cell of the scenario: no vessel could move")
        blocked_pad = np.pad(blocked, pad, constant_values=True)
        quality = np.where(blocked[None], _NO_CLASS, pre.quality).astype(np.int8)
        quality = np.where(quality < 0, _NO_CLASS, quality).astype(np.int8)
        quality_pad = np.pad(quality, ((0, 0), (pad, pad), (pad, pad)), constant_values=_NO_CLASS)
        eta_img = np.clip(np.nan_to_num(pre.eta, nan=0.0) / ETA_SCALE, -1.0, 1.0)
        # uint8 so that SB3 treats the patch as an image (its CNN divides by 255): eta/4 = -1..1 -> 0..255.
        eta_img = np.rint((np.where(blocked[None], 0.0, eta_img) + 1.0) * 127.5).astype(np.uint8)
        eta_pad = np.pad(eta_img, ((0, 0), (pad, pad), (pad, pad)), constant_values=128)
        if blocked.any():
            clearance = distance_transform_edt(~blocked)
        else:
            clearance = np.full((ny, nx), np.inf)
        start_cells = legal_start_cells(scenario.grid, blocked, scenario.sea)
        if len(start_cells) == 0:
            raise ValueError("no cell of the scenario is free of barriers and land to start on")
        arrays = {
            "start_cells": start_cells,
            "clearance": clearance,
            "truth": scenario.truth.reshape(t, ny * nx),
            "forecast": pre.forecast.reshape(t, ny * nx),
            "eta": pre.eta.reshape(t, ny * nx),
            "blocked_pad": blocked_pad,
            "blocked_flat": blocked_pad.reshape(-1),
            "quality_pad": quality_pad.reshape(t, -1),
            "eta_pad": eta_pad,
        }
        for value in (blocked, *arrays.values()):
            value.setflags(write=False)
        return cls(scenario=scenario, pre=pre, blocked=blocked, pad=pad, **arrays)


class Survey:
    """N vessels surveying one scenario: kinematics, legality, sampling, observations.

    Positions are cell coordinates ``(x, y)``; headings are indices on the 15-degree lattice, degrees
    counter-clockwise from east. One step moves every vessel by eq. (1), ``speed_cells`` along its new
    heading; a move whose end point leaves the box or whose segment touches a blocked cell (tested every
    1/8 cell) is refused: the vessel turns but stays where it is, and samples there. A move whose end
    point would sample a land (NaN) field is refused in the same way.

    Planners read the kinematics through :attr:`moves`, :meth:`fleet_state` and :meth:`moves_from`
    (types in :mod:`sb3_ocean.envs.kinematics`), never the private tables.

    :param config: the survey configuration
    :param grid: the grid of every scenario this survey will run on
    """

    def __init__(self, config: SurveyConfig, grid: Grid) -> None:
        self.config = config
        self.grid = grid
        self.n = config.n_vessels
        ny, nx = grid.shape
        diagonal = math.hypot(nx - 1, ny - 1)
        if config.speed_cells > diagonal:
            raise ValueError(
                f"SurveyConfig.speed_cells must be at most the grid's diagonal, {diagonal:.1f} cells "
                f"({nx} x {ny}): every move would leave the box, got {config.speed_cells}"
            )
        self.pad = pad_width(config)
        self.width = nx + 2 * self.pad
        self._step, segment = move_tables(float(config.speed_cells))
        self._sector, self._sector_size = sector_tables(
            float(config.sensor_angle_deg), float(config.sensor_radius_cells), self.width
        )
        self.layout = obs_layout(TRUTH_FRAMES, self.n, config.information)
        self.obs_dim = max(s.stop for s in self.layout.values())
        self._xy_scale = np.array([2.0 / (nx - 1), 2.0 / (ny - 1)])
        self._hull = np.array([nx - 1.0, ny - 1.0])  # bilinear needs x in [0, nx - 1], y in [0, ny - 1]
        self._segment_shifted = segment + (self.pad + 0.5)
        # A segment point lies within speed of the position, its nearest cell within 0.71 of it, and the
        # position within 0.71 of its own cell: beyond speed + 1.5 cells no barrier can be touched.
        self._clear_cells = float(config.speed_cells) + 1.5
        self._eye = np.eye(TRUTH_FRAMES, dtype=np.float32)
        self._rows = np.arange(self.n)
        self._rows_x7 = self._rows * N_ACTIONS
        self._obs = np.zeros((self.n, self.obs_dim), dtype=np.float32)
        self._sector_inv = 1.0 / self._sector_size
        self._off_diagonal = ~np.eye(self.n, dtype=bool)
        self._changes = np.asarray(HEADING_CHANGES_DEG)
        self._no_collision = np.zeros(self.n, dtype=bool)
        self._no_collision.setflags(write=False)
        self._samples = np.zeros(TRUTH_FRAMES * self.n, dtype=SAMPLE_DTYPE)
        self.data: SurveyData | None = None
        self.frame = 0
        self.pos = np.zeros((self.n, 2))  # cell coordinates (x, y) per vessel
        self.heading = np.zeros(self.n, dtype=np.intp)  # heading index, 15 degrees each, from east
        # Set by every reset and step: the last sample's stencil (where a refused move samples again),
        # its innovation (measured minus background, K), each vessel's nearest cell, and its 7 moves.
        self._index = np.zeros((self.n, 4), dtype=np.intp)
        self._weight = np.zeros((self.n, 4))
        self._innovation = np.zeros(self.n)
        self._cell = np.zeros((self.n, 2), dtype=np.intp)
        self._moves = Moves(
            heading=np.zeros((self.n, N_ACTIONS), dtype=np.intp),
            end=np.zeros((self.n, N_ACTIONS, 2)),
            legal=np.zeros((self.n, N_ACTIONS), dtype=bool),
            eta=np.zeros((self.n, N_ACTIONS)),
            index=np.zeros((self.n, N_ACTIONS, 4), dtype=np.intp),
            weight=np.zeros((self.n, N_ACTIONS, 4)),
        )

    # -- episode -----------------------------------------------------------------------------------

    def reset(self, data: SurveyData, rng: np.random.Generator) -> np.ndarray:
        """Place the fleet, sample frame 0, and return the frame-0 samples (n,) of SAMPLE_DTYPE.

        :param data: the prepared scenario
        :param rng: the env's ``np_random`` (start draws and sensor noise)
        """
        cfg = self.config
        if data.scenario.grid.shape != self.grid.shape:
            raise ValueError(
                f"scenario grid {data.scenario.grid.shape} differs from the survey's {self.grid.shape}"
            )
        self.data = data
        if cfg.start_cells is not None:
            pos = np.asarray(cfg.start_cells, dtype=np.float64)
        else:
            cells = data.start_cells
            drawn = pack_starts(cells, self.n, cfg.safety_distance_cells, rng.permutation(len(cells)))
            if drawn is None:  # a random order can pack worse than row-major; that one was checked
                drawn = pack_starts(cells, self.n, cfg.safety_distance_cells)
            if drawn is None:
                raise ValueError(f"SurveyConfig.n_vessels={self.n}: the fleet cannot fit on this scenario")
            pos = drawn
        if cfg.start_headings_deg is not None:
            heading = np.array([heading_index(h) for h in cfg.start_headings_deg])
        else:
            heading = rng.integers(N_HEADINGS, size=self.n)
        self.pos = pos.copy()
        self.heading = heading.astype(np.intp)
        self.frame = 0
        self._samples[:] = 0
        index, weight = start_stencils(self.grid, data.truth[0], self.pos, "this scenario")
        samples = self._record(index, weight, rng)
        self._tabulate_fleet()
        if cfg.start_cells is not None:
            self._warn_boxed_in()
        return samples

    #: Heading indices whose 7 moves (+-45 degrees) together cover all 24 headings.
    _PROBE_HEADINGS = np.array([3, 10, 17, 22], dtype=np.intp)

    def boxed_in(self) -> np.ndarray:
        """Which vessels have no legal move on any of the 24 headings from where they are now.

        :return: bool (n,): True for a vessel whose every step would be refused (eq. 12)
        """
        if self.data is None:
            raise RuntimeError("Survey.boxed_in called before reset")
        probes = self._PROBE_HEADINGS.size
        pos = np.repeat(self.pos, probes, axis=0)
        heading = np.tile(self._PROBE_HEADINGS, self.n)
        index = np.repeat(self._index, probes, axis=0)
        weight = np.repeat(self._weight, probes, axis=0)
        moves, _ = self._tabulate(pos, heading, index, weight, self.frame)
        return np.asarray(~moves.legal.reshape(self.n, -1).any(axis=1))

    def _warn_boxed_in(self) -> None:
        """Warn when a fixed start cell has no legal move on any heading: every step would be refused."""
        for v in np.flatnonzero(self.boxed_in()):
            x, y = self.pos[v]
            warnings.warn(
                f"vessel {v} starts boxed in at cell ({x:g}, {y:g}): no move of {self.config.speed_cells:g} "
                "cells on any of the 24 headings stays in the box and off land and barriers, so every "
                "step is refused; allowed: start_cells with open water around them",
                BoxedInWarning,
                stacklevel=5,  # the env's reset's caller
            )

    def step(self, actions: np.ndarray, rng: np.random.Generator) -> StepOutcome:
        """Turn, move (eq. 1) or refuse (eq. 12), sample the next frame; returns the outcome.

        :param actions: one action per vessel in 0..6, shape (n,)
        :param rng: the env's ``np_random`` (sensor noise)
        """
        if self.data is None:
            raise RuntimeError("Survey.step called before reset")
        if self.frame >= TRUTH_FRAMES - 1:
            raise RuntimeError("the survey is over (all 21 frames sampled): reset first")
        a = np.asarray(actions, dtype=np.intp)
        if a.shape != (self.n,) or not (0 <= a.min() and a.max() < N_ACTIONS):
            raise ValueError(f"actions must be {self.n} integers in 0..{N_ACTIONS - 1}, got {actions!r}")
        # Row v, column a[v] of the (n, 7, ...) move tables, as one flat index into each.
        pick = self._rows_x7 + a
        moves = self._moves
        legal = moves.legal.reshape(-1)[pick]
        self.heading = moves.heading.reshape(-1)[pick]
        self.pos = moves.end.reshape(-1, 2)[pick]  # the end point if legal, else where it stood
        self.frame += 1
        eta = moves.eta.reshape(-1)[pick]
        samples = self._record(moves.index.reshape(-1, 4)[pick], moves.weight.reshape(-1, 4)[pick], rng)
        if self.n > 1:
            diff = self.pos[:, None, :] - self.pos[None, :, :]
            dist = np.sqrt((diff**2).sum(axis=-1))
            np.fill_diagonal(dist, np.inf)
            collided = (dist < self.config.safety_distance_cells).any(axis=1)
        else:
            collided = self._no_collision
        self._tabulate_fleet()
        return StepOutcome(
            frame=self.frame,
            interval_h=SAMPLING_INTERVAL_H,
            heading_change_deg=self._changes[a],
            eta=eta,
            refused=~legal,
            collided=collided,
            samples=samples,
        )

    @property
    def done(self) -> bool:
        """Whether the last frame has been sampled."""
        return self.frame >= TRUTH_FRAMES - 1

    @property
    def tracks(self) -> np.ndarray:
        """All samples so far, SAMPLE_DTYPE rows ordered by frame then vessel, shape ((frame + 1) n,)."""
        return self._samples[: (self.frame + 1) * self.n].copy()

    # -- kinematics: the public view planners use ------------------------------------------------

    @property
    def moves(self) -> Moves:
        """The fleet's 7 moves for the next frame, as the next :meth:`step` will take them.

        Read-only arrays, (n, 7, ...); tabulated after every reset and step, never written afterwards, so
        a :class:`~sb3_ocean.envs.kinematics.Moves` kept across steps still describes its own step.
        """
        if self.data is None:
            raise RuntimeError("Survey.moves needs a survey after reset")
        return self._moves

    def fleet_state(self) -> FleetState:
        """The fleet's state now (copies): positions, headings, last stencils, frame.

        :return: n vessel states, the input of :meth:`moves_from`
        """
        return FleetState(
            pos=self.pos.copy(),
            heading=self.heading.copy(),
            index=self._index.copy(),
            weight=self._weight.copy(),
            frame=int(self.frame),
        )

    def moves_from(self, state: FleetState) -> Moves:
        """The 7 moves of hypothetical vessel states on this survey's scenario, by the step's own rules.

        Each of the b states is tabulated as :attr:`moves` tabulates the fleet's own (eq. 1, the box,
        the segment test against blocked cells, land at the end point), independently of the others
        and of the fleet; nothing of the survey changes. Planners look ahead with it.

        :param state: b vessel states; positions inside the box (as every reached state is)
        :return: their moves, (b, 7, ...)
        """
        if self.data is None:
            raise RuntimeError("Survey.moves_from needs a survey after reset")
        pos = np.asarray(state.pos, dtype=np.float64)
        heading = np.asarray(state.heading, dtype=np.intp)
        moves, _ = self._tabulate(pos, heading, state.index, state.weight, state.frame)
        return moves

    def hypothetical_samples(
        self, pos: np.ndarray, frame: np.ndarray | int, vessel: np.ndarray | int = 0
    ) -> np.ndarray:
        """SAMPLE_DTYPE rows for samples that could be taken (their ``value`` is the background there).

        The posterior variance does not depend on the measured values, so a look-ahead (planners, the
        information features) needs only position and frame.

        :param pos: sample positions, cell coordinates (x, y), (k, 2), inside the grid
        :param frame: frame of each sample, scalar or (k,)
        :param vessel: vessel of each sample, scalar or (k,)
        :return: (k,) SAMPLE_DTYPE
        """
        data = self.data
        if data is None:
            raise RuntimeError("hypothetical_samples needs a survey after reset")
        pos = np.asarray(pos, dtype=np.float64).reshape(-1, 2)
        k = pos.shape[0]
        frames = np.broadcast_to(np.asarray(frame, dtype=np.int64), (k,))
        index, weight = bilinear_weights(self.grid, pos[:, 0], pos[:, 1])
        rows = empty_samples(k)
        lon, lat = self.grid.xy_to_lonlat(pos[:, 0], pos[:, 1])
        rows["vessel"] = vessel
        rows["frame"] = frames
        rows["time_h"] = data.scenario.truth_times_h[frames]
        rows["lon"], rows["lat"], rows["x"], rows["y"] = lon, lat, pos[:, 0], pos[:, 1]
        value = (data.forecast[frames[:, None], index] * weight).sum(axis=1)
        rows["value"] = rows["background"] = value
        return rows

    def candidate_samples(self) -> np.ndarray:
        """The sample each vessel's 7 moves would take at the next frame (where it stays if refused).

        :return: (n * 7,) SAMPLE_DTYPE, vessel-major, values the background's
        """
        if self.data is None:
            raise RuntimeError("candidate_samples needs a survey after reset")
        pts = self._moves.end.reshape(-1, 2)
        frame = min(self.frame + 1, TRUTH_FRAMES - 1)
        return self.hypothetical_samples(pts, frame, np.repeat(self._rows, N_ACTIONS))

    # -- internals ---------------------------------------------------------------------------------

    def _record(self, index: np.ndarray, weight: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        data = self.data
        assert data is not None
        k = self.frame
        truth = (data.truth[k][index] * weight).sum(axis=1)
        background = (data.forecast[k][index] * weight).sum(axis=1)
        value = truth + rng.normal(0.0, self.config.obs_error_std, size=self.n)
        lon, lat = self.grid.xy_to_lonlat(self.pos[:, 0], self.pos[:, 1])
        time_h = float(data.scenario.truth_times_h[k])
        first = k * self.n
        # Row by row as tuples: one structured assignment per vessel beats nine field writes.
        for v in range(self.n):
            self._samples[first + v] = (
                v,
                k,
                time_h,
                lon[v],
                lat[v],
                self.pos[v, 0],
                self.pos[v, 1],
                value[v],
                background[v],
            )
        rows = self._samples[first : first + self.n]
        self._innovation = value - background
        self._index, self._weight = index, weight
        return rows

    def _tabulate_fleet(self) -> None:
        """Tabulate the fleet's own moves for the next frame (after every reset and step)."""
        state = (self.pos, self.heading, self._index, self._weight)
        self._moves, self._cell = self._tabulate(*state, self.frame)

    def _tabulate(
        self,
        pos: np.ndarray,
        heading_now: np.ndarray,
        last_index: np.ndarray,
        last_weight: np.ndarray,
        frame: int,
    ) -> tuple[Moves, np.ndarray]:
        """The 7 moves of b states for the frame after ``frame``, and each state's nearest cell (b, 2)."""
        data = self.data
        assert data is not None
        b = heading_now.size
        k = min(frame + 1, TRUTH_FRAMES - 1)
        heading = NEXT_HEADING[heading_now]  # (b, 7)
        end = pos[:, None, :] + self._step[heading]  # (b, 7, 2), eq. (1)
        inside = ((end >= 0.0) & (end <= self._hull)).all(axis=-1)
        cell = (pos + 0.5).astype(np.intp)  # nearest cell (positions are >= 0 inside the hull)
        if (data.clearance[cell[:, 1], cell[:, 0]] > self._clear_cells).all():
            legal = inside  # no barrier within reach of any segment
        else:
            # Nearest cell of every point along each move, as a flat index into the padded mask; adding
            # pad + 0.5 and truncating rounds (the padded coordinates are positive), faster than rint.
            seg = (pos[:, None, None, :] + self._segment_shifted[heading]).astype(np.intp)
            hit = data.blocked_flat[seg[..., 1] * self.width + seg[..., 0]].any(axis=-1)
            legal = inside & ~hit
        pts = np.where(legal[..., None], end, pos[:, None, :]).reshape(-1, 2)
        index, weight = bilinear_weights(self.grid, pts[:, 0], pts[:, 1], check=False)  # pts lie in the hull
        eta = (data.eta[k][index] * weight).sum(axis=1).reshape(b, N_ACTIONS)
        index = index.reshape(b, N_ACTIONS, 4)
        weight = weight.reshape(b, N_ACTIONS, 4)
        wet = np.isfinite(eta)
        if not wet.all():
            # The end point's bilinear stencil touches land: refuse like a barrier, sample where it stays.
            legal &= wet
            stay_eta = (data.eta[k][last_index] * last_weight).sum(axis=1)
            eta = np.where(legal, eta, stay_eta[:, None])
            index = np.where(legal[..., None], index, last_index[:, None, :])
            weight = np.where(legal[..., None], weight, last_weight[:, None, :])
            pts = np.where(legal[..., None], end, pos[:, None, :]).reshape(-1, 2)
        moves = Moves(
            heading=heading,
            end=pts.reshape(b, N_ACTIONS, 2),
            legal=legal,
            eta=eta,
            index=index,
            weight=weight,
        )
        for table in (moves.heading, moves.end, moves.legal, moves.eta, moves.index, moves.weight):
            table.setflags(write=False)
        return moves, cell

    # -- observations ------------------------------------------------------------------------------

    def observe(self) -> np.ndarray:
        """Every vessel's observation vector, float32 (n, obs_dim), entries in [-1, 1].

        Field order and scaling: see :func:`obs_layout` and the env docstring.
        """
        data = self.data
        assert data is not None
        lay = self.layout
        k = min(self.frame + 1, TRUTH_FRAMES - 1)
        obs = self._obs
        obs[:, lay["time"]] = self._eye[self.frame]
        obs[:, lay["position"]] = self.pos * self._xy_scale - 1.0
        obs[:, lay["heading"]] = HEADING_VECTORS[self.heading]
        eta = self._moves.eta * (1.0 / ETA_SCALE)
        obs[:, lay["eta_ahead"]] = np.minimum(np.maximum(eta, -1.0), 1.0)
        obs[:, lay["legal"]] = self._moves.legal
        cell = self._cell + self.pad
        base = cell[:, 1] * self.width + cell[:, 0]
        quality = data.quality_pad[k]
        qs = lay["quality_counts"]
        for v in range(self.n):
            h = self.heading[v]
            counts = np.bincount(quality[base[v] + self._sector[h]], minlength=N_QUALITY_CLASSES + 1)
            obs[v, qs] = counts[:N_QUALITY_CLASSES] * self._sector_inv[h]
        innovation = self._innovation * (1.0 / self.config.innovation_scale_k)
        obs[:, lay["innovation"].start] = np.minimum(np.maximum(innovation, -1.0), 1.0)
        if self.n > 1:
            rel = (self.pos[None, :, :] - self.pos[:, None, :]) * (self._xy_scale / 2.0)  # (n, n, 2)
            obs[:, lay["others"]] = rel[self._off_diagonal].reshape(self.n, -1)
        # A copy: the buffer is reused every step and callers (replay buffers) keep what they get.
        return obs.copy()

    def patch_corners(self) -> np.ndarray:
        """Grid cell (x, y) of each vessel's patch's south-west pixel (may lie off the box), (n, 2)."""
        return np.rint(self.pos).astype(np.intp) - self.config.patch_size // 2

    def patches(self) -> np.ndarray:
        """Local images centred on each vessel, uint8 (n, 3, P, P); row 0 is the patch's south edge.

        Channels: eta of the next frame, ``(clip(eta / 4, -1, 1) + 1) * 127.5`` (128 where blocked or off
        the box); blocked or off the box (255, else 0); other vessels' cells (255, else 0).
        """
        data = self.data
        assert data is not None
        p = self.config.patch_size
        k = min(self.frame + 1, TRUTH_FRAMES - 1)
        out = np.zeros((self.n, 3, p, p), dtype=np.uint8)
        corner = self.patch_corners() + self.pad
        cell = np.rint(self.pos).astype(np.intp) + self.pad
        for v in range(self.n):
            x0, y0 = corner[v]
            out[v, 0] = data.eta_pad[k, y0 : y0 + p, x0 : x0 + p]
            out[v, 1] = data.blocked_pad[y0 : y0 + p, x0 : x0 + p] * np.uint8(255)
            for u in range(self.n):
                if u != v:
                    dx, dy = cell[u, 0] - x0, cell[u, 1] - y0
                    if 0 <= dx < p and 0 <= dy < p:
                        out[v, 2, dy, dx] = 255
        return out


# Old import paths of names that live elsewhere now: reading one from here warns with its new path.
moved_names(
    __name__,
    {
        "N_ACTIONS": "sb3_ocean.envs.kinematics",
        "N_HEADINGS": "sb3_ocean.envs.kinematics",
        "NEXT_HEADING": "sb3_ocean.envs.kinematics",
        "check_starts": "sb3_ocean.envs.starts",
        "legal_start_cells": "sb3_ocean.envs.starts",
        "pack_starts": "sb3_ocean.envs.starts",
        "wet_stencil": "sb3_ocean.envs.starts",
    },
)
