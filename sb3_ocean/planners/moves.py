"""The vessels' moves as the planners see them: the survey core's own kinematics, from any state.

The survey core tabulates, after every step, the 7 moves of each vessel (heading after the turn, end
point by eq. 1, legality of eq. 12 tested along the segment, eta and bilinear stencil of the sample the
move takes). Planners need the same table for the current state and for hypothetical states (a few
steps of look-ahead, a genetic algorithm's whole candidate paths). Rather than a second copy of eq. (1)
and of the legality test, :class:`MoveProbe` runs the core's own tabulation on a batch of states: a
:class:`~sb3_ocean.envs.survey.Survey` with one "vessel" per state, pointed at the episode's scenario.

This module is the one place that reads the survey core's candidate tables (``Survey._candidates`` and
the ``_cand_*`` arrays); when the core exposes them publicly, only this module changes.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from sb3_ocean.envs.survey import N_ACTIONS, Survey, SurveyData
from sb3_ocean.ocean.scenario import TRUTH_FRAMES

#: Action that keeps the heading (0 degrees of turn).
STRAIGHT = N_ACTIONS // 2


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


@dataclass(frozen=True)
class FleetState:
    """Where b vessels stand: what the next move depends on.

    :param pos: positions, cell coordinates (x, y), (b, 2)
    :param heading: heading indices, (b,)
    :param index: flat grid indices of the last sample's stencil, (b, 4) (a refused move samples there)
    :param weight: its bilinear weights, (b, 4)
    :param frame: the frame last sampled, 0..20
    """

    pos: np.ndarray
    heading: np.ndarray
    index: np.ndarray
    weight: np.ndarray
    frame: int


def current_state(survey: Survey) -> FleetState:
    """The fleet's state now.

    :param survey: a survey after reset
    """
    return FleetState(
        pos=survey.pos.copy(),
        heading=survey.heading.copy(),
        index=survey._index.copy(),
        weight=survey._weight.copy(),
        frame=int(survey.frame),
    )


def current_moves(survey: Survey) -> Moves:
    """The fleet's 7 moves from its current state, as the survey core tabulated them.

    :param survey: a survey after reset
    """
    legal = survey._legal.copy()
    end = np.where(legal[..., None], survey._cand_end, survey.pos[:, None, :])
    return Moves(
        heading=survey._cand_heading.copy(),
        end=end,
        legal=legal,
        eta=survey._cand_eta.copy(),
        index=survey._cand_index.copy(),
        weight=survey._cand_weight.copy(),
    )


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


class MoveProbe:
    """The survey core's move table for arbitrary batches of vessel states on one survey's scenario.

    :param survey: the survey whose configuration, grid and current scenario the probe reads
    """

    def __init__(self, survey: Survey) -> None:
        self.survey = survey
        self._probes: dict[int, Survey] = {}

    def _probe(self, b: int, data: SurveyData) -> Survey:
        probe = self._probes.get(b)
        if probe is None:
            config = self.survey.config.replace(n_vessels=b, start_cells=None, start_headings_deg=None)
            probe = Survey(config, self.survey.grid)
            self._probes[b] = probe
        probe.data = data
        return probe

    def moves(self, state: FleetState) -> Moves:
        """The 7 moves of every state in the batch for the frame after ``state.frame``.

        :param state: b vessel states
        """
        data = self.survey.data
        if data is None:
            raise RuntimeError("MoveProbe needs a survey after reset")
        b = int(state.heading.size)
        probe = self._probe(b, data)
        probe.pos = np.asarray(state.pos, dtype=np.float64)
        probe.heading = np.asarray(state.heading, dtype=np.intp)
        probe.frame = state.frame
        probe._index, probe._weight = state.index, state.weight
        probe._candidates()
        legal = probe._legal.copy()
        return Moves(
            heading=probe._cand_heading.copy(),
            end=np.where(legal[..., None], probe._cand_end, probe.pos[:, None, :]),
            legal=legal,
            eta=probe._cand_eta.copy(),
            index=probe._cand_index.copy(),
            weight=probe._cand_weight.copy(),
        )

    def viable(self, state: FleetState, moves: Moves) -> np.ndarray:
        """Legal moves after which the vessel can circle (hard left or hard right) for a full turn.

        Eight 45-degree turns close a loop exactly (the step vectors sum to zero), so a vessel that can
        fly that circle can keep flying it: viability is invariant and such a vessel is never trapped,
        whatever the episode's length. The circle needs about 13 cells of room at the default speed.

        :param state: b vessel states
        :param moves: their moves
        :return: (b, 7) bool
        """
        b = state.heading.size
        rows = np.repeat(np.arange(b), N_ACTIONS)
        actions = np.tile(np.arange(N_ACTIONS), b)
        expanded = Moves(*(np.asarray(getattr(moves, f))[rows] for f in Moves.__dataclass_fields__))
        parent = FleetState(state.pos[rows], state.heading[rows], state.index[rows], state.weight[rows],
                            state.frame)
        child, _ = advance(parent, expanded, actions)
        k = rows.size
        # Both circles at once: the first k states turn hard right (action 0), the next k hard left.
        circling = FleetState(
            np.concatenate([child.pos, child.pos]), np.concatenate([child.heading, child.heading]),
            np.concatenate([child.index, child.index]), np.concatenate([child.weight, child.weight]),
            min(child.frame, TRUTH_FRAMES - 2),
        )
        turn = np.concatenate([np.zeros(k, dtype=np.intp), np.full(k, N_ACTIONS - 1, dtype=np.intp)])
        ok = np.ones(2 * k, dtype=bool)
        for _ in range(round(360.0 / 45.0)):
            circle_moves = self.moves(circling)
            ok &= circle_moves.legal[np.arange(2 * k), turn]
            circling, _ = advance(circling, circle_moves, turn)
            # The frame only selects which eta is tabulated; legality does not depend on it.
            circling = FleetState(circling.pos, circling.heading, circling.index, circling.weight,
                                  min(circling.frame, TRUTH_FRAMES - 2))
        return moves.legal & (ok[:k] | ok[k:]).reshape(b, N_ACTIONS)

    def safe(self, state: FleetState, moves: Moves, depth: int) -> np.ndarray:
        """Legal moves after which the vessel keeps a legal move for ``depth`` more steps.

        Look-ahead stops at the episode's last frame, so no step past it is demanded.

        :param state: b vessel states
        :param moves: their moves (``self.moves(state)`` or :func:`current_moves`)
        :param depth: further steps that must stay possible, >= 0
        :return: (b, 7) bool
        """
        return moves.legal & self.onward(state, moves, depth)

    def onward(self, state: FleetState, moves: Moves, depth: int) -> np.ndarray:
        """Moves, taken or refused, after which a legal move remains for ``depth`` steps.

        A refused move still turns the vessel, so a vessel facing the edge with no legal move can turn
        in place towards open water: these are the moves that do so.

        :param state: b vessel states
        :param moves: their moves
        :param depth: further steps that must stay possible, >= 0
        :return: (b, 7) bool
        """
        depth = min(depth, TRUTH_FRAMES - 2 - state.frame)
        if depth <= 0:
            return np.ones_like(moves.legal)
        b = state.heading.size
        rows = np.repeat(np.arange(b), N_ACTIONS)
        actions = np.tile(np.arange(N_ACTIONS), b)
        expanded = Moves(*(np.asarray(getattr(moves, f))[rows] for f in Moves.__dataclass_fields__))
        parent = FleetState(state.pos[rows], state.heading[rows], state.index[rows], state.weight[rows],
                            state.frame)
        child, _ = advance(parent, expanded, actions)
        child_moves = self.moves(child)
        return self.safe(child, child_moves, depth - 1).any(axis=1).reshape(b, N_ACTIONS)


def pick_moves(
    moves: Moves,
    preferred: Sequence[np.ndarray],
    score: Callable[[int, np.ndarray], np.ndarray],
    safety_distance: float,
) -> np.ndarray:
    """Vessel by vessel, the best-scoring move among the most preferred ones that keep clear of the others.

    Vessel ``v`` chooses among the moves of the first mask in ``preferred`` that has one ending at least
    ``safety_distance`` from where vessels ``0..v-1`` chose to go (later vessels then keep clear of it);
    failing that, among the first mask's moves regardless of clearance; failing everything, any move.
    Pass masks from the most to the least demanding, e.g. ``[viable, safe, legal]``.

    :param moves: the fleet's moves, n vessels
    :param preferred: (n, 7) masks of acceptable moves, most preferred first
    :param score: ``score(v, chosen)`` -> (7,) scores of vessel ``v``'s moves given the actions
        ``chosen`` (v,) of the vessels before it (higher is better)
    :param safety_distance: the env's collision distance, cells
    :return: actions (n,)
    """
    n = moves.legal.shape[0]
    chosen = np.zeros(n, dtype=np.intp)
    for v in range(n):
        ends = moves.end[np.arange(v), chosen[:v]]  # (v, 2)
        if v:
            gap = np.sqrt(((moves.end[v][:, None, :] - ends[None, :, :]) ** 2).sum(axis=-1)).min(axis=1)
            clear = gap >= safety_distance
        else:
            clear = np.ones(N_ACTIONS, dtype=bool)
        options = [m[v] & clear for m in preferred] + [m[v] for m in preferred]
        allowed = next((m for m in options if m.any()), np.ones(N_ACTIONS, dtype=bool))
        s = np.where(allowed, np.asarray(score(v, chosen[:v]), dtype=np.float64), -np.inf)
        # Ties go to the smallest turn: the straight move first, then +-15, +-30, +-45 degrees.
        order = np.argsort(np.abs(np.arange(N_ACTIONS) - STRAIGHT), kind="stable")
        chosen[v] = order[int(np.argmax(s[order]))]
    return chosen


def ranked_moves(probe: MoveProbe, lookahead: int) -> tuple[Moves, list[np.ndarray]]:
    """The fleet's current moves and the masks :func:`pick_moves` prefers, most demanding first.

    ``[viable, safe, legal, escape]``: moves that leave a full circle open (never trapped), moves that
    keep a legal move for ``lookahead`` steps, legal moves, and, for a vessel with no legal move (a
    random start facing the edge), the refused turns after which one exists.

    :param probe: the probe of the bound survey
    :param lookahead: steps of the fallback look-ahead, >= 0
    """
    survey = probe.survey
    state, moves = current_state(survey), current_moves(survey)
    escape = probe.onward(state, moves, 1) & ~moves.legal.any(axis=1, keepdims=True)
    return moves, [probe.viable(state, moves), probe.safe(state, moves, lookahead), moves.legal, escape]
