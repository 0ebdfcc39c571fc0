"""The demo's figures: training curve, survey paths, analysis RMSE with the paired differences.

Bare Agg figures (no pyplot state): safe headless and in worker processes.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from sb3_ocean.evaluation import MetricSummary
from sb3_ocean.experiments.statistics import SIGNIFICANCE_LEVEL, Comparison, critical_t
from sb3_ocean.experiments.tables import COLUMN_LABELS


def _figure(width: float, height: float) -> Any:
    # A bare Agg figure: no pyplot state, nothing to close, works headless.
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), dpi=90)
    FigureCanvasAgg(fig)
    return fig


def plot_training(
    monitor: Mapping[str, np.ndarray],
    eval_timesteps: Sequence[int],
    eval_rmse: np.ndarray,
    random_rmse: float,
    background_rmse: float,
    path: str | Path,
    *,
    reward: str,
) -> Path:
    """Training curve: episode returns (monitor) and validation analysis RMSE (callback).

    :param monitor: what :func:`read_monitor` returns
    :param eval_timesteps: step of each validation evaluation, shape (n_evals,)
    :param eval_rmse: analysis RMSE per evaluation and validation scenario, K, shape (n_evals, n_val)
    :param random_rmse: random paths' mean analysis RMSE on the validation scenarios, K
    :param background_rmse: mean background RMSE of the validation scenarios, K
    :param path: PNG file to write
    :param reward: training reward name (axis label)
    """
    fig = _figure(9.0, 3.4)
    ax1, ax2 = fig.subplots(1, 2)
    steps, returns = monitor["timesteps"], monitor["r"]
    ax1.plot(steps, returns, ".", ms=2, alpha=0.3, color="tab:blue", label="episode")
    if len(returns):
        k = max(1, min(50, len(returns) // 5))
        smooth = np.convolve(returns, np.ones(k) / k, mode="valid")
        ax1.plot(steps[k - 1:], smooth, color="tab:blue", lw=2, label=f"mean of {k}")
    ax1.set_xlabel("training step")
    ax1.set_ylabel(f"episode return ({reward} reward)")
    ax1.set_title("training episodes")
    ax1.legend(loc="lower right", fontsize=8)
    rmse = np.asarray(eval_rmse, dtype=np.float64)
    if rmse.size:
        mean = rmse.mean(axis=1)
        sem = rmse.std(axis=1, ddof=1) / math.sqrt(rmse.shape[1]) if rmse.shape[1] > 1 else 0 * mean
        ax2.errorbar(eval_timesteps, mean, yerr=sem, marker="o", color="tab:red", capsize=3, label="D3RQN")
    ax2.axhline(random_rmse, ls="--", color="k", label="random paths")
    ax2.axhline(background_rmse, ls=":", color="grey", label="background (no samples)")
    ax2.set_xlabel("training step")
    ax2.set_ylabel("analysis RMSE (K)")
    ax2.set_title(f"validation ({rmse.shape[1] if rmse.ndim == 2 else 0} scenarios)")
    ax2.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    return Path(path)


def plot_paths(
    scenario: Any,
    tracks: Mapping[str, np.ndarray],
    rmse: Mapping[str, float],
    barrier: np.ndarray,
    path: str | Path,
    *,
    ncols: int | None = None,
    title: str | None = None,
) -> Path:
    """Each policy's path over the scenario's truth (last frame), one panel per policy.

    :param scenario: the test scenario
    :param tracks: policy name -> its samples (SAMPLE_DTYPE, (21 n_vessels,)); a name of
        :data:`~sb3_ocean.experiments.tables.COLUMN_LABELS` is shown by its label, others as given
    :param rmse: policy name -> its analysis RMSE on the scenario, K
    :param barrier: blocked cells, bool (ny, nx)
    :param path: PNG file to write
    :param ncols: panels per line, >= 1; default all on one line
    :param title: the figure's title, None for none
    """
    from sb3_ocean.envs.rendering import plot_survey

    n = len(tracks)
    if ncols is not None and (isinstance(ncols, bool) or not isinstance(ncols, int) or ncols < 1):
        raise ValueError(f"ncols must be an integer >= 1, got {ncols!r}")
    cols = n if ncols is None else min(ncols, n)
    lines = math.ceil(n / cols)
    fig = _figure(4.2 * cols, 3.8 * lines + (0.4 if title else 0.0))
    grid = np.atleast_2d(fig.subplots(lines, cols, squeeze=False))
    axes = grid.reshape(-1)
    for ax, (name, t) in zip(axes, tracks.items(), strict=False):
        plot_survey(scenario, t, ax, barrier=barrier, colorbar=ax is axes[n - 1],
                    title=f"{COLUMN_LABELS.get(name, name)}: analysis RMSE {rmse[name]:.4f} K")
        ax.title.set_fontsize(9)
    for ax in axes[n:]:
        ax.set_visible(False)
    if title:
        fig.suptitle(title)
        fig.tight_layout(rect=(0, 0.02, 1, 0.95))
    else:
        fig.tight_layout()
    fig.savefig(path)
    return Path(path)


def plot_rmse(
    summaries: Mapping[str, MetricSummary],
    comparisons: Sequence[Comparison],
    background_rmse: float,
    path: str | Path,
) -> Path:
    """Mean analysis RMSE with standard errors per policy, and the paired differences to random.

    :param summaries: policy name -> analysis RMSE summary over the test scenarios, K
    :param comparisons: D3RQN vs each baseline
    :param background_rmse: mean background RMSE of the test scenarios, K
    :param path: PNG file to write
    """
    fig = _figure(9.0, 3.2)
    ax1, ax2 = fig.subplots(1, 2, gridspec_kw={"width_ratios": [1, 1.2]})
    names = list(summaries)
    means = np.array([summaries[n].mean for n in names])
    sems = np.array([summaries[n].sem for n in names])
    colors = ["tab:red" if n == "d3rqn" else "tab:grey" for n in names]
    ax1.bar(range(len(names)), means, yerr=sems, capsize=4, color=colors)
    ax1.axhline(background_rmse, ls=":", color="k", label=f"background {background_rmse:.4f} K")
    # Slanted, so that four or more bars' labels do not overlap.
    ax1.set_xticks(range(len(names)), [COLUMN_LABELS.get(n, n) for n in names], rotation=25, ha="right")
    # The policies differ by a few percent of the RMSE: a zero-based axis would hide the differences.
    low = min(float((means - sems).min()), background_rmse)
    high = max(float((means + sems).max()), background_rmse)
    pad = 0.15 * max(high - low, 1e-6)
    ax1.set_ylim(low - pad, high + pad)
    ax1.set_ylabel("analysis RMSE (K), axis not from 0")
    ax1.set_title(f"test scenarios (n = {summaries[names[0]].n}), mean ± s.e.")
    ax1.legend(fontsize=8, loc="best")
    diffs = [c.difference for c in comparisons]
    half = [0.0 if d.n < 2 else critical_t(d.n) * d.sem for d in diffs]
    ax2.errorbar([d.mean for d in diffs], range(len(diffs)), xerr=half, fmt="o", color="tab:red", capsize=4)
    ax2.axvline(0.0, color="k", lw=1)
    ax2.set_yticks(range(len(diffs)), [f"D3RQN - {COLUMN_LABELS.get(c.baseline, c.baseline)}"
                                        for c in comparisons])
    ax2.set_ylim(-0.7, len(diffs) - 0.3)
    ax2.set_xlabel(f"analysis RMSE difference (K), {100 * (1 - SIGNIFICANCE_LEVEL):g} % interval")
    ax2.set_title("paired differences (< 0: D3RQN better)")
    fig.tight_layout()
    fig.savefig(path)
    return Path(path)
