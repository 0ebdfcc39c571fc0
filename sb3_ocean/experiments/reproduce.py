"""Reproduce the paper's experiment: train every (row, season, algorithm, seed), evaluate, tabulate, judge.

The paper (Tables 3-6) trains DQN, D3QN, DRQN and D3RQN for each of its six rows (1, 2 and 5 vessels,
barrier-free and with barrier) and four seasons, and scores their paths, beside random ones, by the
analysis RMSE of assimilating their samples. :func:`reproduce` does all of it from one
:class:`ReproduceConfig`:

1. **train** (:class:`~sb3_ocean.experiments.training.TrainRun`,
   :func:`~sb3_ocean.experiments.training.train_run`): one run per (row, season, algorithm, seed), with
   resumable checkpoints (a killed run continues from its last one; a finished run is skipped), a
   monitor file for the training curves and TensorBoard logs in ``<out>/tb/<row>_<season>/<ALGO>_<seed>``;
2. **evaluate** (:class:`~sb3_ocean.experiments.grid.GridCell`): every trained model and every
   planner on the same held-out scenarios of each season;
3. **report** (:mod:`sb3_ocean.experiments.report`): tables per season (mean and 95 % interval over
   training seeds and scenarios), one tidy file of every cell, figures (training curves, RMSE by
   season, every policy's paths on one scenario), and ``claims.md``, a verdict with intervals for
   each of the paper's claims.

Work runs through :func:`~sb3_ocean.experiments.grid.run_parallel`, on a local process pool or Ray.
Profiles size the whole: ``smoke`` (the test suite's, minutes), ``quick`` (under an hour on 2 cores),
``paper`` (the paper's grid; :func:`estimate_cost` gives its price before it starts).
"""

from __future__ import annotations

import contextlib
import functools
import json
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from sb3_ocean.common.utils import atomic_write_json
from sb3_ocean.deprecation import moved_names
from sb3_ocean.evaluation import MAX_EVAL_SCENARIOS
from sb3_ocean.experiments import training
from sb3_ocean.experiments.costs import TRAIN_STEP_COST_S, cpu_time, train_step_cost, twin_costs
from sb3_ocean.experiments.grid import (
    BACKENDS,
    CellResult,
    GridCell,
    check_workers,
    run_grid,
    run_parallel,
)
from sb3_ocean.experiments.tables import PAPER_ROWS, TABLE_SEASONS
from sb3_ocean.ocean.generator import VALIDATION_START
from sb3_ocean.ocean.twins import DEFAULT_TWIN, TWINS
from sb3_ocean.planners import PLANNERS
from sb3_ocean.registry import (
    ALGORITHMS,
    PAPER_ALGORITHMS,
    setting_of_row,
    survey_setting_of_row,
)

#: Training episodes of each of the paper's runs (Table 1).
PAPER_EPISODES = 10_000
REWARDS: tuple[str, ...] = ("paper", "assimilation")
#: Training recipes: ``"paper"``, the paper's settings with Table 1's zoo entries (and the ``rewards``
#: axis); ``"survey"``, the learning recipe's settings (``envs/survey_*.yaml``: the assimilation reward,
#: the information observation, random starts, 64 training scenarios) with their zoo entries.
RECIPES: tuple[str, ...] = ("paper", "survey")
CONFIG_FILE = "reproduce.json"
#: The eval-stream index of the reproduction's first test scenario. The indices below 150 were used to
#: calibrate the twins' presets and to choose between variants; from 5,000 on no choice has seen them.
TEST_START = 5_000

@dataclass(frozen=True)
class Profile:
    """A named size of the reproduction.

    :param rows: table rows (keys of :data:`~sb3_ocean.experiments.tables.PAPER_ROWS`)
    :param seasons: seasons
    :param algos: algorithms (registry names or :data:`~sb3_ocean.experiments.training.VARIANTS`)
    :param planners: planner columns
    :param seeds: training seeds
    :param episodes: training episodes per run (20 steps each; a fleet step counts once per vessel)
    :param n_scenarios: held-out scenarios per (row, season) cell
    :param recipes: training recipes (:data:`RECIPES`)
    """

    rows: tuple[str, ...]
    seasons: tuple[str, ...]
    algos: tuple[str, ...]
    planners: tuple[str, ...]
    seeds: tuple[int, ...]
    episodes: int
    n_scenarios: int
    recipes: tuple[str, ...] = ("paper",)


