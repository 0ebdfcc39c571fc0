"""The measured CPU costs behind the reproduction's cost estimate
(:func:`sb3_ocean.experiments.reproduce.estimate_cost`); ``benchmarks/bench_reproduce.py`` measures
them."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

from sb3_ocean.ocean.twins import DEFAULT_TWIN

#: Measured CPU seconds per environment step (summed over vessel slots) of training with the zoo
#: configs and the paper's reward, on the single-vessel and the two-vessel setting:
#: ``benchmarks/bench_reproduce.py`` (one torch thread, one BLAS thread) on the 2-core AMD EPYC machine
#: of docs/reproduce.md with other jobs on the other core, the largest of the runs on the three twins
#: (the paper's reward does not touch B, so the twins train at one cost: their runs differed by less
#: than the runs' noise, in no consistent direction). A VecEnv call steps every vessel and
#: ``train_freq`` counts calls, so the update cost per slot falls as 1/n: :func:`train_step_cost` fits
#: ``a + b / n`` through the two points. Keys: the registry's algorithms and the reproduction's variants
#: (``d3rqn_uni``: D3RQN with a one-directional LSTM).
TRAIN_STEP_COST_S: dict[str, tuple[float, float]] = {
    "dqn": (0.00221, 0.00139),
    "d3qn": (0.00276, 0.00153),
    "drqn": (0.00628, 0.00333),
    "d3rqn": (0.01572, 0.00777),
    # Not benchmarked: DRQN's figures times 1.08, the ratio of their training CPU in the quick
    # reproduction of docs/results/quick (5.1 against 4.7 ms per step, single vessel).
    "d3rqn_uni": (0.00678, 0.00360),
}


@dataclass(frozen=True)
class TwinCosts:
    """Measured CPU costs of the work that depends on the twin's B, behind
    :func:`~sb3_ocean.experiments.reproduce.estimate_cost`.

    From ``benchmarks/bench_reproduce.py --twin TWIN``, as :data:`TRAIN_STEP_COST_S`.

    :param assimilation_reward_step_s: extra CPU seconds per slot step of the assimilation reward (the
        incremental analysis under the twin's B)
    :param survey_step_s: extra CPU seconds per slot step of the learning recipe's env (the assimilation
        reward and the information observation) over the paper's, measured over 100 episodes, in which
        the 64-scenario pool draws most of its members once (an upper bound for longer runs)
    :param eval_scenario_s: policy kind (``learned`` or a planner) -> CPU seconds to evaluate one
        scenario per vessel in a cell: the twin's ensemble members (counted in every cell, an upper bound:
        a worker's member cache keeps them for later cells while they fit), the survey, the
        analysis and its scores, measured on one vessel and counted per vessel (the members are drawn
        once per scenario, so a fleet's figure is an upper bound). Generating the scenarios is left
        out: the grid's on-disk scenario cache generates each (season, scenario) once for the whole
        reproduction, minutes in all.
    """

    assimilation_reward_step_s: float
    eval_scenario_s: Mapping[str, float]
    survey_step_s: float


#: Measured costs per twin (:data:`~sb3_ocean.ocean.twins.TWINS`): the static B of ``homogeneous``
#: is a small dense solve; the flow twins' hybrid B draws 40 members per scenario and analyses every
#: state cell against them.
TWIN_COSTS: dict[str, TwinCosts] = {
    # The larger of two runs per figure (5 and 10 scenarios; the genetic planner 2): upper bounds.
    "homogeneous": TwinCosts(
        0.00122,
        {"learned": 0.064, "random": 0.020, "lawnmower": 0.079, "greedy_eta": 0.039, "greedy_variance": 0.115,
         "genetic": 4.26},
        0.00357,
    ),
    "paper": TwinCosts(
        0.00291,
        {"learned": 0.234, "random": 0.218, "lawnmower": 0.221, "greedy_eta": 0.232, "greedy_variance": 0.418,
         "genetic": 7.9},
        0.00656,
    ),
    "fronts": TwinCosts(
        0.00140,
        {"learned": 0.352, "random": 0.236, "lawnmower": 0.374, "greedy_eta": 0.215, "greedy_variance": 0.467,
         "genetic": 4.95},
        0.00972,
    ),
}


def twin_costs(twin: str | None) -> TwinCosts:
    """The measured costs of ``twin`` (None: the default twin)."""
    return TWIN_COSTS[DEFAULT_TWIN if twin is None else twin]


def train_step_cost(algo: str, n_vessels: int) -> float:
    """Estimated CPU seconds per slot step of training ``algo`` with ``n_vessels`` vessels."""
    single, dual = TRAIN_STEP_COST_S[algo]
    b = 2 * (single - dual)
    a = max(single - b, 0.0)
    return a + (single - a) / n_vessels


def cpu_time(hours: float, prefix: str = "CPU-") -> str:
    """A time in the unit that shows it: ``12.3 CPU-h`` from an hour, ``4.2 CPU-min`` from a minute,
    else ``35 CPU-s`` (``< 1 CPU-s`` below half a second).

    :param hours: hours, >= 0
    :param prefix: before the unit: ``"CPU-"`` for CPU time, ``""`` for wall time (``12.3 h``)
    """
    if hours >= 1:
        return f"{hours:.1f} {prefix}h"
    minutes = hours * 60
    if minutes >= 1:
        return f"{minutes:.1f} {prefix}min" if minutes < 10 else f"{minutes:.0f} {prefix}min"
    seconds = hours * 3600
    return f"< 1 {prefix}s" if seconds < 0.5 else f"{seconds:.0f} {prefix}s"
