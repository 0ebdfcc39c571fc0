"""The reproduction's report: tables per season, one tidy file, figures and the verdict on each claim.

A learned column of a (row, season) has one model per training seed, and every model (and every
planner) is evaluated on the same held-out scenarios with the same sensor noise: its values form a
(seeds, scenarios) table with the two crossed. Table entries and claims both use
:func:`~sb3_ocean.experiments.statistics.seed_scenario_interval` on such tables: the mean over seeds
and scenarios with a 95 % interval of a two-way random-effects model (seed and scenario effects), a
scenario-only Student-t interval for a planner (one "seed"). A claim's table is the per-(seed,
scenario) difference of two columns, averaged over the rows of a season that it pools and laid side
by side over the seasons (scenarios of one season are shared by its rows; of two seasons, not).
"""

from __future__ import annotations

import csv
import functools
import io
import json
import math
from collections import defaultdict
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import IO, Any

import numpy as np

from sb3_ocean.common.utils import atomic_write
from sb3_ocean.evaluation import METRICS, MetricSummary
from sb3_ocean.experiments.grid import CellResult
from sb3_ocean.experiments.statistics import SeedScenarioInterval, seed_scenario_interval
from sb3_ocean.experiments.tables import COLUMN_LABELS, TableEntry, build_tables
from sb3_ocean.registry import SURVEY_SETTINGS, setting_of_row

#: The report's name of the learning recipe's cells (beside the paper recipe's rewards).
RECIPE_VARIANT = "survey"
_RECIPE_SETTINGS = frozenset(s.setting for s in SURVEY_SETTINGS)


def cell_variant(cell: Any) -> str | None:
    """What a cell's tables and claims are grouped by: :data:`RECIPE_VARIANT` for a cell on the
    learning recipe's setting, else its training reward (None for a planner on the paper's setting,
    which belongs to every reward of the paper recipe)."""
    if cell.setting is not None and cell.setting in _RECIPE_SETTINGS:
        return RECIPE_VARIANT
    return cell.reward


def variant_title(variant: str) -> str:
    """A heading for a variant: the recipe, or the paper recipe with a reward."""
    if variant == RECIPE_VARIANT:
        return "The learning recipe (`sb3_ocean/USVSurvey*` settings and their zoo entries)"
    return f"The paper's settings and Table 1, reward `{variant}`"


#: Two-sided level of the intervals.
LEVEL = 0.95
#: The power at which a comparison that is not resolved states the difference it could have resolved.
POWER = 0.8


def _write_text(path: Path, text: str) -> Path:
    payload = text.encode("utf-8")

    def write(f: IO[bytes]) -> None:
        f.write(payload)

    return atomic_write(path, write)


def _save_figure(fig: Any, path: Path) -> Path:
    import matplotlib.pyplot as plt

    buf = io.BytesIO()
    fig.savefig(buf, dpi=110)
    plt.close(fig)
    data = buf.getvalue()

    def write(f: IO[bytes]) -> None:
        f.write(data)

    return atomic_write(path, write)


@dataclass(frozen=True)
class ColumnValues:
    """One (variant, row, season, column): a metric per (training seed, scenario).

    :param per_seed: metric name -> values, shape (n_seeds, n_scenarios), seeds in grid order,
        scenarios in scenario order (one line for a planner)
    :param scenarios: the scenario indices
    """

    per_seed: Mapping[str, np.ndarray]
    scenarios: tuple[int, ...]

    @property
    def n_seeds(self) -> int:
        """Training seeds (1 for a planner)."""
        return int(next(iter(self.per_seed.values())).shape[0])

    @property
    def values(self) -> dict[str, np.ndarray]:
        """Metric name -> per-scenario values averaged over the seeds, shape (n_scenarios,)."""
        return {m: v.mean(axis=0) for m, v in self.per_seed.items()}

    def interval(self, metric: str = "analysis_rmse") -> SeedScenarioInterval:
        """The mean of ``metric`` over seeds and scenarios and its 95 % interval."""
        return seed_scenario_interval(self.per_seed[metric], LEVEL)


