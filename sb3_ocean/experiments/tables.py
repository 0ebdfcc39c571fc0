"""Paper-style result tables (the paper's Tables 3-6): one per season, settings by policies.

Each table has the paper's rows (``single``, ``single_obs``, ``dual``, ``dual_obs``, ``five``,
``five_obs``: one, two and five vessels, without and with barriers), one column per algorithm or
planner, and the mean analysis RMSE (K) over the evaluated scenarios in each cell, with its standard
error, or (``PaperTable.intervals``, the reproduction's tables) the mean over training seeds and
scenarios with a 95 % interval and the between-seed spread. The background RMSE (the paper's
RMSE_raw) goes in the caption: every cell of a season is evaluated on the same scenarios, so it is one
number per season, and a season whose cells disagree on it is an error (the cells would not be
comparable).
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from sb3_ocean.evaluation import METRICS, MetricSummary
from sb3_ocean.ocean.scenario import SEASONS
from sb3_ocean.registry import ALGORITHMS, PAPER_ALGORITHMS, PAPER_SETTINGS

if TYPE_CHECKING:
    from sb3_ocean.experiments.statistics import SeedScenarioInterval

#: The paper's table rows and the setting (``envs/*.yaml``) each is run on.
PAPER_ROWS: dict[str, str] = {s.row: s.setting for s in PAPER_SETTINGS}
#: The paper's columns, in its order.
PAPER_COLUMNS: tuple[str, ...] = (*PAPER_ALGORITHMS, "random")
#: Column headings; names not listed are shown as given.
COLUMN_LABELS: dict[str, str] = {
    **{name: spec.label for name, spec in ALGORITHMS.items()},
    "random": "Random",
    "lawnmower": "Lawnmower",
    "greedy_eta": "Greedy (eta)",
    "greedy_variance": "Greedy (variance)",
    "genetic": "GA",
    "oracle": "Oracle (truth-aware)",
    "d3rqn_uni": "D3RQN (1-dir. LSTM)",
}
#: The paper's table number of each season.
PAPER_TABLE_NUMBERS: dict[str, int] = {"spring": 3, "summer": 4, "autumn": 5, "winter": 6}
#: Seasons in the paper's table order.
TABLE_SEASONS: tuple[str, ...] = ("spring", "summer", "autumn", "winter")
#: Two cells of one season whose mean background RMSE differs by more than this (K) were not
#: evaluated on the same scenarios.
BACKGROUND_TOLERANCE_K = 1e-9
#: The CSV columns of a policy in a table with intervals (appended to the policy's name).
INTERVAL_CSV_SUFFIXES: tuple[str, ...] = (
    "", "_low", "_high", "_n_seeds", "_seed_sd", "_seed_min", "_seed_max"
)
#: Metrics where a higher mean is the better one (the best entry of a row is bolded by this).
HIGHER_IS_BETTER: frozenset[str] = frozenset(
    {"reduction_percent", "reduction_percent_last", "dfs", "episode_return"}
)


@dataclass(frozen=True)
class TableEntry:
    """One evaluated cell: a setting row, a season, a policy column and its metric summaries.

    :param row: table row, e.g. ``"dual_obs"``
    :param season: one of :data:`~sb3_ocean.ocean.scenario.SEASONS`
    :param column: policy name, e.g. ``"d3rqn"`` or ``"random"``
    :param summary: metric name -> summary; must hold ``background_rmse`` and the table's metric
    """

    row: str
    season: str
    column: str
    summary: Mapping[str, MetricSummary]

    def __post_init__(self) -> None:
        for name in ("row", "column"):
            value = getattr(self, name)
            if not isinstance(value, str) or not value:
                raise ValueError(f"TableEntry.{name} must be a non-empty string, got {value!r}")
        if self.season not in SEASONS:
            raise ValueError(f"TableEntry.season must be one of {list(SEASONS)}, got {self.season!r}")
        if "background_rmse" not in self.summary:
            raise ValueError("TableEntry.summary must hold 'background_rmse' (the caption's RMSE_raw)")


@dataclass(frozen=True)
class PaperTable:
    """One season's table: ``cells[(row, column)]`` is the summary of ``metric`` there.

    :param season: the season
    :param rows: row names, in order
    :param columns: column (policy) names, in order
    :param cells: (row, column) -> summary of ``metric``; a missing pair was not run (shown as a dash)
    :param background_rmse: mean background RMSE of the season's scenarios, K
    :param n_scenarios: scenarios per cell
    :param metric: the tabulated metric, one of :data:`~sb3_ocean.evaluation.METRICS`
    :param intervals: (row, column) -> the mean over training seeds and scenarios with its interval
        (:class:`~sb3_ocean.experiments.statistics.SeedScenarioInterval`, the reproduction's tables),
        None for mean ± standard error over the scenarios; its pairs must be those of ``cells``
    :param source: the scenario file the cells were evaluated on (``n_scenarios`` episodes on its one
        scenario), or None for the generated scenarios: the title then names the file instead of the
        paper's table and the caption counts episodes
    :param scenario_start: the eval-stream index of the first generated scenario, named in the caption;
        None says nothing of it
    """

    season: str
    rows: tuple[str, ...]
    columns: tuple[str, ...]
    cells: Mapping[tuple[str, str], MetricSummary]
    background_rmse: float
    n_scenarios: int
    metric: str = "analysis_rmse"
    intervals: Mapping[tuple[str, str], SeedScenarioInterval] | None = None
    source: str | None = None
    scenario_start: int | None = None

    def __post_init__(self) -> None:
        if self.source is not None and (not isinstance(self.source, str) or not self.source):
            raise ValueError(f"PaperTable.source must be a non-empty string or None, got {self.source!r}")
        if self.season not in SEASONS:
            raise ValueError(f"PaperTable.season must be one of {list(SEASONS)}, got {self.season!r}")
        if self.metric not in METRICS:
            raise ValueError(f"PaperTable.metric must be one of {list(METRICS)}, got {self.metric!r}")
        if not self.rows or not self.columns:
            raise ValueError("PaperTable.rows and PaperTable.columns must not be empty")
        stray = sorted(set(self.cells) - {(r, c) for r in self.rows for c in self.columns})
        if stray:
            raise ValueError(f"PaperTable.cells has (row, column) pairs outside rows x columns: {stray}")
        if self.intervals is not None and set(self.intervals) != set(self.cells):
            raise ValueError("PaperTable.intervals must hold exactly the (row, column) pairs of cells")
        if not math.isfinite(self.background_rmse) or self.background_rmse <= 0:
            raise ValueError(
                f"PaperTable.background_rmse must be a finite RMSE > 0 K, got {self.background_rmse}"
            )

    @property
    def lower_is_better(self) -> bool:
        """Whether a lower mean is better for this metric (RMSE, trace ratio, illegal moves, ...)."""
        return self.metric not in HIGHER_IS_BETTER

    @property
    def title(self) -> str:
        """``Table N. Season`` (the paper's numbering), or ``Scenario file NAME (season)`` with ``source``."""
        if self.source is not None:
            return f"Scenario file {Path(self.source).name} ({self.season})"
        return f"Table {PAPER_TABLE_NUMBERS[self.season]}. {self.season.capitalize()}"

    def caption(self) -> str:
        """The caption: metric, statistic, scenario (or, with ``source``, episode) count and the
        background RMSE (RMSE_raw)."""
        what = "analysis RMSE (K)" if self.metric == "analysis_rmse" else self.metric
        raw = f"RMSE_raw = {self.background_rmse:.5f} K (background)."
        if self.scenario_start is not None and self.source is None:
            first, last = self.scenario_start, self.scenario_start + self.n_scenarios - 1
            raw = f"held-out scenarios {first:,}-{last:,} of the evaluation stream; {raw}"
        unit = "scenario" if self.source is None else "episode"
        count = f"{self.n_scenarios} {unit}{'' if self.n_scenarios == 1 else 's'} per cell"
        if self.intervals is None:
            head = f"{self.title}: {what} of the assimilated surveys"
            if self.n_scenarios == 1:
                return f"{head} on {count} (no standard error); {raw}"
            return f"{head}, mean ± standard error over {count}; {raw}"
        seeds = sorted({i.n_seeds for i in self.intervals.values() if i.n_seeds > 1})
        level = next(iter(self.intervals.values())).level
        over = f"{'/'.join(map(str, seeds))} training seeds x " if seeds else ""
        return (
            f"{self.title}: {what} of the assimilated surveys, mean [{100 * level:g} % interval] over "
            f"{over}{count} (seeds and {unit}s as crossed random effects; "
            f"planners and single seeds: {unit}s only); {raw}"
        )

    def best(self, row: str) -> str | None:
        """The column with the best mean in ``row`` (lowest, or highest for reductions/DFS/return).

        :param row: a row name
        """
        present = [(self.cells[(row, c)].mean, c) for c in self.columns if (row, c) in self.cells]
        if not present:
            return None
        return (min(present) if self.lower_is_better else max(present))[1]

    def to_markdown(self, digits: int = 5, standard_error: bool = True) -> str:
        """The table as Markdown: caption, then rows by columns; the best entry of each row in bold.

        :param digits: decimals of each value
        :param standard_error: append ``± sem`` to each value (with ``intervals``: the interval)
        """
        head = "| Platform | " + " | ".join(COLUMN_LABELS.get(c, c) for c in self.columns) + " |"
        rule = "|---|" + "---:|" * len(self.columns)
        lines = [self.caption(), "", head, rule]
        for r in self.rows:
            best = self.best(r)
            entries = []
            for c in self.columns:
                s = self.cells.get((r, c))
                if s is None:
                    entries.append("–")
                    continue
                if self.intervals is not None:
                    i = self.intervals[(r, c)]
                    finite = math.isfinite(i.high - i.low)
                    bounds = f" [{i.low:.{digits}f}, {i.high:.{digits}f}]" if finite else " [n/a]"
                    text = f"{i.mean:.{digits}f}" + (bounds if standard_error else "")
                else:
                    spread = standard_error and s.n > 1  # no standard error of one value
                    text = f"{s.mean:.{digits}f}" + (f" ± {s.sem:.{digits}f}" if spread else "")
                entries.append(f"**{text}**" if c == best else text)
            lines.append(f"| {r} | " + " | ".join(entries) + " |")
        return "\n".join(lines) + "\n"

    def to_csv(self) -> str:
        """The table as CSV: a ``platform`` column, then ``<column>`` (mean) and ``<column>_sem`` per
        policy; empty where a cell was not run. The caption is not part of the CSV.

        With ``intervals``, each policy has ``<column>`` (mean over seeds and scenarios),
        ``_low`` and ``_high`` (the interval), ``_n_seeds``, and the between-seed spread of the
        per-seed means: ``_seed_sd`` (ddof 1; empty for one seed), ``_seed_min``, ``_seed_max``.
        """
        suffixes = INTERVAL_CSV_SUFFIXES if self.intervals is not None else ("", "_sem")
        buf = io.StringIO()
        writer = csv.writer(buf, lineterminator="\n")
        writer.writerow(["platform", *[f"{c}{suffix}" for c in self.columns for suffix in suffixes]])
        for r in self.rows:
            values: list[str] = [r]
            for c in self.columns:
                s = self.cells.get((r, c))
                if s is None:
                    values += [""] * len(suffixes)
                elif self.intervals is None:
                    values += [repr(s.mean), repr(s.sem)]
                else:
                    i = self.intervals[(r, c)]
                    values += [
                        repr(i.mean),
                        repr(i.low),
                        repr(i.high),
                        str(i.n_seeds),
                        repr(i.seed_sd) if i.n_seeds > 1 else "",
                        repr(i.seed_min),
                        repr(i.seed_max),
                    ]
            writer.writerow(values)
        return buf.getvalue()

    def write(self, folder: str | Path) -> tuple[Path, Path]:
        """Write ``<season>.md`` and ``<season>.csv`` into ``folder`` (created if needed).

        :param folder: output folder
        :return: the Markdown and CSV paths
        """
        out = Path(folder)
        out.mkdir(parents=True, exist_ok=True)
        md, cs = out / f"{self.season}.md", out / f"{self.season}.csv"
        md.write_text(self.to_markdown(), encoding="utf-8")
        cs.write_text(self.to_csv(), encoding="utf-8")
        return md, cs


def build_tables(
    entries: Iterable[TableEntry],
    *,
    metric: str = "analysis_rmse",
    rows: Sequence[str] | None = None,
    columns: Sequence[str] | None = None,
    source: str | None = None,
) -> dict[str, PaperTable]:
    """One :class:`PaperTable` per season present in ``entries``, in the paper's season order.

    :param entries: evaluated cells (each (row, season, column) at most once)
    :param metric: metric to tabulate, one of :data:`~sb3_ocean.evaluation.METRICS`
    :param rows: row order; default the paper's rows present, then any others in first-seen order
    :param columns: column order; default the paper's columns present, then others in first-seen order
    :param source: the scenario file the entries were evaluated on (:attr:`PaperTable.source`), or None
    :raises ValueError: no entries, a duplicate cell, an entry without ``metric``, or a season whose
        cells were evaluated on different scenarios (their background RMSE differs)
    """
    if metric not in METRICS:
        raise ValueError(f"metric must be one of {list(METRICS)}, got {metric!r}")
    items = list(entries)
    if not items:
        raise ValueError("entries is empty: nothing to tabulate")
    seen: dict[tuple[str, str, str], TableEntry] = {}
    for e in items:
        if not isinstance(e, TableEntry):
            raise ValueError(f"entries must be TableEntry objects, got {type(e).__name__}")
        key = (e.row, e.season, e.column)
        if key in seen:
            raise ValueError(
                f"entries has the cell (row={e.row!r}, season={e.season!r}, column={e.column!r}) twice"
            )
        if metric not in e.summary:
            raise ValueError(f"entries: cell {key} has no {metric!r} summary")
        seen[key] = e

    def order(
        found: list[str], paper: Sequence[str], given: Sequence[str] | None, name: str
    ) -> tuple[str, ...]:
        if given is not None:
            missing = sorted(set(found) - set(given))
            if missing:
                raise ValueError(f"{name} leaves out {missing}, which entries hold")
            return tuple(given)
        uniq = list(dict.fromkeys(found))
        return tuple([p for p in paper if p in uniq] + [u for u in uniq if u not in paper])

    row_order = order([e.row for e in items], list(PAPER_ROWS), rows, "rows")
    col_order = order([e.column for e in items], PAPER_COLUMNS, columns, "columns")
    tables: dict[str, PaperTable] = {}
    for season in TABLE_SEASONS:
        season_items = [e for e in items if e.season == season]
        if not season_items:
            continue
        backgrounds = [e.summary["background_rmse"].mean for e in season_items]
        if max(backgrounds) - min(backgrounds) > BACKGROUND_TOLERANCE_K:
            raise ValueError(
                f"entries for {season} disagree on the background RMSE ({min(backgrounds):.6f} to "
                f"{max(backgrounds):.6f} K): its cells were not evaluated on the same scenarios"
            )
        counts = {e.summary[metric].n for e in season_items}
        if len(counts) != 1:
            raise ValueError(f"entries for {season} use different scenario counts {sorted(counts)}")
        tables[season] = PaperTable(
            season=season,
            rows=row_order,
            columns=col_order,
            cells={(e.row, e.column): e.summary[metric] for e in season_items},
            background_rmse=float(sum(backgrounds) / len(backgrounds)),
            n_scenarios=counts.pop(),
            metric=metric,
            source=source,
        )
    return tables


def tables_markdown(tables: Mapping[str, PaperTable]) -> str:
    """All tables as one Markdown document, in the paper's season order.

    :param tables: season -> table, as :func:`build_tables` returns
    """
    return "\n".join(tables[s].to_markdown() for s in TABLE_SEASONS if s in tables)