PROFILES: dict[str, Profile] = {
    # The paper: 4 algorithms x 6 rows x 4 seasons x 3 seeds, 10,000 episodes each (Sec. 4.2), and the
    # ablation for claim (b); 100 held-out scenarios ("groups") per season.
    "paper": Profile(
        tuple(PAPER_ROWS),
        TABLE_SEASONS,
        (*PAPER_ALGORITHMS, "d3rqn_uni"),
        ("random", "lawnmower", "greedy_variance", "genetic"),
        (0, 1, 2),
        PAPER_EPISODES,
        100,
    ),
    # About an hour on 2 cores (docs/results/quick): the single-vessel rows of one season, 3 seeds, 500
    # episodes, the paper's settings and the learning recipe.
    "quick": Profile(
        ("single", "single_obs"),
        ("winter",),
        (*PAPER_ALGORITHMS, "d3rqn_uni"),
        ("random", "lawnmower", "greedy_variance"),
        (0, 1, 2),
        500,
        30,
        RECIPES,
    ),
    # The paper's three claims at about 5 CPU-h (docs/reproduce.md, "The claims profile", sized with
    # research/claims_power.py): 1, 2 and 5 vessels without barriers, one season, both recipes, 3 seeds,
    # 100 scenarios.
    "claims": Profile(
        ("single", "dual", "five"),
        ("winter",),
        (*PAPER_ALGORITHMS, "d3rqn_uni"),
        ("random", "lawnmower", "greedy_variance"),
        (0, 1, 2),
        500,
        100,
        RECIPES,
    ),
    # The test suite's: every stage on the smallest grid that still has each kind of cell.
    "smoke": Profile(("single", "dual"), ("winter",), ("d3qn", "d3rqn"), ("random", "lawnmower"), (0,), 6, 3),
}


def _tuple_of(name: str, values: Any, allowed: Sequence[str] | None) -> tuple[Any, ...]:
    items = tuple(values)
    if not items:
        raise ValueError(f"ReproduceConfig.{name} must not be empty")
    if len(set(items)) != len(items):
        raise ValueError(f"ReproduceConfig.{name} names an entry twice: {list(items)}")
    if allowed is not None:
        for item in items:
            if item not in allowed:
                raise ValueError(f"ReproduceConfig.{name}: unknown entry {item!r}; allowed: {list(allowed)}")
    return items


