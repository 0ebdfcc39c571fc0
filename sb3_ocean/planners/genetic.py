"""A genetic algorithm over heading sequences, minimising the posterior variance of the whole path.

The paper's "traditional" method (and Heaney et al.'s GA-based optimal sampling): at the episode's
first predict the GA plans every remaining step of every vessel, then the plan is replayed.

- Genome: one action (heading change, 0..6) per remaining step and vessel, step-major, vessel-minor.
- Decoding: the genome is flown with the survey core's own kinematics and legality
  (:class:`~sb3_ocean.planners.moves.MoveProbe`, the whole population at once). A gene whose move is
  illegal is repaired to the legal action with the smallest change of turn (ties to the smaller turn);
  one that is legal but leads into a trap (no legal move within ``lookahead`` steps) or, in a fleet,
  ends closer than the safety distance to an earlier vessel's chosen move, is repaired likewise to the
  nearest move free of that, where one exists (traps weigh more than clashes). The replayed plan is
  the repaired one.
- Fitness: ``-(tr(Pa) + tr(B) (refusals + collisions))``, tr(Pa) of the analysis of the samples already
  taken plus the path's samples: the incremental analysis of the greedy planners
  (:func:`~sb3_ocean.assimilation.ensemble_sequential.sequential_analysis`; exact under a static B,
  equal to the evaluation's :func:`~sb3_ocean.assimilation.oi.analysis`, and on its verification
  lattice under an ensemble or hybrid B) of the samples taken, extended by every path of the
  population in one call (``candidate_set_variance_drops``; genomes that decode to one path are
  scored once). tr(Pa) < tr(B), so any feasible path beats any path with a refusal or a collision.

Built on PyGAD (maintained, numpy-native, integer gene spaces, per-instance seeded generators, batch
fitness so that a population is decoded in one vectorised flight); DEAP would need its toolbox
boilerplate and pymoo brings an optimisation framework we do not use.
"""

from __future__ import annotations

import hashlib
from dataclasses import fields
from typing import Any

import numpy as np

from sb3_ocean.assimilation.config import AssimilationConfig
from sb3_ocean.assimilation.ensemble_sequential import sequential_analysis
from sb3_ocean.envs.assimilation_reward import assimilation_config_for
from sb3_ocean.envs.kinematics import N_ACTIONS, STRAIGHT, FleetState, Moves, advance
from sb3_ocean.ocean.scenario import TRUTH_FRAMES
from sb3_ocean.planners.base import BasePlanner, register_planner
from sb3_ocean.planners.moves import MoveProbe

#: Plans kept per planner, keyed by geometry (see ``GeneticPlanner._geometry_key``).
PLAN_CACHE_SIZE = 64


def _take_states(state: FleetState, rows: np.ndarray) -> FleetState:
    """Some of a batch's vessel states."""
    return FleetState(state.pos[rows], state.heading[rows], state.index[rows], state.weight[rows],
                      state.frame)


def _take_moves(moves: Moves, rows: np.ndarray) -> Moves:
    """The moves of some of a batch's vessel states."""
    return Moves(*(getattr(moves, f.name)[rows] for f in fields(Moves)))


