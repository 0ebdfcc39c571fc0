"""The paper's experiment grid: (setting, season, policy) cells, evaluated locally or on Ray, resumable.

A :class:`GridCell` names one table entry: a paper row (``single`` ... ``five_obs``, i.e. a setting in
``envs/``), a season, and a policy (a planner name, or an algorithm with a saved model). Each cell is
evaluated with :func:`~sb3_ocean.experiments.evaluation.evaluate_assimilation` on the season's held-out
scenarios, and its result is written at once to ``<out_dir>/<cell.key>.json`` (written to a temporary
file and renamed, so a file is either whole or absent). :func:`run_grid` skips cells whose file is
there, so an interrupted grid resumes where it stopped.

Backends: ``"local"`` (a process pool; one worker runs in-process) and ``"ray"`` (one Ray task per
cell; ``pip install sb3-ocean[ray]``).

Command line (the paper's Tables 3-6 for the given policies)::

    python -m sb3_ocean.experiments.grid --policies random lawnmower \\
        --model d3rqn=runs/d3rqn/{setting}_{season}/best_model.zip --n-scenarios 100 --out results/grid
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import re
import tempfile
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from sb3_ocean.common.validation import check_saved_algorithm
from sb3_ocean.experiments.evaluation import METRICS, MetricSummary, evaluate_assimilation
from sb3_ocean.experiments.tables import PAPER_ROWS, TABLE_SEASONS, PaperTable, TableEntry, build_tables
from sb3_ocean.ocean.scenario import SEASONS
from sb3_ocean.registry import ALGORITHMS, algorithm_class

BACKENDS: tuple[str, ...] = ("local", "ray")
RESULT_FORMAT = "sb3_ocean.experiments.grid/1"  #: recorded in every cell file
RAY_EXTRA_HINT = "pip install sb3-ocean[ray]"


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
    """

    row: str
    season: str
    policy: str
    model_path: str | None = None
    n_scenarios: int = 100
    seed: int = 0
    setting: str | None = None
    deterministic: bool = True

    def __post_init__(self) -> None:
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

    @property
    def setting_name(self) -> str:
        """The setting the cell runs on."""
        return self.setting if self.setting is not None else PAPER_ROWS[self.row]

    @property
    def key(self) -> str:
        """A file-name-safe identifier, unique per cell specification."""
        spec = json.dumps(asdict(self), sort_keys=True)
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
        return TableEntry(row=self.cell.row, season=self.cell.season, column=self.cell.policy,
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


def load_model(algorithm: str, path: str) -> Any:
    """Load a saved model for evaluation (CPU, a one-transition replay buffer: it is never trained).

    :param algorithm: a key of :data:`ALGORITHMS`
    :param path: the ``.zip`` file
    :raises ValueError: for an unknown algorithm, a missing file or a file of another algorithm
    """
    if algorithm not in ALGORITHMS:
        raise ValueError(f"algorithm must be one of {list(ALGORITHMS)}, got {algorithm!r}")
    if not Path(path).is_file():
        raise ValueError(f"model_path {path!r} is not a file")
    cls = algorithm_class(algorithm)
    check_saved_algorithm(cls, path)
    # buffer_size=1: loading re-runs _setup_model, which would otherwise allocate the full buffer.
    return cls.load(path, device="cpu", buffer_size=1)


def evaluate_cell(cell: GridCell, scenario_cache: str | Path | None = None) -> CellResult:
    """Evaluate one cell (in this process).

    :param cell: the cell
    :param scenario_cache: folder of the on-disk scenario cache shared by the cells, or None
    """
    start = time.perf_counter()
    policy: Any = cell.policy
    if cell.model_path is not None:
        import torch

        # Workers share the machine's cores; one intra-op thread each avoids oversubscription.
        torch.set_num_threads(1)
        policy = load_model(cell.policy, cell.model_path)
    result = evaluate_assimilation(
        policy,
        setting=cell.setting_name,
        season=cell.season,
        n_scenarios=cell.n_scenarios,
        seed=cell.seed,
        deterministic=cell.deterministic,
        cache_dir=scenario_cache,
    )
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
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            json.dump(result.to_json(), f, indent=1)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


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


def run_grid(
    cells: Iterable[GridCell],
    out_dir: str | Path,
    *,
    backend: str = "local",
    n_workers: int | None = None,
    resume: bool = True,
    on_result: Callable[[CellResult], None] | None = None,
    scenario_cache: bool = True,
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
    :raises ValueError: an unknown backend, no cells, duplicate cells, or ``n_workers`` < 1
    :raises ImportError: ``backend="ray"`` without Ray installed
    """
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {list(BACKENDS)}, got {backend!r}")
    cells = list(cells)
    if not cells:
        raise ValueError("cells is empty: nothing to run")
    for i, c in enumerate(cells):
        if not isinstance(c, GridCell):
            raise ValueError(f"cells[{i}] must be a GridCell, got {type(c).__name__}")
    if len(set(cells)) != len(cells):
        raise ValueError("cells holds the same cell more than once")
    workers = (os.cpu_count() or 1) if n_workers is None else n_workers
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"n_workers must be an integer >= 1, got {n_workers!r}")
    out = str(out_dir)
    cache = str(Path(out_dir) / "scenarios") if scenario_cache else None
    done: dict[GridCell, CellResult] = {}
    if resume:
        for c in cells:
            stored = read_result(c, out)
            if stored is not None:
                done[c] = stored
    todo = [c for c in cells if c not in done]
    if todo:
        if backend == "ray":
            done.update(_run_ray(todo, out, workers, cache))
        else:
            done.update(_run_local(todo, out, workers, on_result, cache))
    return [done[c] for c in cells]


def _run_local(
    cells: list[GridCell],
    out_dir: str,
    workers: int,
    on_result: Callable[[CellResult], None] | None,
    cache: str | None,
) -> dict[GridCell, CellResult]:
    results: dict[GridCell, CellResult] = {}
    if workers == 1 or len(cells) == 1:
        for c in cells:
            results[c] = _evaluate_and_write(c, out_dir, cache)
            if on_result is not None:
                on_result(results[c])
        return results
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed

    # spawn, not fork: a forked child of a process that has started torch's thread pool can hang.
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=min(workers, len(cells)), mp_context=context) as pool:
        futures = {pool.submit(_evaluate_and_write, c, out_dir, cache): c for c in cells}
        for future in as_completed(futures):
            result = future.result()
            results[futures[future]] = result
            if on_result is not None:
                on_result(result)
    return results


def _run_ray(
    cells: list[GridCell], out_dir: str, workers: int, cache: str | None
) -> dict[GridCell, CellResult]:
    try:
        import ray
    except ImportError as err:
        raise ImportError(f"backend='ray' needs Ray, which is not installed: {RAY_EXTRA_HINT}") from err
    started = False
    if not ray.is_initialized():
        ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)
        started = True
    try:
        task = ray.remote(num_cpus=1)(_evaluate_and_write)
        refs = [task.remote(c, out_dir, cache) for c in cells]
        return dict(zip(cells, ray.get(refs), strict=True))
    finally:
        if started:
            ray.shutdown()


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


def grid_tables(results: Iterable[CellResult], metric: str = "analysis_rmse") -> dict[str, PaperTable]:
    """Paper-style tables from grid results, one per season.

    :param results: cell results (as :func:`run_grid` returns)
    :param metric: the tabulated metric
    """
    return build_tables((r.table_entry() for r in results), metric=metric)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the paper's grid from the command line and write one Markdown and CSV table per season.

    :param argv: arguments (default ``sys.argv[1:]``)
    """
    parser = argparse.ArgumentParser(
        prog="python -m sb3_ocean.experiments.grid", description="The paper's experiment grid and tables."
    )
    parser.add_argument("--policies", nargs="*", default=["random"], help="planner names")
    parser.add_argument("--model", action="append", default=[], metavar="ALGO=TEMPLATE",
                        help="algorithm and model path template with {row}, {setting}, {season}")
    parser.add_argument("--rows", nargs="*", default=list(PAPER_ROWS), help="table rows")
    parser.add_argument("--seasons", nargs="*", default=list(TABLE_SEASONS), help="seasons")
    parser.add_argument("--n-scenarios", type=int, default=100, help="scenarios per cell")
    parser.add_argument("--seed", type=int, default=0, help="evaluation seed")
    parser.add_argument("--out", default="results/grid", help="result folder (cell JSON, tables/)")
    parser.add_argument("--backend", choices=BACKENDS, default="local")
    parser.add_argument("--workers", type=int, default=None, help="parallel workers")
    parser.add_argument("--no-scenario-cache", action="store_true",
                        help="do not keep generated scenarios in <out>/scenarios")
    args = parser.parse_args(argv)
    models = {}
    for item in args.model:
        algorithm, sep, template = item.partition("=")
        if not sep:
            parser.error(f"--model must be ALGO=TEMPLATE, got {item!r}")
        models[algorithm] = template
    cells = experiment_grid(args.policies, models=models, rows=args.rows, seasons=args.seasons,
                            n_scenarios=args.n_scenarios, seed=args.seed)

    def report(r: CellResult) -> None:
        s = r.summary["analysis_rmse"]
        print(f"{r.cell.season:7s} {r.cell.row:11s} {r.cell.policy:16s} analysis RMSE {s.mean:.5f} "
              f"± {s.sem:.5f} K  ({r.elapsed_s:.1f} s)", flush=True)

    results = run_grid(cells, args.out, backend=args.backend, n_workers=args.workers, on_result=report,
                       scenario_cache=not args.no_scenario_cache)
    tables = grid_tables(results)
    for table in tables.values():
        md, _ = table.write(Path(args.out) / "tables")
        print(f"\n{table.to_markdown()}(written to {md})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