@dataclass(frozen=True)
class ReproduceConfig:
    """What to reproduce and where; the fields left None come from the profile.

    :param out: the results folder
    :param profile: a key of :data:`PROFILES`
    :param rows: table rows
    :param seasons: seasons
    :param algos: algorithms (``dqn``, ``d3qn``, ``drqn``, ``d3rqn``, ``d3rqn_uni``)
    :param planners: planners evaluated beside the models (empty: none)
    :param seeds: training seeds (>= 0)
    :param episodes: training episodes per run (>= 1)
    :param n_scenarios: held-out scenarios per cell (>= 1)
    :param rewards: training rewards of the ``"paper"`` recipe, ``"paper"`` (eq. 10-12) and/or
        ``"assimilation"``
    :param recipes: training recipes (:data:`RECIPES`), each with its own tables and claims
        (None: the profile's)
    :param twin: the generator's error model, None for the settings' (the default twin, ``paper``)
    :param eval_seed: evaluation seed (>= 0), the same for every cell so that they are paired
    :param test_start: the eval-stream index of the first test scenario (>= 0; the test scenarios end
        before the validation ones, :data:`~sb3_ocean.ocean.generator.VALIDATION_START`)
    :param checkpoint_every: steps between training checkpoints (>= 1)
    :param paths_rows: rows that get a paths figure (Figure 8: every policy's vessels on one scenario),
        None for every row of the grid
    :param paths_season: the season of the paths figures, None for the grid's first
    :param paths_scenario: the held-out scenario they show, in [0, n_scenarios)
    """

    out: str
    profile: str = "quick"
    rows: tuple[str, ...] | None = None
    seasons: tuple[str, ...] | None = None
    algos: tuple[str, ...] | None = None
    planners: tuple[str, ...] | None = None
    seeds: tuple[int, ...] | None = None
    episodes: int | None = None
    n_scenarios: int | None = None
    rewards: tuple[str, ...] = ("paper",)
    recipes: tuple[str, ...] | None = None
    twin: str | None = None
    eval_seed: int = 0
    test_start: int = TEST_START
    checkpoint_every: int = 10_000
    paths_rows: tuple[str, ...] | None = None
    paths_season: str | None = None
    paths_scenario: int = 0
    resolved: Profile = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if self.profile not in PROFILES:
            raise ValueError(f"ReproduceConfig.profile must be one of {list(PROFILES)}, got {self.profile!r}")
        base = PROFILES[self.profile]
        planners = base.planners if self.planners is None else tuple(self.planners)
        if planners:
            _tuple_of("planners", planners, [p for p in PLANNERS if p != "oracle"])
        seeds = _tuple_of("seeds", base.seeds if self.seeds is None else self.seeds, None)
        for s in seeds:
            if isinstance(s, bool) or not isinstance(s, int) or s < 0:
                raise ValueError(f"ReproduceConfig.seeds must be integers >= 0, got {s!r}")
        resolved = Profile(
            rows=_tuple_of("rows", base.rows if self.rows is None else self.rows, list(PAPER_ROWS)),
            seasons=_tuple_of(
                "seasons", base.seasons if self.seasons is None else self.seasons, TABLE_SEASONS
            ),
            algos=_tuple_of(
                "algos", base.algos if self.algos is None else self.algos, [*ALGORITHMS, *training.VARIANTS]
            ),
            planners=planners,
            seeds=seeds,
            episodes=base.episodes if self.episodes is None else self.episodes,
            n_scenarios=base.n_scenarios if self.n_scenarios is None else self.n_scenarios,
            recipes=_tuple_of("recipes", base.recipes if self.recipes is None else self.recipes, RECIPES),
        )
        for name in ("episodes", "n_scenarios", "checkpoint_every"):
            value = getattr(resolved, name) if name != "checkpoint_every" else self.checkpoint_every
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"ReproduceConfig.{name} must be an integer >= 1, got {value!r}")
        start = self.test_start
        if isinstance(start, bool) or not isinstance(start, int) or not 0 <= start < VALIDATION_START:
            raise ValueError(
                f"ReproduceConfig.test_start (--test-start) must be an integer in [0, {VALIDATION_START:,}) "
                f"(the test scenarios' part of the evaluation stream), got {start!r}"
            )
        if resolved.n_scenarios > MAX_EVAL_SCENARIOS - start:
            raise ValueError(
                f"ReproduceConfig.n_scenarios (--n-scenarios) must be in [1, {MAX_EVAL_SCENARIOS - start:,}] "
                f"(the held-out stream's length from test_start {start:,} to the validation scenarios), "
                f"got {resolved.n_scenarios:,}"
            )
        _tuple_of("rewards", self.rewards, REWARDS)
        if self.twin is not None and self.twin not in TWINS:
            raise ValueError(f"ReproduceConfig.twin must be one of {list(TWINS)} or None, got {self.twin!r}")
        if isinstance(self.eval_seed, bool) or not isinstance(self.eval_seed, int) or self.eval_seed < 0:
            raise ValueError(f"ReproduceConfig.eval_seed must be an integer >= 0, got {self.eval_seed!r}")
        if self.paths_rows is not None:
            _tuple_of("paths_rows", self.paths_rows, resolved.rows)
        if self.paths_season is not None and self.paths_season not in resolved.seasons:
            raise ValueError(
                f"ReproduceConfig.paths_season must be one of the grid's seasons {list(resolved.seasons)}, "
                f"got {self.paths_season!r}"
            )
        index, n = self.paths_scenario, resolved.n_scenarios
        if isinstance(index, bool) or not isinstance(index, int) or not 0 <= index < n:
            raise ValueError(f"ReproduceConfig.paths_scenario must be an integer in [0, {n}), got {index!r}")
        if Path(self.out).exists() and not Path(self.out).is_dir():
            raise ValueError(f"ReproduceConfig.out {self.out!r} is a file, not a folder")
        object.__setattr__(self, "resolved", resolved)

    @property
    def paths_rows_resolved(self) -> tuple[str, ...]:
        """The rows with a paths figure."""
        return self.resolved.rows if self.paths_rows is None else tuple(self.paths_rows)

    @property
    def paths_season_resolved(self) -> str:
        """The season of the paths figures."""
        return self.resolved.seasons[0] if self.paths_season is None else self.paths_season

    def fingerprint(self) -> dict[str, Any]:
        """What a results folder was made with, every grid dimension included; a folder is only resumed
        with the same, since its tables, figures and claims are written over the whole grid."""
        p = self.resolved
        return {
            "format": training.RUN_FORMAT,
            "rows": list(p.rows),
            "seasons": list(p.seasons),
            "algos": list(p.algos),
            "planners": list(p.planners),
            "seeds": list(p.seeds),
            "rewards": list(self.rewards),
            # Recorded when the grid has other recipes than the paper's, so older folders still resume.
            **({"recipes": list(p.recipes)} if p.recipes != ("paper",) else {}),
            "episodes": p.episodes,
            "n_scenarios": p.n_scenarios,
            # The twin by name, the default resolved: a folder made under another default is not resumed.
            "twin": DEFAULT_TWIN if self.twin is None else self.twin,
            "eval_seed": self.eval_seed,
            "test_start": self.test_start,
        }