def combine_seeds(results: Sequence[CellResult]) -> dict[tuple[str, str, str, str], ColumnValues]:
    """(variant, row, season, column) -> the cells' values per (seed, scenario); the variant is
    :func:`cell_variant`'s (a reward of the paper recipe, or :data:`RECIPE_VARIANT`).

    A planner cell on the paper's setting (no reward) belongs to every reward of the paper recipe.
    """
    groups: dict[tuple[str | None, str, str, str], list[CellResult]] = defaultdict(list)
    for r in results:
        groups[(cell_variant(r.cell), r.cell.row, r.cell.season, r.cell.column)].append(r)
    rewards = sorted({key[0] for key in groups if key[0] not in (None, RECIPE_VARIANT)})
    if not rewards and any(key[0] is None for key in groups):
        rewards = ["paper"]
    combined: dict[tuple[str, str, str, str], ColumnValues] = {}
    for (reward, row, season, column), cells in groups.items():
        scenarios = tuple(int(s["scenario_index"]) for s in cells[0].rows)
        for c in cells[1:]:
            if tuple(int(s["scenario_index"]) for s in c.rows) != scenarios:
                raise ValueError(f"cells of {row}/{season}/{column} were evaluated on different scenarios")
        per_seed = {m: np.array([[float(s[m]) for s in c.rows] for c in cells]) for m in METRICS}
        for target in [reward] if reward is not None else rewards:
            combined[(target, row, season, column)] = ColumnValues(per_seed, scenarios)
    return combined


def tables_by_reward(combined: Mapping[tuple[str, str, str, str], ColumnValues]) -> dict[str, dict[str, Any]]:
    """reward -> season -> :class:`~sb3_ocean.experiments.tables.PaperTable` (analysis RMSE), each
    entry the mean over seeds and scenarios with its 95 % interval."""
    by_reward: dict[str, list[TableEntry]] = defaultdict(list)
    intervals: dict[str, dict[tuple[str, str, str], SeedScenarioInterval]] = defaultdict(dict)
    for (reward, row, season, column), cv in combined.items():
        summary = {m: MetricSummary.of(v) for m, v in cv.values.items()}
        by_reward[reward].append(TableEntry(row=row, season=season, column=column, summary=summary))
        intervals[reward][(row, season, column)] = cv.interval()
    out: dict[str, dict[str, Any]] = {}
    for reward, entries in by_reward.items():
        tables = build_tables(entries)
        out[reward] = {
            season: replace(
                table,
                intervals={(r, c): i for (r, s, c), i in intervals[reward].items() if s == season},
            )
            for season, table in tables.items()
        }
    return out


def tidy_rows(results: Sequence[CellResult]) -> list[dict[str, Any]]:
    """One row per (cell, scenario): the cell's fields, then the scenario's scores."""
    rows = []
    for r in results:
        cell = {f"cell_{k}": v for k, v in asdict(r.cell).items()}
        cell["column"] = r.cell.column
        for s in r.rows:
            rows.append({**cell, **s})
    return rows


def write_tidy(results: Sequence[CellResult], out: Path) -> Path:
    """Every cell and scenario in one file: Parquet where pyarrow is installed, CSV otherwise."""
    rows = tidy_rows(results)
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        buf = io.StringIO()
        writer = csv.DictWriter(buf, fieldnames=list(rows[0]), lineterminator="\n")
        writer.writeheader()
        writer.writerows(rows)
        return _write_text(out / "cells.csv", buf.getvalue())
    table = pa.Table.from_pylist(rows)
    return atomic_write(out / "cells.parquet", lambda f: pq.write_table(table, f))


