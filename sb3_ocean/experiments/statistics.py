"""Paired comparisons of two policies on the same scenarios: Student-t intervals and verdicts.

Every policy of an evaluation surveys the same scenarios with the same sensor noise, so the
per-scenario difference of analysis RMSE has a far smaller standard error than either mean; the
verdict is read from the two-sided Student-t confidence interval of that mean difference.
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