def train_runs(
    config: ReproduceConfig, hyperparameters: Callable[[str, str], Mapping[str, Any]] | None = None
) -> list[training.TrainRun]:
    """The training runs of ``config``, in (recipe, reward, season, row, algo, seed) order.

    :param config: the reproduction
    :param hyperparameters: ``(algo, env_id) -> constructor kwargs`` (the CLI passes the zoo configs'),
        None for the algorithms' defaults
    """
    p = config.resolved
    runs = []
    variants = [
        (recipe, reward)
        for recipe in p.recipes
        for reward in (config.rewards if recipe == "paper" else ("assimilation",))
    ]
    for recipe, reward in variants:
        for season in p.seasons:
            for row in p.rows:
                setting = survey_setting_of_row(row) if recipe == "survey" else setting_of_row(row)
                for algo in p.algos:
                    base = training.VARIANTS[algo][0] if algo in training.VARIANTS else algo
                    kwargs = {} if hyperparameters is None else dict(hyperparameters(base, setting.env_id))
                    if recipe == "paper":
                        kwargs = _at_scale(kwargs, p.episodes)
                    for seed in p.seeds:
                        runs.append(
                            training.TrainRun(
                                row,
                                season,
                                algo,
                                seed,
                                p.episodes,
                                reward,
                                config.twin,
                                tuple(sorted(kwargs.items())),
                                config.checkpoint_every,
                                recipe,
                            )
                        )
    return runs


def _at_scale(kwargs: dict[str, Any], episodes: int) -> dict[str, Any]:
    # Table 1's epsilon decay is a fixed number of episodes (0.005 per episode: 180 episodes), written in
    # the zoo configs as a fraction of the paper's 10,000; keep the episodes when the run is shorter.
    # (The recipe's decay is a tenth of the run, whatever its length.)
    if "exploration_fraction" in kwargs:
        kwargs["exploration_fraction"] = min(1.0, kwargs["exploration_fraction"] * PAPER_EPISODES / episodes)
    return kwargs