@dataclass(frozen=True)
class Comparison:
    """A paired difference ``a - b`` of analysis RMSE over every (row, season, seed, scenario) both have.

    :param a: the column expected lower
    :param b: the column expected higher
    :param mean: mean difference, K
    :param low: lower end of the 95 % interval, K
    :param high: upper end, K
    :param n_seeds: training seeds of the difference (1 between planners)
    :param n_scenarios: paired scenarios (summed over the seasons pooled)
    :param se: standard error of ``mean``, K (nan when unknown)
    :param df: degrees of freedom of the interval's Student-t quantile (inf: the normal one)
    :param table: the pooled differences, K, shape (seeds, scenarios), or None
    """

    a: str
    b: str
    mean: float
    low: float
    high: float
    n_seeds: int
    n_scenarios: int
    se: float = float("nan")
    df: float = float("inf")
    table: np.ndarray | None = field(default=None, compare=False, repr=False)

    @property
    def detectable(self) -> float:
        """The smallest true difference, K, that this comparison resolves with probability
        :data:`POWER` at its level: ``(t_{1 - alpha/2} + t_{power}) se`` on the interval's degrees of
        freedom (nan when the standard error is unknown)."""
        if not math.isfinite(self.se) or self.se <= 0:
            return float("nan")
        from scipy import stats

        df = self.df if math.isfinite(self.df) and self.df > 0 else np.inf
        return float((stats.t.ppf(0.5 + LEVEL / 2, df) + stats.t.ppf(POWER, df)) * self.se)

    @property
    def verdict(self) -> str:
        """``holds`` (a is lower, resolved), ``reversed`` (a is higher, resolved) or ``not resolved``."""
        if self.high < 0:
            return "holds"
        if self.low > 0:
            return "reversed"
        return "not resolved"

    def line(self) -> str:
        """The comparison as a Markdown list line."""
        la, lb = COLUMN_LABELS.get(self.a, self.a), COLUMN_LABELS.get(self.b, self.b)
        seeds = f"{self.n_seeds} seed{'s' if self.n_seeds != 1 else ''} x "
        return (
            f"- {la} < {lb}: difference {self.mean * 1000:+.2f} mK, 95 % interval "
            f"[{self.low * 1000:+.2f}, {self.high * 1000:+.2f}] mK over {seeds}{self.n_scenarios} "
            f"paired scenarios: **{self.verdict}**"
            + (
                f" (the smallest difference it resolves {100 * POWER:.0f} % of the time: "
                f"{self.detectable * 1000:.1f} mK)"
                if self.verdict == "not resolved" and math.isfinite(self.detectable)
                else ""
            )
        )


