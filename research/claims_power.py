"""How many training seeds and test scenarios does each of the paper's claims need? A power calculation
from a reproduction's own cells.

For each comparison of ``claims.md`` (a paired difference table of analysis RMSE, seeds x scenarios),
the seed, scenario and residual variance components are estimated by the ANOVA of a crossed two-way
table (``v_a = (MS_a - MS_e) / I``, ``v_b = (MS_b - MS_e) / S``, ``v_e = MS_e``, truncated at zero).
A design of S seeds and I scenarios then has the standard error the reproduction's interval uses,
``se**2 = (E MS_a + E MS_b) / (S I) = v_a / S + v_b / I + 2 v_e / (S I)``
(:func:`~sb3_ocean.experiments.statistics.seed_scenario_interval`), and resolves a true difference
``d`` with probability 0.8 at the 5 % level when ``d >= (c_0.95 + c_0.6) se``, with ``c_L`` the two-sided
Behrens-Fisher quantile of level L at the expected seed share and the design's degrees of freedom (the
interval's own quantile, and the one-sided 0.8 quantile of the same distribution). A comparison with
one seed (two planners) has ``se**2 = (v_b + v_e) / I`` and Student-t quantiles. The power this gives
is checked by simulation in the module's ``--check`` run.

With two or three seeds ``v_a`` rests on one or two degrees of freedom, so the designs are also sized
with the seed component pooled over the comparisons of a recipe that involve a learned column (``v_a``
pooled): a steadier figure to plan with.

    python -m research.claims_power results/reproduce/quick
    python -m research.claims_power results/reproduce/quick results/reproduce/fleets --target-mk 3
    python -m research.claims_power --check      # the formula's power, by simulation

It prints, per recipe and comparison, the difference and the components measured, the smallest
difference the measured design resolves, and the smallest design (fewest seeds, then fewest scenarios
per cell) that resolves ``--target-mk``; ``sb3-ocean reproduce --dry-run`` prices a design.
"""

from __future__ import annotations

import argparse
import json
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy import stats

from sb3_ocean.experiments.grid import CellResult
from sb3_ocean.experiments.report import (
    LEVEL,
    POWER,
    RECIPE_VARIANT,
    Comparison,
    combine_seeds,
    paired,
    platforms_comparison,
)
from sb3_ocean.experiments.statistics import behrens_fisher_quantile
from sb3_ocean.registry import ALGORITHMS

#: The comparisons of claims (a) and (b); claim (c) compares five vessels with two for each column.
CHAIN = (
    ("d3rqn", "drqn"),
    ("drqn", "d3qn"),
    ("d3qn", "dqn"),
    ("dqn", "random"),
    ("random", "background"),
    ("d3rqn", "d3rqn_uni"),
    ("d3rqn", "lawnmower"),
)
SEEDS = (3, 5, 8, 10, 15, 20, 30)
SCENARIOS = (30, 50, 100, 200, 300, 500)


@dataclass(frozen=True)
class Components:
    """Variance components of a difference table, K**2, and its shape.

    :param seed: ``v_a``
    :param scenario: ``v_b``
    :param residual: ``v_e`` (for one seed: 0, the residual is in ``scenario``)
    :param n_seeds: S of the measured table
    :param n_scenarios: I of the measured table
    """

    seed: float
    scenario: float
    residual: float
    n_seeds: int
    n_scenarios: int


def components(table: np.ndarray) -> Components:
    """The ANOVA estimates of a (seeds, scenarios) table's variance components, truncated at zero."""
    s, i = table.shape
    if s == 1:
        return Components(0.0, float(np.var(table[0], ddof=1)), 0.0, 1, i)
    grand = table.mean()
    seed_means, scenario_means = table.mean(axis=1), table.mean(axis=0)
    ms_a = i * np.sum((seed_means - grand) ** 2) / (s - 1)
    ms_b = s * np.sum((scenario_means - grand) ** 2) / (i - 1)
    resid = table - seed_means[:, None] - scenario_means[None, :] + grand
    ms_e = np.sum(resid**2) / ((s - 1) * (i - 1))
    return Components(max((ms_a - ms_e) / i, 0.0), max((ms_b - ms_e) / s, 0.0), float(ms_e), s, i)


def detectable(c: Components, n_seeds: int, n_scenarios: int, seed_variance: float | None = None) -> float:
    """The smallest difference, K, a design of ``n_seeds`` x ``n_scenarios`` resolves with probability
    :data:`POWER` at the level :data:`LEVEL`.

    :param c: the components
    :param n_seeds: S of the design (1: a comparison of two planners)
    :param n_scenarios: I of the design
    :param seed_variance: ``v_a`` to plan with instead of ``c.seed``
    """
    v_a = c.seed if seed_variance is None else seed_variance
    s, i = n_seeds, n_scenarios
    if c.n_seeds == 1 or s == 1:
        se2 = (c.scenario + c.residual) / i
        multiplier = stats.t.ppf(0.5 + LEVEL / 2, i - 1) + stats.t.ppf(POWER, i - 1)
    else:
        ms_a, ms_b = i * v_a + c.residual, s * c.scenario + c.residual
        se2 = (ms_a + ms_b) / (s * i)
        share = ms_a / (ms_a + ms_b)
        # The interval's Behrens-Fisher quantile, and the same distribution's POWER quantile for the
        # estimate's own error (one-sided POWER = two-sided 2 POWER - 1).
        multiplier = behrens_fisher_quantile(share, s - 1, i - 1, LEVEL) + behrens_fisher_quantile(
            share, s - 1, i - 1, 2 * POWER - 1
        )
    return float(multiplier * math.sqrt(se2))