def eval_cells(config: ReproduceConfig, runs: Sequence[training.TrainRun]) -> list[GridCell]:
    """The evaluation cells: each trained model and each planner, per (row, season), all paired."""
    p = config.resolved
    cells = []
    for run in runs:
        survey = run.recipe == "survey"
        cells.append(
            GridCell(
                run.row,
                run.season,
                run.base_algo,
                model_path=str(run.model_path(config.out)),
                n_scenarios=p.n_scenarios,
                seed=config.eval_seed,
                scenario_start=config.test_start,
                setting=run.setting.setting if survey else None,
                label=run.algo,
                twin=config.twin,
                reward=None if survey else run.reward,
            )
        )
    for recipe in p.recipes:
        for season in p.seasons:
            for row in p.rows:
                setting = survey_setting_of_row(row).setting if recipe == "survey" else None
                for planner in p.planners:
                    cells.append(
                        GridCell(
                            row,
                            season,
                            planner,
                            n_scenarios=p.n_scenarios,
                            seed=config.eval_seed,
                            scenario_start=config.test_start,
                            setting=setting,
                            twin=config.twin,
                        )
                    )
    return list(dict.fromkeys(cells))


def estimate_cost(config: ReproduceConfig) -> dict[str, float]:
    """CPU hours of the reproduction, from the measured per-step and per-scenario costs.

    :return: ``train_cpu_h``, ``eval_cpu_h``, ``total_cpu_h``
    """
    runs = train_runs(config)
    costs = twin_costs(config.twin)
    train = sum(
        run.total_timesteps
        * (
            train_step_cost(run.algo if run.algo in TRAIN_STEP_COST_S else run.base_algo,
                            run.setting.n_vessels)
            + (
                costs.survey_step_s if run.recipe == "survey"
                else costs.assimilation_reward_step_s if run.reward == "assimilation"
                else 0.0
            )
        )
        for run in runs
    )
    evaluation = 0.0
    for cell in eval_cells(config, runs):
        vessels = setting_of_row(cell.row).n_vessels
        kind = "learned" if cell.model_path else cell.policy
        evaluation += (
            cell.n_scenarios * vessels * costs.eval_scenario_s.get(kind, costs.eval_scenario_s["random"])
        )
    return {
        "train_cpu_h": train / 3600,
        "eval_cpu_h": evaluation / 3600,
        "total_cpu_h": (train + evaluation) / 3600,
    }


def _check_folder(config: ReproduceConfig, force: bool) -> None:
    out = Path(config.out)
    marker = out / CONFIG_FILE
    if marker.is_file():
        try:
            stored = json.loads(marker.read_text(encoding="utf-8"))
        except (ValueError, OSError) as error:
            raise ValueError(
                f"{marker} cannot be read as JSON ({' '.join(str(error).split())}): it is not a results "
                "folder's record; choose another folder"
            ) from None
        if not isinstance(stored, dict):
            raise ValueError(f"{marker} must hold a JSON object, got {type(stored).__name__}")
        wanted = config.fingerprint()
        if stored != wanted and not force:
            differ = sorted(k for k in set(stored) | set(wanted) if stored.get(k) != wanted.get(k))
            made = ", ".join(f"{k}={stored.get(k)!r}" for k in differ)
            asked = ", ".join(f"{k}={wanted.get(k)!r}" for k in differ)
            raise ValueError(
                f"ReproduceConfig.out {config.out!r} holds a reproduction made with {made}, not {asked}: "
                "choose another folder or pass force=True (--force) to mix them"
            )
    elif out.is_dir() and any(out.iterdir()) and not force:
        raise ValueError(
            f"ReproduceConfig.out {config.out!r} is a non-empty folder that is not a reproduction: "
            "choose another folder or pass force=True (--force)"
        )
    # A run's folder is named by its whole specification, checkpoint_every included: another value
    # would train every finished run again from scratch, silently.
    used = set()
    for record in (out / "models").glob("*/*/run.json") if not force else ():
        with contextlib.suppress(ValueError, OSError, KeyError, TypeError):
            used.add(json.loads(record.read_text(encoding="utf-8"))["run"]["checkpoint_every"])
    if used and config.checkpoint_every not in used:
        raise ValueError(
            f"ReproduceConfig.checkpoint_every (--checkpoint-every) is {config.checkpoint_every} but the "
            f"finished training runs in {config.out!r} were made with {sorted(used)}: with another value "
            "they would all be trained again; pass the same value, or force=True (--force) to retrain"
        )
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_json(marker, config.fingerprint())