def _int_param(name: str, value: Any, low: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
        raise ValueError(f"GeneticPlanner {name} must be an int >= {low}, got {value!r}")
    return int(value)


@register_planner
class GeneticPlanner(BasePlanner):
    """Plans the whole heading sequence by a GA at the episode start and replays it.

    :param env: the env it acts in
    :param population: solutions per generation, >= 2
    :param generations: generations, >= 1
    :param parents: parents mating per generation, 1..population
    :param mutation_probability: probability that a gene is redrawn, in [0, 1]; None: about four genes
        per child, ``min(0.1, 4 / genes)`` (an early gene moves the whole rest of the path, so long
        fleet genomes need a lower rate)
    :param seed: seed of the GA's generators (None: fresh entropy)
    :param lookahead: steps for which decoding keeps a legal move open when it repairs, >= 0
    :param assimilation: the analysis error model (default: the env's, see
        :func:`~sb3_ocean.envs.assimilation_reward.assimilation_config_for`); use the evaluation's
    """

    name = "genetic"
    accepts_seed = True

    def __init__(
        self,
        env: Any,
        population: int = 24,
        generations: int = 30,
        parents: int = 8,
        mutation_probability: float | None = None,
        seed: int | None = None,
        lookahead: int = 2,
        assimilation: AssimilationConfig | None = None,
    ) -> None:
        super().__init__(env)
        self.population = _int_param("population", population, 2)
        self.generations = _int_param("generations", generations, 1)
        self.parents = _int_param("parents", parents, 1)
        if self.parents > self.population:
            raise ValueError(f"GeneticPlanner parents must be <= population ({population}), got {parents}")
        if mutation_probability is not None and (
            isinstance(mutation_probability, bool)
            or not isinstance(mutation_probability, (int, float))
            or not 0.0 <= mutation_probability <= 1.0
        ):
            raise ValueError(
                "GeneticPlanner mutation_probability must be a number in [0, 1], "
                f"got {mutation_probability!r}"
            )
        self.mutation_probability = None if mutation_probability is None else float(mutation_probability)
        if seed is not None:
            _int_param("seed", seed, 0)
        self.seed = seed
        self.lookahead = _int_param("lookahead", lookahead, 0)
        if assimilation is not None and not isinstance(assimilation, AssimilationConfig):
            raise ValueError(
                "GeneticPlanner assimilation must be an AssimilationConfig or None, "
                f"got {type(assimilation).__name__}"
            )
        default = assimilation_config_for(self.survey.config)
        self.assimilation = default if assimilation is None else assimilation
        self._probe = MoveProbe(self.survey)
        self._plan = np.zeros((0, 0), dtype=np.intp)  # (steps, n) repaired actions
        self._plan_start = -1
        self._plan_key: tuple[Any, ...] | None = None
        self._cache: dict[tuple[Any, ...], tuple[np.ndarray, int, float]] = {}
        self._base: Any = None  # the incremental analysis of the samples taken
        self._base_key: tuple[Any, ...] | None = None
        #: Fitness of the replayed plan (see the module docstring), set by :meth:`plan`.
        self.best_fitness = float("nan")

    # -- decoding and fitness --------------------------------------------------------------------

    def fly(self, genomes: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Fly genomes from the survey's current state with the core's kinematics, repairing illegal genes.

        :param genomes: actions, (B, steps, n)
        :return: repaired actions (B, steps, n), sample positions (B, steps, n, 2) in cells, refusals
            (B,) and collisions (B,) counted per vessel and step
        """
        survey = self.survey
        genomes = np.asarray(genomes, dtype=np.intp)
        n_sol, steps, n = genomes.shape
        start = survey.fleet_state()
        state = FleetState(
            pos=np.tile(start.pos, (n_sol, 1)),
            heading=np.tile(start.heading, n_sol),
            index=np.tile(start.index, (n_sol, 1)),
            weight=np.tile(start.weight, (n_sol, 1)),
            frame=start.frame,
        )
        actions = np.empty_like(genomes)
        pos = np.empty((n_sol, steps, n, 2))
        refused = np.zeros(n_sol, dtype=np.int64)
        collided = np.zeros(n_sol, dtype=np.int64)
        turn_cost = np.abs(np.arange(N_ACTIONS)[None, :] - np.arange(N_ACTIONS)[:, None]) * 4.0
        turn_cost += np.abs(np.arange(N_ACTIONS) - STRAIGHT)[None, :]  # ties go to the smaller turn
        clearance = survey.config.safety_distance_cells
        clash_cost = 100.0 * float(turn_cost.max())
        trap_cost = 10.0 * clash_cost  # a trap costs a refusal every step after, a clash one collision
        for t in range(steps):
            moves = self._probe.moves(state)
            gene = genomes[:, t, :].reshape(-1)
            # Repair: the legal action nearest the gene; a state with no legal move keeps the gene.
            cost = np.where(moves.legal, turn_cost[gene], np.inf)  # (B n, 7)
            # A legal gene that keeps a way open and clashes with no earlier vessel costs less than
            # every other move (at least 3 more per step of turn), so it stays: only the other states
            # need the look-ahead of all seven moves.
            probed = np.zeros(gene.size, dtype=bool)
            if self.lookahead:
                fine = moves.legal[np.arange(gene.size), gene]
                fine &= self._probe.onward_after(state, moves, gene, self.lookahead)
                self._add_trap_costs(state, moves, np.flatnonzero(~fine), cost, probed, trap_cost)
            by_vessel = cost.reshape(n_sol, n, N_ACTIONS)
            ends = moves.end.reshape(n_sol, n, N_ACTIONS, 2)
            chosen = np.empty((n_sol, n), dtype=np.intp)
            for v in range(n):
                if v:
                    # Keep clear of the vessels repaired before this one: a clash costs more than any turn.
                    earlier = ends[np.arange(n_sol)[:, None], np.arange(v)[None, :], chosen[:, :v]]
                    gap = np.sqrt(((ends[:, v, :, None, :] - earlier[:, None, :, :]) ** 2).sum(axis=-1))
                    clash = gap.min(axis=2) < clearance  # (B, 7)
                    by_vessel[:, v] += np.where(clash, clash_cost, 0.0)
                    if self.lookahead:
                        clashing = np.flatnonzero(clash[np.arange(n_sol), genomes[:, t, v]]) * n + v
                        self._add_trap_costs(state, moves, clashing, cost, probed, trap_cost)
                chosen[:, v] = np.argmin(by_vessel[:, v], axis=1)
            repaired = np.where(moves.legal.any(axis=1), chosen.reshape(-1), gene)
            state, refusal = advance(state, moves, repaired)
            actions[:, t, :] = repaired.reshape(n_sol, n)
            pos[:, t] = state.pos.reshape(n_sol, n, 2)
            refused += refusal.reshape(n_sol, n).sum(axis=1)
            if n > 1:
                p = pos[:, t]
                dist = np.sqrt(((p[:, :, None, :] - p[:, None, :, :]) ** 2).sum(axis=-1))
                dist[:, np.arange(n), np.arange(n)] = np.inf
                collided += (dist < survey.config.safety_distance_cells).any(axis=2).sum(axis=1)
        return actions, pos, refused, collided

    def _add_trap_costs(self, state: FleetState, moves: Moves, rows: np.ndarray, cost: np.ndarray,
                        probed: np.ndarray, trap_cost: float) -> None:
        """Add ``trap_cost`` to the moves of some states that leave no legal move within ``lookahead``
        steps, once per state.

        :param state: the batch's vessel states
        :param moves: their moves
        :param rows: the states to probe, (r,)
        :param cost: the repair costs, (b, 7), updated in place
        :param probed: which states are probed already, (b,), updated in place
        :param trap_cost: the cost of a trap
        """
        rows = rows[~probed[rows]]
        if rows.size:
            safe = self._probe.safe(_take_states(state, rows), _take_moves(moves, rows), self.lookahead)
            cost[rows] += np.where(safe, 0.0, trap_cost)
            probed[rows] = True

    def fitness(self, genomes: np.ndarray) -> np.ndarray:
        """``-(tr(Pa) + tr(B) (refusals + collisions))`` of each genome's decoded path, K^2.

        :param genomes: actions, (B, steps, n)
        :return: (B,)
        """
        survey = self.survey
        _, pos, refused, collided = self.fly(genomes)
        n_sol, steps, n, _ = pos.shape
        # Genomes that decode to one path are scored once: a population repeats its elite, and repairs
        # make different genes fly alike.
        paths, inverse = np.unique(pos.reshape(n_sol, -1), axis=0, return_inverse=True)
        n_paths = paths.shape[0]
        frames = np.repeat(survey.frame + 1 + np.arange(steps), n)
        vessels = np.tile(np.arange(n), steps)
        samples = survey.hypothetical_samples(
            paths.reshape(-1, 2), np.tile(frames, n_paths), np.tile(vessels, n_paths)
        ).reshape(n_paths, steps * n)
        base = self._analysis_base()
        posterior = base.posterior_trace - base.candidate_set_variance_drops(samples)
        return -(posterior[inverse.reshape(-1)] + base.prior_trace * (refused + collided))

    def _analysis_base(self) -> Any:
        """The incremental analysis of the samples taken so far (kept while they do not change)."""
        survey = self.survey
        data = survey.data
        assert data is not None
        taken = survey.tracks
        key = (self._forecast_digest(), survey.frame, taken.tobytes())
        if self._base_key != key:
            base = sequential_analysis(data.scenario, self.assimilation)
            if taken.size:
                base.add(taken)
            self._base, self._base_key = base, key
        return self._base

    # -- planning and replay ---------------------------------------------------------------------

    def _geometry_key(self) -> tuple[Any, ...]:
        """What a plan depends on: the fleet's state, the samples taken, the blocked cells and the sea.

        tr(Pa) depends on where and when samples are taken, never on the measured values, so two
        scenarios with the same sea, barriers and start (the paper settings fix the start cells) share
        one plan: evaluating a setting over many scenarios runs the GA once.
        """
        survey = self.survey
        data = survey.data
        assert data is not None
        tracks = survey.tracks
        return (
            survey.frame,
            survey.pos.tobytes(),
            survey.heading.tobytes(),
            tracks["x"].tobytes(),
            tracks["y"].tobytes(),
            data.blocked.tobytes(),
            data.scenario.sea.tobytes(),
            data.scenario.truth_times_h.tobytes(),
            # An ensemble B is drawn from the forecast: then the plan depends on the scenario too.
            self._forecast_digest() if self.assimilation.uses_ensemble else None,
        )

    def _forecast_digest(self) -> str:
        data = self.survey.data
        assert data is not None
        background = np.ascontiguousarray(data.scenario.background)
        return hashlib.blake2b(background.tobytes(), digest_size=16).hexdigest() + str(data.scenario.seed)

    def plan(self) -> np.ndarray:
        """Run the GA from the survey's current state; returns and stores the plan, (steps, n) actions."""
        try:
            import pygad
        except ImportError as error:  # an optional dependency: the "ga" extra
            raise ImportError("GeneticPlanner needs PyGAD: pip install 'sb3-ocean[ga]'") from error

        survey = self.survey
        n, steps = survey.n, TRUTH_FRAMES - 1 - survey.frame
        shape = (steps, n)

        def batch_fitness(ga: Any, solutions: np.ndarray, indices: Any) -> list[float]:
            return list(self.fitness(np.asarray(solutions, dtype=np.intp).reshape(-1, *shape)))

        # Seed the population with the straight path so the GA starts from a feasible, spread-out track.
        rng = np.random.default_rng(self.seed)
        initial = rng.integers(N_ACTIONS, size=(self.population, steps * n))
        initial[0] = STRAIGHT
        rate = min(0.1, 4.0 / (steps * n)) if self.mutation_probability is None else self.mutation_probability
        ga = pygad.GA(
            num_generations=self.generations,
            num_parents_mating=self.parents,
            fitness_func=batch_fitness,
            fitness_batch_size=self.population,
            initial_population=initial,
            gene_space=list(range(N_ACTIONS)),
            gene_type=int,
            parent_selection_type="tournament",
            K_tournament=3,
            keep_elitism=1,
            crossover_type="two_points",
            mutation_type="random",
            mutation_probability=rate,
            random_seed=self.seed,
            suppress_warnings=True,
        )
        ga.run()
        best, best_fitness, _ = ga.best_solution(ga.last_generation_fitness)
        actions, *_ = self.fly(np.asarray(best, dtype=np.intp).reshape(1, *shape))
        self._plan = actions[0]
        self._plan_start = survey.frame
        self.best_fitness = float(best_fitness)
        return self._plan.copy()

    def act(self, n: int, deterministic: bool) -> np.ndarray:
        """The plan's actions for the current frame, planning first at a new episode, (n,).

        :param n: vessels (the bound survey's)
        :param deterministic: ignored: the plan is fixed once made (its randomness is ``seed``'s)
        """
        survey = self.survey
        if survey.frame == 0 or self._plan_start < 0 or not (
            0 <= survey.frame - self._plan_start < self._plan.shape[0]
        ):
            key = self._geometry_key()
            if key != self._plan_key:
                cached = self._cache.get(key)
                if cached is None:
                    self.plan()
                    self._cache[key] = (self._plan, self._plan_start, self.best_fitness)
                    while len(self._cache) > PLAN_CACHE_SIZE:
                        self._cache.pop(next(iter(self._cache)))
                else:
                    self._plan, self._plan_start, self.best_fitness = cached
                self._plan_key = key
        return self._plan[survey.frame - self._plan_start]
