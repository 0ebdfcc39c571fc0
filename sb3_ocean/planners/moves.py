"""The vessels' moves as the planners see them: the survey core's own kinematics, from any state.

After every step the survey core tabulates the 7 moves of each vessel (heading after the turn, end
point by eq. 1, legality of eq. 12 tested along the segment, eta and bilinear stencil of the sample the
move takes): ``Survey.moves``. Planners need the same table for hypothetical states too (a few steps of
look-ahead, a genetic algorithm's whole candidate paths): ``Survey.moves_from(state)`` runs the core's
own tabulation on any batch of :class:`~sb3_ocean.envs.kinematics.FleetState`, so there is no second
copy of eq. (1) or of the legality test. :class:`MoveProbe` adds the look-ahead tests built on it.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from sb3_ocean.deprecation import moved_names
from sb3_ocean.envs.kinematics import N_ACTIONS, STRAIGHT, FleetState, Moves, advance, successors
from sb3_ocean.envs.survey import Survey
from sb3_ocean.ocean.scenario import TRUTH_FRAMES

__all__ = [ "MoveProbe", "pick_moves", "ranked_moves"]


class MoveProbe:
    """Look-ahead on one survey's scenario: the core's move table for any batch of vessel states.

    :param survey: the survey whose configuration, grid and current scenario the probe reads
    """

    def __init__(self, survey: Survey) -> None:
        self.survey = survey

    def moves(self, state: FleetState) -> Moves:
        """The 7 moves of every state in the batch for the frame after ``state.frame``.

        :param state: b vessel states
        """
        return self.survey.moves_from(state)

    def viable(self, state: FleetState, moves: Moves) -> np.ndarray:
        """Legal moves after which the vessel can circle (hard left or hard right) for a full turn.

        Eight 45-degree turns close a loop exactly (the step vectors sum to zero), so a vessel that can
        fly that circle can keep flying it: viability is invariant and such a vessel is never trapped,
        whatever the episode's length. The circle needs about 13 cells of room at the default speed.

        :param state: b vessel states
        :param moves: their moves
        :return: (b, 7) bool
        """
        b = state.size
        child = successors(state, moves)
        k = child.size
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
        :param moves: their moves (``self.moves(state)``, or ``Survey.moves`` for the fleet's state)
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
        child = successors(state, moves)
        return self.safe(child, self.moves(child), depth - 1).any(axis=1).reshape(state.size, N_ACTIONS)

    def onward_after(self, state: FleetState, moves: Moves, actions: np.ndarray, depth: int) -> np.ndarray:
        """:meth:`onward` of one move per state: whether a legal move remains for ``depth`` steps after
        it, a seventh of the look-ahead.

        :param state: b vessel states
        :param moves: their moves
        :param actions: the move of each state, 0..6, (b,)
        :param depth: further steps that must stay possible, >= 0
        :return: (b,) bool, ``onward(state, moves, depth)[arange(b), actions]``
        """
        depth = min(depth, TRUTH_FRAMES - 2 - state.frame)
        if depth <= 0:
            return np.ones(state.size, dtype=bool)
        child, _ = advance(state, moves, actions)
        return np.asarray(self.safe(child, self.moves(child), depth - 1).any(axis=1))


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
    state, moves = survey.fleet_state(), survey.moves
    escape = probe.onward(state, moves, 1) & ~moves.legal.any(axis=1, keepdims=True)
    return moves, [probe.viable(state, moves), probe.safe(state, moves, lookahead), moves.legal, escape]


# Old import paths of names that live elsewhere now: reading one from here warns with its new path.
moved_names(
    __name__,
    {
        "STRAIGHT": "sb3_ocean.envs.kinematics",
        "FleetState": "sb3_ocean.envs.kinematics",
        "Moves": "sb3_ocean.envs.kinematics",
        "advance": "sb3_ocean.envs.kinematics",
    },
)