def _difference(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    # (seeds, scenarios) tables of two columns: seeds of two learned columns are independent models,
    # so pairing them by position is as good as any pairing; a planner (one line) is subtracted from
    # every seed.
    if a.shape[0] != b.shape[0] and 1 not in (a.shape[0], b.shape[0]):
        raise ValueError(f"cannot pair {a.shape[0]} seeds with {b.shape[0]}: give both columns the same")
    if a.shape[1] != b.shape[1]:
        raise ValueError(f"cannot pair {a.shape[1]} scenarios with {b.shape[1]}")
    return a - b


def _pooled(a: str, b: str, by_season: Mapping[str, list[np.ndarray]]) -> Comparison | None:
    """The comparison of the difference tables, averaged over the rows of each season (they share its
    scenarios) and laid side by side over the seasons (independent scenarios)."""
    if not by_season:
        return None
    tables = []
    for season, diffs in by_season.items():
        seeds = max(d.shape[0] for d in diffs)
        try:
            tables.append(np.mean([np.broadcast_to(d, (seeds, d.shape[1])) for d in diffs], axis=0))
        except ValueError as err:
            raise ValueError(f"{a} vs {b}, {season}: the rows have different seeds or scenarios") from err
    if len({t.shape[0] for t in tables}) != 1:
        raise ValueError(f"{a} vs {b}: the seasons have different numbers of seeds")
    table = np.concatenate(tables, axis=1)
    i = seed_scenario_interval(table, LEVEL)
    return Comparison(a, b, i.mean, i.low, i.high, i.n_seeds, i.n_scenarios, i.se, i.df, table)


def paired(
    combined: Mapping[tuple[str, str, str, str], ColumnValues],
    reward: str,
    a: str,
    b: str,
    rows: Sequence[str] | None = None,
) -> Comparison | None:
    """The pooled paired comparison of columns ``a`` and ``b`` (``"background"`` is the forecast)."""
    by_season: dict[str, list[np.ndarray]] = defaultdict(list)
    for (rew, row, season, column), cv in combined.items():
        if rew != reward or column != a or (rows is not None and row not in rows):
            continue
        mine = cv.per_seed["analysis_rmse"]
        if b == "background":
            by_season[season].append(_difference(mine, cv.per_seed["background_rmse"]))
            continue
        other = combined.get((reward, row, season, b))
        if other is not None:
            by_season[season].append(_difference(mine, other.per_seed["analysis_rmse"]))
    return _pooled(a, b, by_season)


def platforms_comparison(
    combined: Mapping[tuple[str, str, str, str], ColumnValues], reward: str, column: str
) -> Comparison | None:
    """Five vessels against two, paired by (barrier, season, seed, scenario), for one column."""
    by_season: dict[str, list[np.ndarray]] = defaultdict(list)
    for five, dual in (("five", "dual"), ("five_obs", "dual_obs")):
        for (rew, row, season, col), cv in combined.items():
            if rew == reward and row == five and col == column:
                other = combined.get((reward, dual, season, column))
                if other is not None:
                    by_season[season].append(
                        _difference(cv.per_seed["analysis_rmse"], other.per_seed["analysis_rmse"])
                    )
    return _pooled(f"{column} (5 USVs)", f"{column} (2 USVs)", by_season)


def claims_markdown(
    combined: Mapping[tuple[str, str, str, str], ColumnValues], test_start: int | None = None
) -> str:
    """``claims.md``: each of the paper's claims, judged from the numbers, per variant; a comparison the
    reproduction has no numbers for is a ``not run`` line saying what it needs.

    :param combined: :func:`combine_seeds` of the results
    :param test_start: the eval-stream index of the first test scenario, named in the header (None:
        not named)
    """
    rewards = sorted({key[0] for key in combined})
    columns = {key[3] for key in combined}
    lines = [
        "# The paper's claims, judged from this reproduction",
        "",
        "Each line is a paired difference of analysis RMSE per (training seed, scenario), pooled over",
        "the rows and seasons both columns have (rows of a season averaged per scenario, seasons side",
        "by side), with the 95 % interval of the tables: two-way random effects over seeds and",
        "scenarios, the seed and scenario mean squares with the Behrens-Fisher quantile (the seed term",
        "keeps its S - 1 degrees of freedom); scenarios only where neither column has several seeds.",
        "**holds**: the interval lies below zero; **reversed**: above; **not resolved**: it contains",
        "zero (more scenarios or seeds needed); a line that is not resolved gives the smallest true",
        "difference the run resolves 80 % of the time, (t_0.975 + t_0.8) x its standard error.",
        *(
            [f"Test scenarios: the evaluation stream's, from index {test_start:,} on (docs/reproduce.md "
             "says which indices any choice has seen)."]
            if test_start is not None else []
        ),
        "",
    ]
    for reward in rewards:
        lines += [
            f"## {variant_title(reward)}",
            "",
            "(a) D3RQN < DRQN < D3QN (< DQN), and DQN < random < background:",
            "",
        ]
        for a, b in (
            ("d3rqn", "drqn"),
            ("drqn", "d3qn"),
            ("d3qn", "dqn"),
            ("dqn", "random"),
            ("random", "background"),
        ):
            present = a in columns and (b in columns or b == "background")
            c = paired(combined, reward, a, b) if present else None
            if c is not None:
                lines.append(c.line())
                continue
            la, lb = COLUMN_LABELS.get(a, a), COLUMN_LABELS.get(b, b)
            missing = [f"`{x}`" for x in (a, b) if x != "background" and x not in columns]
            why = (
                f"needs the {' and '.join(missing)} column{'s' if len(missing) > 1 else ''}"
                if missing
                else "the two columns share no row and season"
            )
            lines.append(f"- {la} < {lb}: not run ({why})")
        lines += [
            "",
            "(b) the bidirectional layer helps (D3RQN against the same network one-directional):",
            "",
        ]
        uni = "d3rqn_uni" if "d3rqn_uni" in columns else None
        c = paired(combined, reward, "d3rqn", uni) if uni and "d3rqn" in columns else None
        lines.append(c.line() if c is not None else "- not run (needs the `d3rqn` and `d3rqn_uni` columns)")
        lines += [
            "",
            "(c) more than 2 platforms do not help (holds when 5 USVs are not resolved better):",
            "",
        ]
        any_c = False
        for column in sorted(columns):
            c = platforms_comparison(combined, reward, column)
            if c is None:
                continue
            any_c = True
            verdict = "contradicted (5 USVs better)" if c.high < 0 else "holds (5 USVs not better)"
            lines.append(c.line().rsplit("**", 2)[0] + f"**{verdict}**")
        if not any_c:
            lines.append("- not run (needs the `dual` and `five` rows)")
        lines.append("")
    return "\n".join(lines)


def _model_label(result: CellResult) -> str:
    # A learned cell's column and the run folder its model was saved in (one per training seed).
    assert result.cell.model_path is not None
    return f"{result.cell.column} ({Path(result.cell.model_path).parent.name})"


def collapse_markdown(results: Sequence[CellResult]) -> str:
    """``collapse.md``: per learned model and planner, the marks of a policy that ignores its input.

    Per (variant, row, season): refused moves per episode, the number of distinct move sequences over
    the scenarios, the share of episodes with one action throughout, and the mean return on the
    env's reward; then every group of learned models whose per-scenario analysis RMSE values are all
    identical (they took the same paths, so comparing them measures nothing).

    :param results: the reproduction's evaluation results
    """
    groups: dict[tuple[str, str, str], list[CellResult]] = defaultdict(list)
    # Planners by the settings they ran on: the recipe's, or the paper's (shared by its rewards).
    planners: dict[tuple[bool, str, str], list[CellResult]] = defaultdict(list)
    for r in results:
        if r.cell.model_path is None:
            planners[(cell_variant(r.cell) == RECIPE_VARIANT, r.cell.row, r.cell.season)].append(r)
        else:
            groups[(cell_variant(r.cell) or "paper", r.cell.row, r.cell.season)].append(r)
    lines = [
        "# Collapse checks",
        "",
        "A policy that reads the field takes different moves on different scenarios. Per model: refused",
        "moves per episode, distinct move sequences over the test scenarios (from a fixed start, one",
        "sequence is one path), the share of episodes with one action throughout, and the mean return",
        "on the env's reward beside the planners'. **Identical** lists learned models whose analysis",
        "RMSE is equal on every scenario.",
        "",
    ]
    if not groups:
        return "\n".join([*lines, "No learned models in this reproduction.", ""])
    flagged_any = False
    for (reward, row, season), cells in sorted(groups.items()):
        lines += [
            f"## {variant_title(reward)}: {row}, {season}",
            "",
            "| policy | refused moves / episode | distinct paths | one action throughout | return |",
            "|---|---:|---:|---:|---:|",
        ]
        for r in [*cells, *planners.get((reward == RECIPE_VARIANT, row, season), [])]:
            n = len(r.rows)
            refused = np.mean([float(s["illegal_moves"]) for s in r.rows])
            moves = [str(s.get("actions", "")) for s in r.rows]
            if all(moves):
                distinct = f"{len(set(moves))} / {n}"
                one = f"{sum(len(set(m) - {'/'}) == 1 for m in moves)} / {n}"
            else:  # a cell file written before the moves were recorded
                distinct = one = "not recorded"
            ret = np.mean([float(s["episode_return"]) for s in r.rows])
            label = _model_label(r) if r.cell.model_path is not None else r.cell.column
            lines.append(f"| {label} | {refused:.2f} | {distinct} | {one} | {ret:.1f} |")
        same: dict[tuple[float, ...], list[str]] = defaultdict(list)
        for r in cells:
            same[tuple(float(s["analysis_rmse"]) for s in r.rows)].append(_model_label(r))
        identical = [names for names in same.values() if len(names) > 1]
        lines.append("")
        for names in identical:
            flagged_any = True
            lines.append("- **Identical:** " + ", ".join(names))
        if not identical:
            lines.append("- No two learned models have identical per-scenario scores.")
        lines.append("")
    lines.append(
        "**Collapse flagged:** learned models with identical scores exist." if flagged_any
        else "**No collapse flagged:** every learned model's per-scenario scores are its own."
    )
    lines.append("")
    return "\n".join(lines)


def _monitor_returns(folder: Path) -> np.ndarray:
    """Episode returns of a run's monitor files, in order (one file per attempt).

    A resumed attempt starts at its checkpoint's step count (``attempt<k>.start.json``): the episodes
    an earlier, killed attempt ran past it were rolled back and are dropped.
    """
    returns: list[float] = []
    steps: list[float] = []  # episode lengths, summed over slots as SB3 counts num_timesteps
    for path in sorted(folder.glob("attempt*.monitor.csv"), key=lambda p: int(p.name[7:].split(".")[0])):
        marker = path.with_name(path.name.replace(".monitor.csv", ".start.json"))
        if marker.is_file() and returns:
            start = json.loads(marker.read_text(encoding="utf-8"))["num_timesteps"]
            keep = int(np.searchsorted(np.cumsum(steps), start, side="right"))
            del returns[keep:], steps[keep:]
        with path.open(encoding="utf-8") as f:
            f.readline()  # the JSON header
            for row in csv.DictReader(f):
                returns.append(float(row["r"]))
                steps.append(float(row["l"]))
    return np.asarray(returns)


def plot_training(config: Any, runs: Sequence[Any], out: Path) -> list[Path]:
    """Figures 5-7 in spirit: mean episode return (over seeds, 5 % moving average) against episodes,
    one panel per row, a line per algorithm; one figure per (reward, season)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    written = []
    by_figure: dict[tuple[str, str], list[Any]] = defaultdict(list)
    for run in runs:
        by_figure[(run.variant, run.season)].append(run)
    for (reward, season), group in by_figure.items():
        rows = list(dict.fromkeys(r.row for r in group))
        fig, axes = plt.subplots(1, len(rows), figsize=(4 * len(rows), 3.2), squeeze=False)
        for ax, row in zip(axes[0], rows, strict=True):
            for algo in dict.fromkeys(r.algo for r in group if r.row == row):
                curves = [
                    _monitor_returns(r.folder(config.out)) for r in group if r.row == row and r.algo == algo
                ]
                n = min((c.size for c in curves), default=0)
                if n == 0:
                    continue
                mean = np.mean([c[:n] for c in curves], axis=0)
                k = max(1, n // 20)
                smooth = np.convolve(mean, np.ones(k) / k, mode="valid")
                ax.plot(np.arange(smooth.size) + k, smooth, label=COLUMN_LABELS.get(algo, algo))
            ax.set_title(f"{row} ({setting_of_row(row).n_vessels} USV)")
            ax.set_xlabel("episode")
        reward_name = "the recipe's assimilation" if reward == RECIPE_VARIANT else reward
        axes[0][0].set_ylabel(f"episode return ({reward_name} reward)")
        axes[0][-1].legend(fontsize=7)
        fig.suptitle(f"Training, {season}")
        fig.tight_layout()
        path = out / f"training_{reward}_{season}.png"
        written.append(_save_figure(fig, path))
    return written


def plot_rmse(combined: Mapping[tuple[str, str, str, str], ColumnValues], out: Path) -> list[Path]:
    """Figure 9 in spirit: analysis RMSE by season and platform count, a line per column."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    written = []
    for reward in sorted({k[0] for k in combined}):
        rows = list(dict.fromkeys(k[1] for k in combined if k[0] == reward))
        seasons = list(dict.fromkeys(k[2] for k in combined if k[0] == reward))
        columns = list(dict.fromkeys(k[3] for k in combined if k[0] == reward))
        fig, axes = plt.subplots(1, len(seasons), figsize=(4 * len(seasons), 3.2), squeeze=False)
        for ax, season in zip(axes[0], seasons, strict=True):
            for column in columns:
                xs, ys = [], []
                for i, row in enumerate(rows):
                    cv = combined.get((reward, row, season, column))
                    if cv is not None:
                        xs.append(i)
                        ys.append(float(cv.values["analysis_rmse"].mean()))
                ax.plot(xs, ys, marker="o", label=COLUMN_LABELS.get(column, column))
            ax.set_xticks(range(len(rows)), rows, rotation=30, fontsize=7)
            ax.set_title(season)
        axes[0][0].set_ylabel("analysis RMSE (K)")
        axes[0][-1].legend(fontsize=7)
        fig.tight_layout()
        written.append(_save_figure(fig, out / f"rmse_{reward}.png"))
    return written


def _draw_paths(
    path: Path, *, scenario: Any, tracks: Mapping[str, np.ndarray], rmse: Mapping[str, float],
    barrier: np.ndarray, title: str
) -> None:
    from sb3_ocean.experiments.figures import plot_paths

    plot_paths(scenario, tracks, rmse, barrier, path, ncols=min(5, len(tracks)), title=title)


def _path_panels(config: Any, runs: Sequence[Any], results: Sequence[CellResult], row: str, season: str
                 ) -> list[tuple[str, CellResult]]:
    """(panel name, cell result) of a paths figure: each reward's algorithms (the first training seed's
    model), then the planners."""
    by_model = {r.cell.model_path: r for r in results if r.cell.model_path is not None}
    several = len({run.variant for run in runs}) > 1
    panels = []
    for run in runs:
        if run.row != row or run.season != season or run.seed != config.resolved.seeds[0]:
            continue
        result = by_model.get(str(run.model_path(config.out)))
        if result is not None:
            name = f"{COLUMN_LABELS.get(run.algo, run.algo)}, seed {run.seed}"
            panels.append((name + (f", {run.variant}" if several else ""), result))
    for r in results:
        if r.cell.model_path is None and r.cell.row == row and r.cell.season == season:
            name = COLUMN_LABELS.get(r.cell.column, r.cell.column)
            panels.append((name + (f", {cell_variant(r.cell) or 'paper'}" if several else ""), r))
    return panels


def plot_path_figures(
    config: Any, runs: Sequence[Any], results: Sequence[CellResult], out: Path
) -> list[Path]:
    """Figure 8 in spirit: every policy's vessel paths on one scenario, a panel per policy, over the
    truth at the last frame with the land and barrier cells; one figure per row of
    ``config.paths_rows`` in ``config.paths_season`` (``paths_<row>_<season>.png``).

    Each path is surveyed again (one episode per panel, with the evaluation's seed for that scenario,
    so it is the path the cell's score is of); the panel's RMSE is the cell's.
    """
    from sb3_ocean.envs.settings import barrier_mask
    from sb3_ocean.experiments.grid import cell_evaluator, cell_policy
    from sb3_ocean.ocean.files import atomic_write_path

    season, index = config.paths_season_resolved, config.paths_scenario
    cache = Path(config.out) / "cells" / "scenarios"
    written = []
    evaluators: dict[tuple[Any, ...], Any] = {}
    for row in config.paths_rows_resolved:
        panels = _path_panels(config, runs, results, row, season)
        if not panels:
            continue
        tracks, rmse = {}, {}
        for name, result in panels:
            cell = result.cell
            key = (cell.setting_name, cell.twin, cell.reward, cell.information, cell.season, cell.n_scenarios,
                   cell.seed)
            if key not in evaluators:
                evaluators[key] = cell_evaluator(cell, cache)
            evaluator = evaluators[key]
            tracks[name] = evaluator.tracks_of(cell_policy(cell), index, deterministic=cell.deterministic)
            rmse[name] = float(result.rows[index]["analysis_rmse"])
        scenario = evaluator.scenarios[index]
        barrier = scenario.barrier | barrier_mask(evaluator.config, scenario.grid)
        title = (
            f"Paths: {row} ({setting_of_row(row).n_vessels} USV), {season}, held-out scenario {index} "
            "(truth at the last frame; grey: land and barriers)"
        )
        out.mkdir(parents=True, exist_ok=True)
        draw = functools.partial(
            _draw_paths, scenario=scenario, tracks=tracks, rmse=rmse, barrier=barrier, title=title
        )
        written.append(atomic_write_path(out / f"paths_{row}_{season}.png", draw, suffix=".png"))
    return written


def write_report(config: Any, runs: Sequence[Any], results: Sequence[CellResult]) -> list[Path]:
    """Write the tables, the tidy file, the figures and ``claims.md`` under ``config.out``.

    :param config: the :class:`~sb3_ocean.experiments.reproduce.ReproduceConfig`
    :param runs: its training runs
    :param results: its evaluation results
    :return: the files written
    """
    out = Path(config.out)
    combined = combine_seeds(results)
    written: list[Path] = []
    for reward, tables in tables_by_reward(combined).items():
        for table in tables.values():
            table = replace(table, scenario_start=getattr(config, "test_start", None))
            folder = out / "tables" / reward
            written.append(_write_text(folder / f"{table.season}.md", table.to_markdown()))
            written.append(_write_text(folder / f"{table.season}.csv", table.to_csv()))
    written.append(write_tidy(results, out))
    claims = claims_markdown(combined, getattr(config, "test_start", None))
    written.append(_write_text(out / "claims.md", claims))
    written.append(_write_text(out / "collapse.md", collapse_markdown(results)))
    written += plot_training(config, runs, out / "figures")
    written += plot_rmse(combined, out / "figures")
    written += plot_path_figures(config, runs, results, out / "figures")
    return written
