"""Paired comparisons of two policies on the same scenarios: Student-t intervals and verdicts.

Every policy of an evaluation surveys the same scenarios with the same sensor noise, so the
per-scenario difference of analysis RMSE has a far smaller standard error than either mean; the
verdict is read from the two-sided Student-t confidence interval of that mean difference.

:func:`seed_scenario_interval` is the interval of a mean over training seeds *and* scenarios (the
reproduction's tables and claims): every seed's model is evaluated on the same scenarios, so the two
are crossed, and the interval is that of a two-way random-effects model (seed effect, scenario effect,
residual), from the ANOVA mean squares with a Satterthwaite number of degrees of freedom.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from sb3_ocean.evaluation import MetricSummary
from sb3_ocean.experiments.tables import COLUMN_LABELS

#: Two-sided significance level of the paired comparison: a difference counts as real when zero lies
#: outside its 95 % Student-t confidence interval.
SIGNIFICANCE_LEVEL = 0.05
#: The verdict codes written to ``results.json``.
VERDICTS: tuple[str, ...] = ("better", "worse", "no_difference", "undecided")


@dataclass(frozen=True)
class Comparison:
    """Paired comparison of two policies' analysis RMSE on the same scenarios.

    :param policy: the policy judged (e.g. ``"d3rqn"``)
    :param baseline: the policy it is compared with (e.g. ``"random"``)
    :param policy_rmse: the policy's analysis RMSE, K
    :param baseline_rmse: the baseline's analysis RMSE on the same scenarios, K
    :param difference: per-scenario ``policy - baseline`` analysis RMSE, K; negative: the policy's
        analysis is closer to the truth
    :param verdict: one of :data:`VERDICTS`, from ``difference`` (:func:`verdict_of`)
    """

    policy: str
    baseline: str
    policy_rmse: MetricSummary
    baseline_rmse: MetricSummary
    difference: MetricSummary
    verdict: str

    @property
    def z(self) -> float:
        """Mean difference in standard errors (inf for a non-zero difference without spread)."""
        if self.difference.sem > 0:
            return self.difference.mean / self.difference.sem
        return 0.0 if self.difference.mean == 0 else math.copysign(math.inf, self.difference.mean)

    def interval(self) -> tuple[float, float] | None:
        """The two-sided confidence interval of the mean difference, K; None for one scenario."""
        d = self.difference
        if d.n < 2:
            return None
        c = critical_t(d.n)
        return (d.mean - c * d.sem, d.mean + c * d.sem)

    def interval_text(self) -> str:
        """The interval as ``[low, high] K`` (or ``n/a``)."""
        ci = self.interval()
        return "n/a" if ci is None else f"[{ci[0]:+.5f}, {ci[1]:+.5f}] K"

    def line(self) -> str:
        """The verdict as one plain sentence with the numbers it rests on."""
        p = COLUMN_LABELS.get(self.policy, self.policy)
        b = COLUMN_LABELS.get(self.baseline, self.baseline).lower()
        what = {
            "better": f"{p}'s paths BEAT {b} ones on analysis RMSE",
            "worse": f"{p}'s paths are WORSE than {b} ones on analysis RMSE",
            "no_difference": f"{p}'s paths do NOT beat {b} ones on analysis RMSE (no significant difference)",
            "undecided": f"{p} vs {b}: undecided (a single scenario has no standard error)",
        }[self.verdict]
        d = self.difference
        return (
            f"{what}: {self.policy_rmse.mean:.5f} ± {self.policy_rmse.sem:.5f} K vs "
            f"{self.baseline_rmse.mean:.5f} ± {self.baseline_rmse.sem:.5f} K; paired difference "
            f"{d.mean:+.5f} ± {d.sem:.5f} K ({self.z:+.1f} standard errors, n = {d.n}, "
            f"{100 * (1 - SIGNIFICANCE_LEVEL):g} % interval {self.interval_text()})"
        )

    def to_json(self) -> dict[str, Any]:
        """A JSON-ready dict (with the line and z)."""
        return {
            "policy": self.policy,
            "baseline": self.baseline,
            "policy_rmse": asdict(self.policy_rmse),
            "baseline_rmse": asdict(self.baseline_rmse),
            "difference": asdict(self.difference),
            "z": self.z if math.isfinite(self.z) else str(self.z),
            "interval": self.interval(),
            "significance_level": SIGNIFICANCE_LEVEL,
            "verdict": self.verdict,
            "line": self.line(),
        }


@dataclass(frozen=True)
class SeedScenarioInterval:
    """The mean of a (seeds, scenarios) table of values and its two-sided interval.

    :param mean: the mean over every seed and scenario
    :param low: lower end of the interval (-inf when there is no spread to estimate it from)
    :param high: upper end (inf likewise)
    :param se: standard error of ``mean`` (nan when it cannot be estimated)
    :param df: degrees of freedom of the Student-t quantile (Satterthwaite; nan when ``se`` is nan or 0)
    :param n_seeds: training seeds (1 for a planner)
    :param n_scenarios: scenarios
    :param seed_means: the mean over the scenarios of each seed, in seed order
    :param level: the two-sided coverage, e.g. 0.95
    """

    mean: float
    low: float
    high: float
    se: float
    df: float
    n_seeds: int
    n_scenarios: int
    seed_means: tuple[float, ...]
    level: float

    @property
    def seed_sd(self) -> float:
        """Standard deviation (ddof 1) of the per-seed means; nan for one seed."""
        return float(np.std(self.seed_means, ddof=1)) if self.n_seeds > 1 else math.nan

    @property
    def seed_min(self) -> float:
        """The lowest per-seed mean."""
        return min(self.seed_means)

    @property
    def seed_max(self) -> float:
        """The highest per-seed mean."""
        return max(self.seed_means)


def seed_scenario_interval(values: Any, level: float = 1 - SIGNIFICANCE_LEVEL) -> SeedScenarioInterval:
    """Mean and interval of values measured for every (training seed, scenario) pair.

    The model is ``y[s, i] = mu + a[s] + b[i] + e[s, i]`` with independent seed effects ``a``
    (variance ``v_a``), scenario effects ``b`` (``v_b``) and residuals ``e`` (``v_e``): seeds and
    scenarios are crossed (every seed's model surveys the same scenarios), so the spread of the
    per-seed means holds no scenario variance and the spread of the per-scenario means little seed
    variance; both enter ``Var(mean) = v_a / S + v_b / I + v_e / (S I)``. With the mean squares
    ``MS_a = I var(seed means)`` (S - 1 df), ``MS_b = S var(scenario means)`` (I - 1 df) and
    ``MS_e`` of the residuals ((S - 1)(I - 1) df), the components are ``(MS_a - MS_e) / I``,
    ``(MS_b - MS_e) / S`` and ``MS_e``, each truncated at zero, so ``S I se**2`` is ``MS_a + MS_b - MS_e``,
    ``MS_a``, ``MS_b`` or ``MS_e``. The interval is ``mean ± t(df) se`` with Satterthwaite's
    ``df = (sum c_k MS_k)**2 / sum (c_k MS_k)**2 / df_k`` for that combination. One seed (a planner, or
    a single training seed): the Student-t interval over the scenarios (I - 1 df); one scenario: the
    one over the seeds; a single value: an unbounded interval.

    :param values: shape (n_seeds, n_scenarios), finite
    :param level: two-sided coverage, in (0, 1)
    :raises ValueError: ``values`` is not a non-empty 2-D array of finite numbers, or a bad ``level``
    """
    from scipy.stats import t

    y = np.asarray(values, dtype=np.float64)
    if y.ndim != 2 or y.size == 0 or not np.isfinite(y).all():
        raise ValueError(f"values must be a finite 2-D array (seeds, scenarios), got shape {y.shape}")
    if not 0 < level < 1:
        raise ValueError(f"level must lie in (0, 1), got {level}")
    n_seeds, n_scenarios = y.shape
    mean = float(y.mean())
    seed_means = y.mean(axis=1)
    if n_seeds == 1 or n_scenarios == 1:
        flat = y.reshape(-1)
        n = flat.size
        var = float(flat.var(ddof=1)) / n if n > 1 else math.nan
        df = float(n - 1) if n > 1 else math.nan
    else:
        scenario_means = y.mean(axis=0)
        ms = np.array([
            n_scenarios * seed_means.var(ddof=1),
            n_seeds * scenario_means.var(ddof=1),
            float(((y - seed_means[:, None] - scenario_means[None, :] + mean) ** 2).sum())
            / ((n_seeds - 1) * (n_scenarios - 1)),
        ])
        dfs = np.array([n_seeds - 1, n_scenarios - 1, (n_seeds - 1) * (n_scenarios - 1)], dtype=np.float64)
        # A component whose mean square does not exceed the residual's is estimated as zero.
        c_seed, c_scenario = float(ms[0] > ms[2]), float(ms[1] > ms[2])
        c = np.array([c_seed, c_scenario, 1.0 - c_seed - c_scenario])
        total = float(c @ ms)
        var = total / (n_seeds * n_scenarios)
        parts = float((((c * ms) ** 2) / dfs).sum())
        df = total**2 / parts if parts > 0 else math.nan
    se = math.sqrt(var) if math.isfinite(var) else math.nan
    if not math.isfinite(se):
        low, high = -math.inf, math.inf
    elif se == 0:
        low = high = mean
    else:
        half = float(t.ppf(0.5 + level / 2, df)) * se
        low, high = mean - half, mean + half
    return SeedScenarioInterval(
        mean=mean,
        low=low,
        high=high,
        se=se,
        df=df,
        n_seeds=n_seeds,
        n_scenarios=n_scenarios,
        seed_means=tuple(float(m) for m in seed_means),
        level=level,
    )


def critical_t(n: int, level: float = SIGNIFICANCE_LEVEL) -> float:
    """Half-width of the two-sided confidence interval of a mean of ``n`` values, in standard errors.

    The Student-t quantile ``t_{1 - level/2, n - 1}`` (1.98 for n = 100, 12.7 for n = 2): with few
    scenarios the standard error itself is uncertain, and a normal quantile would overstate the
    evidence.

    :param n: number of paired scenarios, >= 2
    :param level: two-sided significance level, in (0, 1)
    """
    from scipy.stats import t

    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 2:
        raise ValueError(f"n must be an integer >= 2, got {n!r}")
    if not 0 < level < 1:
        raise ValueError(f"level must lie in (0, 1), got {level}")
    return float(t.ppf(1 - level / 2, n - 1))


def verdict_of(difference: MetricSummary, level: float = SIGNIFICANCE_LEVEL) -> str:
    """The verdict on a paired difference ``policy - baseline`` of analysis RMSE (lower is better).

    With ``c = critical_t(n, level)``: ``"better"`` when ``mean + c sem < 0`` (the whole confidence
    interval below zero), ``"worse"`` when ``mean - c sem > 0``, else ``"no_difference"``;
    ``"undecided"`` for a single scenario (no standard error).

    :param difference: summary of the per-scenario differences, K
    :param level: two-sided significance level, in (0, 1)
    :return: one of :data:`VERDICTS`
    """
    if difference.n < 2:
        return "undecided"
    c = critical_t(difference.n, level)
    if difference.mean + c * difference.sem < 0:
        return "better"
    if difference.mean - c * difference.sem > 0:
        return "worse"
    return "no_difference"


def compare(
    policy: str, baseline: str, policy_rmse: Sequence[float], baseline_rmse: Sequence[float]
) -> Comparison:
    """Compare two policies scenario by scenario on analysis RMSE.

    :param policy: name of the judged policy
    :param baseline: name of the baseline
    :param policy_rmse: the policy's analysis RMSE per scenario, K, shape (n,)
    :param baseline_rmse: the baseline's, on the same scenarios in the same order, K, shape (n,)
    :raises ValueError: the two have different lengths or are empty
    """
    a = np.asarray(policy_rmse, dtype=np.float64)
    b = np.asarray(baseline_rmse, dtype=np.float64)
    if a.shape != b.shape or a.ndim != 1 or a.size == 0:
        raise ValueError(
            f"policy_rmse and baseline_rmse must be equal-length 1-D sequences, got {a.shape} and {b.shape}"
        )
    difference = MetricSummary.of(a - b)
    return Comparison(policy, baseline, MetricSummary.of(a), MetricSummary.of(b), difference,
                      verdict_of(difference))
