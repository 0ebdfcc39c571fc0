"""The paper's experiment grid: (setting, season, policy) cells, evaluated locally or on Ray, resumable.

A :class:`GridCell` names one table entry: a paper row (``single`` ... ``five_obs``, i.e. a setting in
``envs/``), a season, and a policy (a planner name, or an algorithm with a saved model). Each cell is
evaluated with :func:`~sb3_ocean.evaluation.evaluate_assimilation` on the season's held-out
scenarios, and its result is written at once to ``<out_dir>/<cell.key>.json`` (written to a temporary
file and renamed, so a file is either whole or absent). :func:`run_grid` skips cells whose file is
there, so an interrupted grid resumes where it stopped.

Backends: ``"local"`` (a process pool; one worker runs in-process) and ``"ray"`` (one Ray task per
cell; ``pip install sb3-ocean[ray]``).

Command line: ``sb3-ocean evaluate`` (saved models and planners, ``--workers``, ``--backend``) and
``sb3-ocean reproduce`` (train and evaluate the whole grid) build their cells here and run them with
:func:`run_parallel`.
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
import re
import time
import warnings
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import IO, Any, TypeVar

from sb3_ocean.checks import check_items
from sb3_ocean.common.messages import OneLineWarnings, install_showwarning
from sb3_ocean.common.utils import atomic_write
from sb3_ocean.common.validation import check_saved_algorithm
from sb3_ocean.deprecation import moved_names
from sb3_ocean.envs.settings import load_setting
from sb3_ocean.evaluation import METRICS, AssimilationEvaluator, MetricSummary
from sb3_ocean.experiments.tables import PAPER_ROWS, TABLE_SEASONS, PaperTable, TableEntry, build_tables
from sb3_ocean.ocean.scenario import SEASONS, Scenario
from sb3_ocean.registry import ALGORITHMS, algorithm_class

BACKENDS: tuple[str, ...] = ("local", "ray")
RESULT_FORMAT = "sb3_ocean.experiments.grid/1"  #: recorded in every cell file
RAY_EXTRA_HINT = "pip install sb3-ocean[ray]"
T = TypeVar("T")
R = TypeVar("R")


_LATER_FIELDS = frozenset(
    {"label", "twin", "reward", "information", "scenario_files", "weights_only", "scenario_start"}
)


@dataclass(frozen=True)
class ScenarioFiles:
    """A scenario read from CF netCDF files, for cells evaluated on real data instead of generated scenarios.

    The fields are :func:`~sb3_ocean.ocean.netcdf.read_scenario`'s (see there); the files are read once per
    process (:meth:`read`).

    :param truth: the truth product, or a scenario file holding truth and background
    :param background: the forecast product, or None (a scenario file's own background, the truth
        file's ``background_variable``, or the truth lagged when ``background_start`` is given)
    :param variable: the truth's SST variable, or None to search the known names
    :param background_variable: the background's SST variable, or None
    :param box: ``(lon_min, lon_max, lat_min, lat_max)``, degrees, cell edges, or None (the source's extent)
    :param resolution: target cell size, degrees, or None (the source's)
    :param start: window start, ISO 8601, or None (the truth's first time; a scenario file's own)
    :param background_start: time of the first background frame, ISO 8601, or None (``start``)
    :param season: one of :data:`~sb3_ocean.ocean.scenario.SEASONS`, or None (the file's, else inferred
        from the start month)
    """

    truth: str
    background: str | None = None
    variable: str | None = None
    background_variable: str | None = None
    box: tuple[float, float, float, float] | None = None
    resolution: float | None = None
    start: str | None = None
    background_start: str | None = None
    season: str | None = None

    def __post_init__(self) -> None:
        for name in ("truth", "background", "variable", "background_variable", "start", "background_start"):
            value = getattr(self, name)
            if value is not None and (not isinstance(value, str) or not value):
                raise ValueError(f"ScenarioFiles.{name} must be a non-empty string or None, got {value!r}")
        if self.truth is None:
            raise ValueError("ScenarioFiles.truth must be a file path, got None")
        if self.box is not None:  # JSON gives a list back: one form, so that cells compare equal
            try:
                box = tuple(float(v) for v in self.box)
            except (TypeError, ValueError):
                box = ()
            if len(box) != 4:
                raise ValueError(f"ScenarioFiles.box must be 4 numbers (lon_min, lon_max, lat_min, lat_max), "
                                 f"got {self.box!r}")
            object.__setattr__(self, "box", box)
        if self.resolution is not None:
            object.__setattr__(self, "resolution", float(self.resolution))
        if self.season is not None and self.season not in SEASONS:
            raise ValueError(
                f"ScenarioFiles.season must be one of {list(SEASONS)} or None, got {self.season!r}"
            )

    def read(self) -> Scenario:
        """The scenario (read once per process and kept; the files are not read again).

        :raises ValueError: the reader's one-line error naming the file, variable or option
        """
        return _read_files(self)


@functools.lru_cache(maxsize=8)
def _read_files(files: ScenarioFiles) -> Scenario:
    from sb3_ocean.ocean.netcdf import read_scenario

    options = {k: v for k, v in asdict(files).items() if k not in ("truth", "background") and v is not None}
    background = files.background
    if background is None and files.background_variable is not None:
        background = files.truth  # one file holding both a truth and a background variable
    return read_scenario(files.truth, background, **options)


@dataclass(frozen=True)
class GridCell:
    """One cell of the experiment grid.

    :param row: the table row; a key of :data:`~sb3_ocean.experiments.tables.PAPER_ROWS` unless
        ``setting`` is given
    :param season: one of :data:`~sb3_ocean.ocean.scenario.SEASONS`
    :param policy: a planner name (``"random"``, ``"lawnmower"``, ...) or, with ``model_path``, an
        algorithm name of :data:`ALGORITHMS`
    :param model_path: saved model (``.zip``) for an algorithm; None for planners
    :param n_scenarios: held-out scenarios of the season, > 0 (the paper: 100)
    :param seed: evaluation seed, >= 0
    :param setting: setting name or YAML path; default ``PAPER_ROWS[row]``
    :param deterministic: deterministic actions
    :param label: the table column, default ``policy``; lets two models of one algorithm (training
        seeds, ablations) be cells of one grid
    :param twin: the generator's error model (:data:`~sb3_ocean.ocean.twins.TWINS`), default the
        setting's
    :param reward: the env's reward (``"paper"`` or ``"assimilation"``), default the setting's; it
        changes the logged return, not the observation
    :param information: append each move's variance drop to the observation (``SurveyConfig.information``);
        a model trained with it needs it; default the setting's
    :param scenario_files: evaluate on the scenario these netCDF files hold instead of the season's
        generated ones; ``n_scenarios`` is then the number of episodes on it (episode i reset with
        :func:`~sb3_ocean.evaluation.episode_seed` ``(seed, i)``: its random starts and sensor noise),
        and ``season`` should be the scenario's (the table it goes in)
    :param weights_only: how ``model_path`` is loaded (:func:`load_model`): ``None`` (the default) or
        ``True``, without unpickling anything; ``False``, with SB3's ``load``, which unpickles the zip
        (for a file you trust)
    :param scenario_start: the eval-stream index of the cell's first held-out scenario (None: 0, the
        start of the stream); the cell's scenarios are ``scenario_start .. + n_scenarios - 1``
    """

    row: str
    season: str
    policy: str
    model_path: str | None = None
    n_scenarios: int = 100
    seed: int = 0
    setting: str | None = None
    deterministic: bool = True
    label: str | None = None
    twin: str | None = None
    reward: str | None = None
    information: bool | None = None
    scenario_files: ScenarioFiles | None = None
    weights_only: bool | None = None
    scenario_start: int | None = None

    def __post_init__(self) -> None:
        if isinstance(self.scenario_files, Mapping):  # read back from a cell file
            object.__setattr__(self, "scenario_files", ScenarioFiles(**self.scenario_files))
        if self.scenario_files is not None and not isinstance(self.scenario_files, ScenarioFiles):
            raise ValueError(
                "GridCell.scenario_files must be ScenarioFiles or None, "
                f"got {type(self.scenario_files).__name__}"
            )
        if not isinstance(self.row, str) or not self.row:
            raise ValueError(f"GridCell.row must be a non-empty string, got {self.row!r}")
        if self.setting is None and self.row not in PAPER_ROWS:
            raise ValueError(
                f"GridCell.row must be one of {list(PAPER_ROWS)} (or give GridCell.setting), got {self.row!r}"
            )
        if self.season not in SEASONS:
            raise ValueError(f"GridCell.season must be one of {list(SEASONS)}, got {self.season!r}")
        if not isinstance(self.policy, str) or not self.policy:
            raise ValueError(f"GridCell.policy must be a non-empty string, got {self.policy!r}")
        if self.model_path is not None and self.policy not in ALGORITHMS:
            raise ValueError(
                f"GridCell.policy must be one of {list(ALGORITHMS)} when model_path is given, "
                f"got {self.policy!r}"
            )
        if self.model_path is None and self.policy in ALGORITHMS:
            raise ValueError(f"GridCell.model_path is required for the algorithm {self.policy!r}")
        for name in ("n_scenarios", "seed"):
            value = getattr(self, name)
            low = 1 if name == "n_scenarios" else 0
            if isinstance(value, bool) or not isinstance(value, int) or value < low:
                raise ValueError(f"GridCell.{name} must be an integer >= {low}, got {value!r}")
        start = self.scenario_start
        if start is not None and (isinstance(start, bool) or not isinstance(start, int) or start < 0):
            raise ValueError(f"GridCell.scenario_start must be an integer >= 0 or None, got {start!r}")

    @property
    def column(self) -> str:
        """The table column of the cell."""
        return self.label if self.label is not None else self.policy

    def survey_overrides(self) -> dict[str, Any]:
        """The SurveyConfig fields the cell changes from its setting."""
        overrides: dict[str, Any] = {}
        if self.twin is not None:
            from sb3_ocean.ocean.generator import GeneratorConfig

            overrides["generator"] = GeneratorConfig(twin=self.twin)
        if self.reward is not None:
            overrides["reward"] = self.reward
        if self.information is not None:
            overrides["information"] = self.information
        return overrides

    @property
    def setting_name(self) -> str:
        """The setting the cell runs on."""
        return self.setting if self.setting is not None else PAPER_ROWS[self.row]

    @property
    def key(self) -> str:
        """A file-name-safe identifier, unique per cell specification."""
        # Fields added after the first release enter the digest only when set, so the files of a grid
        # written before them keep their names.
        spec = json.dumps({k: v for k, v in asdict(self).items() if v is not None or k not in _LATER_FIELDS},
                          sort_keys=True)
        digest = hashlib.sha1(spec.encode()).hexdigest()[:10]
        stem = re.sub(r"[^A-Za-z0-9_.-]+", "-", f"{self.row}__{self.season}__{self.policy}")
        return f"{stem}__{digest}"


@dataclass(frozen=True)
class CellResult:
    """The evaluation of one cell.

    :param cell: the cell
    :param summary: metric name -> summary over the cell's scenarios
    :param rows: the per-scenario rows (``ScenarioScore.as_dict()``)
    :param elapsed_s: wall time of the evaluation, seconds
    """

    cell: GridCell
    summary: Mapping[str, MetricSummary]
    rows: tuple[Mapping[str, Any], ...]
    elapsed_s: float

    def table_entry(self) -> TableEntry:
        """This cell as a table entry (row, season, policy column)."""
        return TableEntry(row=self.cell.row, season=self.cell.season, column=self.cell.column,
                          summary=self.summary)

    def to_json(self) -> dict[str, Any]:
        """A JSON-ready dict (the cell file's content)."""
        return {
            "format": RESULT_FORMAT,
            "cell": asdict(self.cell),
            "summary": {k: asdict(v) for k, v in self.summary.items()},
            "rows": [dict(r) for r in self.rows],
            "elapsed_s": self.elapsed_s,
        }

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> CellResult:
        """Read a cell file's content back.

        :param data: what :meth:`to_json` wrote
        :raises ValueError: not a cell result of this format
        """
        if data.get("format") != RESULT_FORMAT:
            raise ValueError(
                f"not a grid cell result: format {data.get('format')!r}, expected {RESULT_FORMAT!r}"
            )
        summary = {k: MetricSummary(**v) for k, v in data["summary"].items()}
        missing = sorted(set(METRICS) - set(summary))
        if missing:
            raise ValueError(f"cell result lacks the metrics {missing}")
        return cls(cell=GridCell(**data["cell"]), summary=summary, rows=tuple(data["rows"]),
                   elapsed_s=float(data["elapsed_s"]))


def load_model(algorithm: str, path: str, weights_only: bool = True) -> Any:
    """Load a saved model for evaluation (CPU, a one-transition replay buffer: it is never trained).

    The one place models are loaded for evaluation (``sb3-ocean evaluate``, ``plan``, the grid and the
    demo).

    :param algorithm: a key of :data:`ALGORITHMS`
    :param path: the ``.zip`` file
    :param weights_only: rebuild the model from the zip's plain JSON and load ``policy.pth`` with
        ``torch.load(weights_only=True)``, unpickling nothing
        (:func:`sb3_ocean.common.weights_only.load_weights_only`); False: SB3's ``load``, which
        unpickles the zip and so runs any code put in it (only for a file you trust)
    :raises ValueError: for an unknown algorithm, a missing file or a file of another algorithm
    """
    if algorithm not in ALGORITHMS:
        raise ValueError(f"algorithm must be one of {list(ALGORITHMS)}, got {algorithm!r}")
    if not Path(path).is_file():
        raise ValueError(f"model_path {path!r} is not a file")
    cls = algorithm_class(algorithm)
    check_saved_algorithm(cls, path)
    if weights_only:
        from sb3_ocean.common.weights_only import load_weights_only

        return load_weights_only(cls, path, device="cpu")
    # buffer_size=1: loading re-runs _setup_model, which would otherwise allocate the full buffer.
    return cls.load(path, device="cpu", buffer_size=1)


def cell_evaluator(cell: GridCell, scenario_cache: str | Path | None = None) -> AssimilationEvaluator:
    """The evaluator a cell is scored with: its setting, overrides, season, scenarios and seed.

    :param cell: the cell
    :param scenario_cache: folder of the on-disk scenario cache shared by the cells, or None
    """
    overrides = cell.survey_overrides()
    # A file cell: its one scenario, n_scenarios episodes on it (the evaluator seeds episode i).
    scenarios = None if cell.scenario_files is None else [cell.scenario_files.read()] * cell.n_scenarios
    return AssimilationEvaluator(
        scenarios,
        setting=None if overrides else cell.setting_name,
        config=load_setting(cell.setting_name, **overrides) if overrides else None,
        season=cell.season,
        n_scenarios=cell.n_scenarios,
        seed=cell.seed,
        cache_dir=scenario_cache,
        scenario_start=0 if cell.scenario_start is None else cell.scenario_start,
    )


def cell_policy(cell: GridCell) -> Any:
    """What a cell's evaluator runs: its saved model (loaded, one torch thread), or its planner's name.

    :param cell: the cell
    """
    if cell.model_path is None:
        return cell.policy
    import torch

    # Workers share the machine's cores; one intra-op thread each avoids oversubscription.
    torch.set_num_threads(1)
    return load_model(cell.policy, cell.model_path, weights_only=cell.weights_only is not False)


def evaluate_cell(cell: GridCell, scenario_cache: str | Path | None = None) -> CellResult:
    """Evaluate one cell (in this process).

    :param cell: the cell
    :param scenario_cache: folder of the on-disk scenario cache shared by the cells, or None
    """
    start = time.perf_counter()
    policy = cell_policy(cell)
    result = cell_evaluator(cell, scenario_cache).evaluate(policy, deterministic=cell.deterministic)
    return CellResult(cell=cell, summary=dict(result.summary), rows=tuple(result.to_records()),
                      elapsed_s=time.perf_counter() - start)


def cell_path(cell: GridCell, out_dir: str | Path) -> Path:
    """Where a cell's result is written: ``<out_dir>/<cell.key>.json``.

    :param cell: the cell
    :param out_dir: the grid's result folder
    """
    return Path(out_dir) / f"{cell.key}.json"


def write_result(result: CellResult, out_dir: str | Path) -> Path:
    """Write a cell result atomically (temporary file in the same folder, then ``os.replace``).

    :param result: the result
    :param out_dir: the grid's result folder (created if needed)
    :return: the file written
    """
    path = cell_path(result.cell, out_dir)
    payload = json.dumps(result.to_json(), indent=1).encode("utf-8")

    def write(f: IO[bytes]) -> None:
        f.write(payload)

    return atomic_write(path, write)


def read_result(cell: GridCell, out_dir: str | Path) -> CellResult | None:
    """The stored result of ``cell``, or None if there is none (or it belongs to another cell).

    :param cell: the cell
    :param out_dir: the grid's result folder
    """
    path = cell_path(cell, out_dir)
    if not path.is_file():
        return None
    try:
        result = CellResult.from_json(json.loads(path.read_text(encoding="utf-8")))
    except (ValueError, KeyError, TypeError):
        return None  # unreadable: evaluate again and overwrite
    return result if result.cell == cell else None


def _evaluate_and_write(cell: GridCell, out_dir: str, scenario_cache: str | None) -> CellResult:
    result = evaluate_cell(cell, scenario_cache)
    write_result(result, out_dir)
    return result


def check_workers(n_workers: int | None) -> int:
    """The number of parallel workers: ``n_workers``, or the machine's cores when None."""
    workers = (os.cpu_count() or 1) if n_workers is None else n_workers
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"n_workers must be an integer >= 1, got {n_workers!r}")
    return workers


def run_parallel(
    function: Callable[[T], R],
    items: Sequence[T],
    *,
    backend: str = "local",
    n_workers: int | None = None,
    on_result: Callable[[R], None] | None = None,
    ray_address: str | None = None,
) -> list[R]:
    """``[function(item) for item in items]`` on a process pool or on Ray, results in item order.

    The one place that runs grid work in parallel (evaluation cells, training runs). ``function``
    and the items must pickle (a module-level function, or a ``functools.partial`` of one).

    :param function: the work of one item
    :param items: the items
    :param backend: ``"local"`` (a process pool; one worker runs in this process) or ``"ray"`` (one
        Ray task per item, one CPU each)
    :param n_workers: local: processes; ray: CPUs of a Ray started here (ignored with an address);
        default the machine's cores
    :param on_result: called with each result in completion order (local backend; Ray: in item order
        once all are done)
    :param ray_address: address of a running Ray cluster (``ray.init(address=...)``), None to start
        a local Ray
    """
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {list(BACKENDS)}, got {backend!r}")
    workers = check_workers(n_workers)
    if not items:
        return []
    if backend == "ray":
        results = _run_ray(function, items, workers, ray_address)
        if on_result is not None:
            for r in results:
                on_result(r)
        return results
    if workers == 1 or len(items) == 1:
        out = []
        for item in items:
            out.append(function(item))
            if on_result is not None:
                on_result(out[-1])
        return out
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed

    # spawn, not fork: a forked child of a process that has started torch's thread pool can hang.
    context = multiprocessing.get_context("spawn")
    done: dict[int, R] = {}
    # The command line's one-line warnings (sb3_ocean.common.messages) hold in the workers too.
    show = warnings.showwarning
    setup: dict[str, Any] = (
        {"initializer": install_showwarning, "initargs": (show,)} if isinstance(show, OneLineWarnings) else {}
    )
    with ProcessPoolExecutor(max_workers=min(workers, len(items)), mp_context=context, **setup) as pool:
        futures = {pool.submit(function, item): i for i, item in enumerate(items)}
        for future in as_completed(futures):
            done[futures[future]] = future.result()
            if on_result is not None:
                on_result(done[futures[future]])
    return [done[i] for i in range(len(items))]


def _call(function: Callable[[T], R], item: T) -> R:
    return function(item)


def _run_ray(function: Callable[[T], R], items: Sequence[T], workers: int, address: str | None) -> list[R]:
    try:
        import ray
    except ImportError as err:
        raise ImportError(f"backend='ray' needs Ray, which is not installed: {RAY_EXTRA_HINT}") from err
    started = False
    if not ray.is_initialized():
        if address is not None:
            ray.init(address=address, log_to_driver=False)
        else:
            ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)
        started = True
    try:
        # ray.remote takes functions and classes only, not a functools.partial: one task function
        # that calls ``function`` (Ray ships it to the workers as an argument).
        task: Any = ray.remote(num_cpus=1)(_call)
        return list(ray.get([task.remote(function, item) for item in items]))
    finally:
        if started:
            ray.shutdown()


def run_grid(
    cells: Iterable[GridCell],
    out_dir: str | Path,
    *,
    backend: str = "local",
    n_workers: int | None = None,
    resume: bool = True,
    on_result: Callable[[CellResult], None] | None = None,
    scenario_cache: bool = True,
    ray_address: str | None = None,
) -> list[CellResult]:
    """Evaluate every cell, writing each result as soon as it is done; returns results in cell order.

    :param cells: the cells (each at most once)
    :param out_dir: result folder; a cell's file is ``<out_dir>/<cell.key>.json``
    :param backend: ``"local"`` (process pool) or ``"ray"``
    :param n_workers: parallel workers (local: processes, 1 = in this process; ray: CPUs for a Ray
        started here); default ``os.cpu_count()``
    :param resume: keep cells whose result file exists (False evaluates everything again)
    :param on_result: called with each newly evaluated result, in completion order (local backend)
    :param scenario_cache: keep the generated scenarios in ``<out_dir>/scenarios`` (about 1.1 MB
        each), so that the 30 cells of a season, every worker and a resumed run generate them once
    :param ray_address: a running Ray cluster's address, None to start a local Ray
    :raises ValueError: an unknown backend, no cells, duplicate cells, or ``n_workers`` < 1
    :raises ImportError: ``backend="ray"`` without Ray installed
    """
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {list(BACKENDS)}, got {backend!r}")
    cells = check_items("cells", cells, GridCell, "cells is empty: nothing to run")
    if len(set(cells)) != len(cells):
        raise ValueError("cells holds the same cell more than once")
    check_workers(n_workers)
    out = str(out_dir)
    cache = str(Path(out_dir) / "scenarios") if scenario_cache else None
    done: dict[GridCell, CellResult] = {}
    if resume:
        for c in cells:
            stored = read_result(c, out)
            if stored is not None:
                done[c] = stored
    todo = [c for c in cells if c not in done]
    work = functools.partial(_evaluate_and_write, out_dir=out, scenario_cache=cache)
    results = run_parallel(work, todo, backend=backend, n_workers=n_workers, on_result=on_result,
                           ray_address=ray_address)
    done.update(zip(todo, results, strict=True))
    return [done[c] for c in cells]


def experiment_grid(
    policies: Sequence[str],
    *,
    models: Mapping[str, str] | None = None,
    rows: Sequence[str] | None = None,
    seasons: Sequence[str] = TABLE_SEASONS,
    n_scenarios: int = 100,
    seed: int = 0,
) -> list[GridCell]:
    """The cells of the paper's Tables 3-6: every row x season x policy.

    :param policies: planner names (e.g. ``["random", "lawnmower"]``)
    :param models: algorithm name -> model path template with ``{row}``, ``{setting}`` and ``{season}``
        fields, e.g. ``{"d3rqn": "runs/d3rqn/{setting}_{season}/best_model.zip"}``
    :param rows: table rows, default the paper's six
    :param seasons: seasons, default all four
    :param n_scenarios: held-out scenarios per cell (the paper: 100)
    :param seed: evaluation seed (the same for every cell, so cells of a season see the same noise)
    """
    rows = list(PAPER_ROWS) if rows is None else list(rows)
    policies = list(policies)
    models = dict(models or {})
    if not policies and not models:
        raise ValueError("policies and models are both empty: the grid would have no column")
    cells = []
    for season in seasons:
        for row in rows:
            for algorithm, template in models.items():
                if algorithm not in ALGORITHMS:
                    raise ValueError(f"models: unknown algorithm {algorithm!r}; allowed: {list(ALGORITHMS)}")
                path = template.format(row=row, setting=PAPER_ROWS.get(row, row), season=season)
                cells.append(GridCell(row, season, algorithm, model_path=path, n_scenarios=n_scenarios,
                                      seed=seed))
            for policy in policies:
                cells.append(GridCell(row, season, policy, n_scenarios=n_scenarios, seed=seed))
    return cells


def grid_tables(
    results: Iterable[CellResult], metric: str = "analysis_rmse", source: str | None = None
) -> dict[str, PaperTable]:
    """Paper-style tables from grid results, one per season.

    :param results: cell results (as :func:`run_grid` returns)
    :param metric: the tabulated metric
    :param source: the scenario file the cells were evaluated on (the tables name it and count
        episodes), or None for generated scenarios
    """
    return build_tables((r.table_entry() for r in results), metric=metric, source=source)


# Old import paths of names that live elsewhere now: reading one from here warns with its new path.
moved_names(
    __name__,
    {
        "ALGORITHMS": "sb3_ocean.registry",
    },
)