def read_cells(folders: Iterable[str | Path]) -> list[CellResult]:
    """Every cell result under ``<folder>/cells/``."""
    results = []
    for folder in folders:
        for path in sorted(Path(folder, "cells").glob("*.json")):
            results.append(CellResult.from_json(json.loads(path.read_text(encoding="utf-8"))))
    if not results:
        raise SystemExit(f"no cell results under {[str(Path(f, 'cells')) for f in folders]}")
    return results


def comparisons(results: Sequence[CellResult]) -> dict[str, list[Comparison]]:
    """variant -> the claims' comparisons the results have numbers for."""
    combined = combine_seeds(results)
    out: dict[str, list[Comparison]] = {}
    for variant in sorted({key[0] for key in combined}):
        found = [paired(combined, variant, a, b) for a, b in CHAIN]
        columns = sorted({key[3] for key in combined if key[0] == variant})
        found += [platforms_comparison(combined, variant, column) for column in columns]
        out[variant] = [c for c in found if c is not None and c.table is not None]
    return out


def _learned(name: str) -> bool:
    return name.split(" ")[0] in ALGORITHMS or name.split(" ")[0] == "d3rqn_uni"


def report(by_variant: Mapping[str, list[Comparison]], target: float) -> str:
    """The printed tables (Markdown)."""
    lines = [
        f"Power {POWER:.0%} at the {1 - LEVEL:.0%} level; target difference {target * 1000:.1f} mK; "
        "components as standard deviations, mK.",
    ]
    for variant, found in by_variant.items():
        learned = [components(c.table) for c in found if c.n_seeds > 1 and c.table is not None]
        pooled = float(np.mean([c.seed for c in learned])) if learned else 0.0
        title = "the learning recipe" if variant == RECIPE_VARIANT else f"paper settings, reward {variant}"
        lines += [
            "",
            f"## {title}"
            f" (seed sd pooled over {len(learned)} comparisons: {math.sqrt(pooled) * 1000:.2f} mK)",
            "",
            "| comparison | difference, mK | seeds x scenarios | sd seed / scenario / residual | "
            "resolves (measured design) | smallest design for the target (pooled seed sd) |",
            "|---|---:|---:|---:|---:|---|",
        ]
        for comp in found:
            assert comp.table is not None
            c = components(comp.table)
            now = detectable(c, c.n_seeds, c.n_scenarios)
            seeds = SEEDS if c.n_seeds > 1 and (_learned(comp.a) or _learned(comp.b)) else (1,)
            design = next(
                (
                    (s, i)
                    for s, i in sorted((s, i) for s in seeds for i in SCENARIOS)
                    if detectable(c, s, i, pooled if c.n_seeds > 1 else None) <= target
                ),
                None,
            )
            if comp.verdict != "not resolved":
                design_text = f"resolved ({comp.verdict})"
            elif design:
                design_text = f"{design[0]} seeds x {design[1]} scenarios"
            else:
                design_text = f"more than {max(seeds)} seeds x {max(SCENARIOS)} scenarios"
            sd = " / ".join(f"{math.sqrt(v) * 1000:.2f}" for v in (c.seed, c.scenario, c.residual))
            lines.append(
                f"| {comp.a} - {comp.b} | {comp.mean * 1000:+.2f} | {c.n_seeds} x {c.n_scenarios} | {sd} | "
                f"{now * 1000:.1f} mK | {design_text} |"
            )
    return "\n".join(lines)


def check(reps: int = 2000, seed: int = 0) -> str:
    """Simulated power of :func:`detectable`: tables with a true difference of exactly that size, the
    share whose reproduction interval excludes zero (aim: :data:`POWER`)."""
    from sb3_ocean.experiments.statistics import seed_scenario_interval

    rng = np.random.default_rng(seed)
    lines = ["| seeds x scenarios | sd seed / scenario / residual, mK | detectable, mK | resolved |",
             "|---|---|---:|---:|"]
    cases = ((3, 100, 2.6, 5, 5), (5, 100, 2.6, 5, 5), (10, 50, 2.6, 5, 5), (15, 100, 2.6, 5, 5),
             (3, 30, 1, 10, 10), (1, 100, 0, 7, 0))
    for s, i, sa, sb, se in cases:
        c = Components((sa / 1e3) ** 2, (sb / 1e3) ** 2, (se / 1e3) ** 2, s, i)
        d = detectable(c, s, i)
        hits = 0
        for _ in range(reps):
            table = (d + rng.normal(0, sa, (s, 1)) / 1e3 + rng.normal(0, sb, (1, i)) / 1e3
                     + rng.normal(0, se, (s, i)) / 1e3)
            interval = seed_scenario_interval(table, LEVEL)
            hits += interval.low > 0 or interval.high < 0
        lines.append(f"| {s} x {i} | {sa} / {sb} / {se} | {d * 1000:.2f} | {hits / reps:.3f} |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("folders", nargs="*", help="reproduction folders (their cells/ are read)")
    parser.add_argument("--target-mk", type=float, default=3.0, help="difference to resolve, mK")
    parser.add_argument("--check", action="store_true", help="simulate the power of the formula instead")
    args = parser.parse_args()
    if not args.target_mk > 0:
        raise SystemExit(f"--target-mk must be > 0, got {args.target_mk}")
    if args.check:
        print(check())
        return
    if not args.folders:
        raise SystemExit("give at least one reproduction folder, or --check")
    for folder in args.folders:  # each on its own: grids of other scenario counts do not pool
        print(f"# {folder}\n")
        print(report(comparisons(read_cells([folder])), args.target_mk / 1000))
        print()


if __name__ == "__main__":
    main()