def reproduce(
    config: ReproduceConfig,
    *,
    hyperparameters: Callable[[str, str], Mapping[str, Any]] | None = None,
    backend: str = "local",
    n_workers: int | None = None,
    ray_address: str | None = None,
    force: bool = False,
    trust_pickles: bool = False,
    say: Callable[[str], None] = print,
) -> list[CellResult]:
    """Train, evaluate and report the reproduction; resumable at both levels.

    :param config: what to reproduce
    :param hyperparameters: ``(algo, env_id) -> constructor kwargs``, None for the defaults
    :param backend: ``"local"`` or ``"ray"``
    :param n_workers: parallel workers, default the machine's cores
    :param ray_address: a running Ray cluster, None to start a local Ray
    :param force: reuse a folder made with other settings
    :param trust_pickles: resume trainings whose checkpoints exist only as pickles by unpickling them
        (:func:`train_run`); the trained models are evaluated weights-only either way
    :param say: progress lines
    :return: the evaluation results, in cell order
    """
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {list(BACKENDS)}, got {backend!r}")
    check_workers(n_workers)
    runs = train_runs(config, hyperparameters)
    _check_folder(config, force)
    todo = [run for run in runs if training.finished_run(run, config.out) is None]
    say(f"training: {len(runs)} runs, {len(runs) - len(todo)} already finished")

    def trained(record: Mapping[str, Any]) -> None:
        r = record["run"]
        say(
            f"  trained {r['row']}_{r['season']} {r['algo']} seed {r['seed']}: "
            f"{record['num_timesteps']} steps, {record['cpu_seconds_last_attempt']:.0f} CPU s"
        )

    run_parallel(
        functools.partial(training.train_run, out=config.out, trust_pickles=trust_pickles),
        todo,
        backend=backend,
        n_workers=n_workers,
        on_result=trained,
        ray_address=ray_address,
    )
    cells = eval_cells(config, runs)
    say(f"evaluating: {len(cells)} cells of {config.resolved.n_scenarios} scenarios")

    def evaluated(result: CellResult) -> None:
        s = result.summary["analysis_rmse"]
        say(
            f"  {result.cell.season} {result.cell.row} {result.cell.column}: analysis RMSE {s.mean:.5f} K "
            f"({result.elapsed_s:.0f} s)"
        )

    results = run_grid(
        cells,
        Path(config.out) / "cells",
        backend=backend,
        n_workers=n_workers,
        on_result=evaluated,
        ray_address=ray_address,
    )
    from sb3_ocean.experiments.report import write_report

    written = write_report(config, runs, results)
    say("wrote " + ", ".join(str(p) for p in written))
    return results


def profile_summary(config: ReproduceConfig) -> str:
    """A one-paragraph description of the grid and its estimated cost."""
    p = config.resolved
    runs = train_runs(config)
    cost = estimate_cost(config)
    steps = sum(r.total_timesteps for r in runs)
    lines = [
        f"profile {config.profile}: rows {','.join(p.rows)}; seasons {','.join(p.seasons)}",
        f"algos {','.join(p.algos)}; planners {','.join(p.planners) or '-'}; "
        f"seeds {','.join(map(str, p.seeds))}; recipes {','.join(p.recipes)}; "
        f"rewards {','.join(config.rewards)}",
        f"{p.episodes} episodes per run; {p.n_scenarios} test scenarios per cell (evaluation stream "
        f"{config.test_start:,}-{config.test_start + p.n_scenarios - 1:,}); {len(runs)} training runs "
        f"({steps:,} env steps); {len(eval_cells(config, runs))} evaluation cells",
        f"estimated cost: {cpu_time(cost['train_cpu_h'])} training + {cpu_time(cost['eval_cpu_h'])} "
        f"evaluation = {cpu_time(cost['total_cpu_h'])}"
        + (f" ({math.ceil(cost['total_cpu_h'] * 60)} CPU-min)" if cost["total_cpu_h"] >= 1 else ""),
    ]
    return "\n".join(lines)


moved_names(
    __name__,
    dict.fromkeys(
        ("EPISODE_STEPS", "RUN_FORMAT", "VARIANTS", "TrainRun", "finished_run", "train_run"),
        "sb3_ocean.experiments.training",
    ),
)
