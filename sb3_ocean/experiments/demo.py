"""The demo behind ``make demo``: train D3RQN on the default survey, judge its paths by assimilation.

One run (:func:`run_demo`) is:

1. **Train** D3RQN (the paper's Table 1 hyperparameters, the epsilon schedule kept per step) on
   ``sb3_ocean/USVSampling-v0`` and its training scenario pool, for a budget that fits a laptop. A
   :class:`~sb3_ocean.common.callbacks.AssimilationEvalCallback` scores the policy on *validation*
   scenarios during training and keeps the best model by analysis RMSE. The validation scenarios are
   taken from the evaluation seed stream at indices from :data:`VALIDATION_START` on, so they never
   meet the test scenarios below and picking the best checkpoint on them does not bias the test.
2. **Evaluate** the kept model, the random paths and the lawnmower on the first ``n_eval_scenarios``
   held-out scenarios of the evaluation stream: survey, assimilate (optimal interpolation over the
   5-day window), score the analysis against the truth.
3. **Compare** D3RQN with each baseline scenario by scenario (the same scenarios and sensor noise for
   all policies, so the paired difference has a far smaller standard error than either mean), and
   state a verdict computed from those numbers (:func:`compare`).
4. **Report**: the paper-style table, ``results.json``, ``summary.md`` and the figures
   ``training.png`` (training returns, validation analysis RMSE), ``paths.png`` (D3RQN vs random vs
   lawnmower on one test scenario), ``survey.png`` (D3RQN's paths alone) and ``rmse.png`` (bars with
   standard errors and the paired differences).

This module imports torch and SB3 (it trains); :mod:`sb3_ocean.experiments` does not import it.
"""

from __future__ import annotations

import csv
import json
import math
import os
import time
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from sb3_ocean.evaluation import (
    METRICS,
    AssimilationEvaluation,
    AssimilationEvaluator,
    MetricSummary,
    eval_scenarios,
)
from sb3_ocean.experiments.tables import COLUMN_LABELS, PaperTable, TableEntry, build_tables
from sb3_ocean.registry import PAPER_SETTINGS

#: Single-vessel env ids the demo trains on, and the paper's table row each one is.
DEMO_ENVS: dict[str, str] = {s.env_id: s.row for s in PAPER_SETTINGS if not s.is_fleet}
#: Rewards the demo can train with: the paper's eq. (10)-(12) and the truth-free variance drop.
DEMO_REWARDS: tuple[str, ...] = ("paper", "assimilation")
#: The demo's reward: see docs/demo.md for the measurements behind the choice.
DEFAULT_REWARD = "paper"
#: Training steps of the default demo (episodes of 20 steps): sized to finish, with evaluation and
#: figures, well inside 10 minutes on one CPU core (docs/demo.md has the timings).
DEFAULT_TIMESTEPS = 30_000
#: Baselines the learned paths are compared with.
BASELINES: tuple[str, ...] = ("random", "lawnmower")
#: First index of the validation scenarios in the evaluation seed stream. Test scenarios are indices
#: 0 .. n_eval_scenarios - 1, so the two sets are disjoint for up to this many test scenarios.
VALIDATION_START = 10_000
#: Two-sided significance level of the paired comparison: a difference counts as real when zero lies
#: outside its 95 % Student-t confidence interval.
SIGNIFICANCE_LEVEL = 0.05
#: The verdict codes written to ``results.json``.
VERDICTS: tuple[str, ...] = ("better", "worse", "no_difference", "undecided")
#: Table 1's epsilon decay: 1.0 -> 0.1 over 180 episodes = 3,600 steps (zoo_configs/d3rqn.yml).
EXPLORATION_STEPS = 3_600
FIGURES: tuple[str, ...] = ("training.png", "paths.png", "survey.png", "rmse.png")
RESULTS_FORMAT = "sb3_ocean.experiments.demo/1"


def _integer(name: str, value: Any, low: int) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
        raise ValueError(f"DemoConfig.{name} must be an integer >= {low}, got {value!r}")


@dataclass(frozen=True)
class DemoConfig:
    """What one demo run does.

    :param out_dir: folder for the model, monitor file, evaluations, figures and summaries
    :param env_id: single-vessel survey env, a key of :data:`DEMO_ENVS`
    :param reward: training reward, one of :data:`DEMO_REWARDS` (the evaluation is always by
        analysis RMSE)
    :param timesteps: training steps (20 per episode), >= 20
    :param n_eval_scenarios: held-out test scenarios (evaluation stream 0 .. n - 1), 1 ..
        :data:`VALIDATION_START`; the paper uses 100 "groups"
    :param n_validation_scenarios: scenarios of the evaluations during training (evaluation stream
        from :data:`VALIDATION_START`), >= 1
    :param n_evaluations: evaluations during training (evenly spaced; the last at the end), >= 1
    :param seed: seed of the model, the training env and the evaluation noise, >= 0
    :param device: PyTorch device of the training (``"cpu"``, ``"cuda"``, ``"auto"``)
    :param num_threads: PyTorch CPU threads, >= 1 (1 is fastest for this small network)
    :param baselines: planner names compared with D3RQN, non-empty, starting with ``"random"``
    :param progress_bar: show SB3's progress bar during training
    :param verbose: 0 quiet, 1 progress lines, 2 also SB3's training log
    """

    out_dir: str = "results/demo"
    env_id: str = "sb3_ocean/USVSampling-v0"
    reward: str = DEFAULT_REWARD
    timesteps: int = DEFAULT_TIMESTEPS
    n_eval_scenarios: int = 100
    n_validation_scenarios: int = 10
    n_evaluations: int = 5
    seed: int = 0
    device: str = "auto"
    num_threads: int = 1
    baselines: tuple[str, ...] = BASELINES
    progress_bar: bool = True
    verbose: int = 1

    def __post_init__(self) -> None:
        if not isinstance(self.out_dir, (str, os.PathLike)) or not str(self.out_dir):
            raise ValueError(f"DemoConfig.out_dir must be a folder path, got {self.out_dir!r}")
        object.__setattr__(self, "out_dir", str(self.out_dir))
        if self.env_id not in DEMO_ENVS:
            raise ValueError(f"DemoConfig.env_id must be one of {list(DEMO_ENVS)}, got {self.env_id!r}")
        if self.reward not in DEMO_REWARDS:
            raise ValueError(f"DemoConfig.reward must be one of {list(DEMO_REWARDS)}, got {self.reward!r}")
        _integer("timesteps", self.timesteps, 20)
        _integer("n_eval_scenarios", self.n_eval_scenarios, 1)
        if self.n_eval_scenarios > VALIDATION_START:
            raise ValueError(
                f"DemoConfig.n_eval_scenarios must be at most {VALIDATION_START} (test and validation "
                f"scenarios must not overlap), got {self.n_eval_scenarios}"
            )
        _integer("n_validation_scenarios", self.n_validation_scenarios, 1)
        _integer("n_evaluations", self.n_evaluations, 1)
        if self.n_evaluations > self.timesteps:
            raise ValueError(
                f"DemoConfig.n_evaluations must be at most timesteps ({self.timesteps}), "
                f"got {self.n_evaluations}"
            )
        _integer("seed", self.seed, 0)
        _integer("num_threads", self.num_threads, 1)
        _integer("verbose", self.verbose, 0)
        if not isinstance(self.device, str) or not self.device:
            raise ValueError(f"DemoConfig.device must be a PyTorch device name, got {self.device!r}")
        baselines = tuple(self.baselines)
        if not baselines or baselines[0] != "random" or len(set(baselines)) != len(baselines):
            raise ValueError(
                "DemoConfig.baselines must be distinct planner names starting with 'random' "
                f"(the verdict is against random paths), got {self.baselines!r}"
            )
        object.__setattr__(self, "baselines", baselines)

    @property
    def table_row(self) -> str:
        """The paper's table row of the env (``single`` or ``single_obs``)."""
        return DEMO_ENVS[self.env_id]


def demo_hyperparameters(timesteps: int, env_id: str = "sb3_ocean/USVSampling-v0") -> dict[str, Any]:
    """D3RQN's keyword arguments for a run of ``timesteps`` steps: Table 1, epsilon decayed per step.

    Table 1 is the env's entry of ``zoo_configs/d3rqn.yml``, read through
    :func:`sb3_ocean.zoo.zoo_hyperparameters` (the one copy of it, the one ``sb3-ocean train`` reads):
    RMSpropTFLike with ``alpha=0.95, eps=0.01``, soft target updates with ``tau=0.003``, a 21-step window.
    Table 1's epsilon falls from 1.0 to 0.1 over 3,600 steps of a 200,000-step run; a shorter run keeps
    that per-step schedule (fraction ``3600 / timesteps``, at most 1) rather than the fraction 0.018,
    which would leave a 30,000-step run only 540 steps of exploration.

    :param timesteps: training steps, >= 1
    :param env_id: the survey env, a key of :data:`DEMO_ENVS`
    :return: keyword arguments for :class:`~sb3_ocean.d3rqn.D3RQN` (without policy, env, seed, device)
    """
    from sb3_ocean.zoo import zoo_hyperparameters

    _integer("timesteps", timesteps, 1)
    if env_id not in DEMO_ENVS:
        raise ValueError(f"env_id must be one of {list(DEMO_ENVS)}, got {env_id!r}")
    kwargs = zoo_hyperparameters("d3rqn", env_id)
    kwargs["exploration_fraction"] = min(1.0, EXPLORATION_STEPS / timesteps)
    return kwargs


# -- comparison and verdict -----------------------------------------------------------------------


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

    _integer("n", n, 2)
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


# -- timing ---------------------------------------------------------------------------------------


@contextmanager
def _timed(timings: dict[str, dict[str, float]], phase: str) -> Iterator[None]:
    # CPU time beside wall time: on a shared machine the wall time says more about the neighbours.
    wall, cpu = time.perf_counter(), time.process_time()
    try:
        yield
    finally:
        timings[phase] = {"wall_s": time.perf_counter() - wall, "cpu_s": time.process_time() - cpu}


def _say(config: DemoConfig, message: str) -> None:
    if config.verbose >= 1:
        print(message, flush=True)


# -- training -------------------------------------------------------------------------------------


def train(config: DemoConfig) -> tuple[Any, Any, Path]:
    """Train D3RQN on the config's env and training pool, with validation evaluations.

    Writes ``<out>/train.monitor.csv`` (every training episode), ``<out>/eval/evaluations.npz`` (the
    validation evaluations), ``<out>/best_model.zip`` (lowest validation analysis RMSE) and
    ``<out>/final_model.zip``.

    :param config: the demo configuration
    :return: the trained model, the callback (its evaluator holds the validation scenarios) and the
        path of the best model
    """
    import gymnasium as gym
    import torch
    from stable_baselines3.common.monitor import Monitor

    import sb3_ocean  # noqa: F401  (registers the env ids)
    from sb3_ocean.common.callbacks import AssimilationEvalCallback
    from sb3_ocean.d3rqn import D3RQN

    torch.set_num_threads(config.num_threads)
    out = Path(config.out_dir)
    env = Monitor(gym.make(config.env_id, reward=config.reward), filename=str(out / "train"))
    survey = env.unwrapped.config  # type: ignore[attr-defined]
    validation = eval_scenarios(survey.season, config.n_validation_scenarios, survey.generator,
                                start=VALIDATION_START)
    callback = AssimilationEvalCallback(
        config=survey,
        scenarios=validation,
        eval_freq=max(config.timesteps // config.n_evaluations, 1),
        log_path=str(out / "eval"),
        best_model_save_path=str(out),
        seed=config.seed,
        plot_paths=False,
        verbose=1 if config.verbose >= 1 else 0,
    )
    model = D3RQN(
        "MlpPolicy", env, seed=config.seed, device=config.device, verbose=1 if config.verbose >= 2 else 0,
        **demo_hyperparameters(config.timesteps, config.env_id),
    )
    model.learn(config.timesteps, callback=callback, progress_bar=config.progress_bar)
    model.save(out / "final_model")
    env.close()
    best = out / "best_model.zip"
    return model, callback, best


def read_monitor(path: str | Path) -> dict[str, np.ndarray]:
    """Training episodes from an SB3 Monitor CSV.

    :param path: the ``*.monitor.csv`` file
    :return: ``r`` (episode returns), ``l`` (lengths, steps), ``t`` (wall seconds since the start),
        ``timesteps`` (cumulative steps at each episode's end), each shape (n_episodes,)
    """
    with open(path, encoding="utf-8") as f:
        first = f.readline()
        if not first.startswith("#"):
            raise ValueError(f"{path} is not an SB3 monitor file (no '#' header line)")
        rows = list(csv.DictReader(f))
    r = np.array([float(row["r"]) for row in rows])
    lengths = np.array([int(row["l"]) for row in rows])
    t = np.array([float(row["t"]) for row in rows])
    return {"r": r, "l": lengths, "t": t, "timesteps": np.cumsum(lengths)}


# -- figures --------------------------------------------------------------------------------------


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
) -> Path:
    """Each policy's path over the scenario's truth (last frame), one panel per policy.

    :param scenario: the test scenario
    :param tracks: policy name -> its samples (SAMPLE_DTYPE, (21,))
    :param rmse: policy name -> its analysis RMSE on the scenario, K
    :param barrier: blocked cells, bool (ny, nx)
    :param path: PNG file to write
    """
    from sb3_ocean.envs.rendering import plot_survey

    fig = _figure(4.2 * len(tracks), 3.8)
    axes = np.atleast_1d(fig.subplots(1, len(tracks)))
    for ax, (name, t) in zip(axes, tracks.items(), strict=True):
        plot_survey(scenario, t, ax, barrier=barrier, colorbar=ax is axes[-1],
                    title=f"{COLUMN_LABELS.get(name, name)}: analysis RMSE {rmse[name]:.4f} K")
        ax.title.set_fontsize(9)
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
    ax1.set_xticks(range(len(names)), [COLUMN_LABELS.get(n, n) for n in names])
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


# -- the run --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class DemoResult:
    """What :func:`run_demo` measured and wrote.

    :param config: the configuration run
    :param evaluations: policy name (``"d3rqn"``, then the baselines) -> test evaluation
    :param comparisons: D3RQN vs each baseline, in the order of ``config.baselines``
    :param table: the paper-style table of the test evaluation
    :param model_path: the model evaluated (best on validation, or the final one)
    :param timings: phase -> ``{"wall_s", "cpu_s"}``: ``training``, ``evaluation``, ``figures``, ``total``
    :param files: name -> path of every file written
    """

    config: DemoConfig
    evaluations: Mapping[str, AssimilationEvaluation]
    comparisons: tuple[Comparison, ...]
    table: PaperTable
    model_path: Path
    timings: Mapping[str, Mapping[str, float]]
    files: Mapping[str, Path] = field(default_factory=dict)

    @property
    def verdict(self) -> Comparison:
        """D3RQN vs random paths (the issue's question)."""
        return self.comparisons[0]


def _load(path: Path) -> Any:
    from sb3_ocean.experiments.grid import load_model

    return load_model("d3rqn", str(path))


def run_demo(config: DemoConfig) -> DemoResult:
    """Train, evaluate, compare and report (see the module docstring); every file lands in ``out_dir``.

    :param config: the demo configuration
    :return: the measurements and the files written
    """
    from sb3_ocean.envs.settings import barrier_mask

    out = Path(config.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    timings: dict[str, dict[str, float]] = {}
    wall0, cpu0 = time.perf_counter(), time.process_time()

    _say(config, f"[1/4] training D3RQN on {config.env_id} ({config.reward} reward) for "
                 f"{config.timesteps} steps")
    with _timed(timings, "training"):
        _, callback, best = train(config)
    model_path = best if best.is_file() else out / "final_model.zip"

    _say(config, f"[2/4] evaluating D3RQN and {', '.join(config.baselines)} on {config.n_eval_scenarios} "
                 "held-out scenarios (survey, assimilation, score)")
    with _timed(timings, "evaluation"):
        survey = callback.survey_config
        evaluator = AssimilationEvaluator(
            config=survey, n_scenarios=config.n_eval_scenarios, seed=config.seed
        )
        evaluations: dict[str, AssimilationEvaluation] = {}
        for name in ("d3rqn", *config.baselines):
            start = time.perf_counter()
            policy = _load(model_path) if name == "d3rqn" else name
            evaluations[name] = evaluator.evaluate(policy, keep_tracks=True)
            s = evaluations[name].summary["analysis_rmse"]
            _say(config, f"      {name:10s} analysis RMSE {s.mean:.5f} ± {s.sem:.5f} K "
                         f"({time.perf_counter() - start:.1f} s)")
        assert callback.evaluator is not None
        validation_random = callback.evaluator.evaluate("random")
        random_validation = validation_random.mean("analysis_rmse")
        validation_background = validation_random.mean("background_rmse")
        rmse = {n: [r.analysis_rmse for r in e.rows] for n, e in evaluations.items()}
        comparisons = tuple(compare("d3rqn", b, rmse["d3rqn"], rmse[b]) for b in config.baselines)
        table = build_tables(
            [TableEntry(config.table_row, survey.season, n, e.summary) for n, e in evaluations.items()],
            columns=list(evaluations),
        )[survey.season]

    _say(config, "[3/4] figures")
    files: dict[str, Path] = {}
    with _timed(timings, "figures"):
        monitor = read_monitor(out / "train.monitor.csv")
        evals = np.load(out / "eval" / "evaluations.npz")
        files["training.png"] = plot_training(
            monitor, evals["timesteps"], evals["analysis_rmse"], random_validation, validation_background,
            out / "training.png", reward=config.reward,
        )
        scenario = evaluator.scenarios[0]
        barrier = scenario.barrier | barrier_mask(survey, scenario.grid)
        tracks = {n: e.tracks[0] for n, e in evaluations.items() if e.tracks is not None}
        first = {n: e.rows[0].analysis_rmse for n, e in evaluations.items()}
        files["paths.png"] = plot_paths(scenario, tracks, first, barrier, out / "paths.png")
        files["survey.png"] = plot_paths(scenario, {"d3rqn": tracks["d3rqn"]}, first, barrier,
                                         out / "survey.png")
        files["rmse.png"] = plot_rmse(
            {n: e.summary["analysis_rmse"] for n, e in evaluations.items()}, comparisons,
            evaluations["d3rqn"].mean("background_rmse"), out / "rmse.png",
        )
    timings["total"] = {"wall_s": time.perf_counter() - wall0, "cpu_s": time.process_time() - cpu0}

    result = DemoResult(config, evaluations, comparisons, table, model_path, timings, files)
    _say(config, "[4/4] summary")
    files["results.json"] = _write_json(result, evals, monitor, random_validation, out / "results.json")
    files["summary.md"] = out / "summary.md"
    files["summary.md"].write_text(summary_markdown(result), encoding="utf-8")
    files["table.md"], files["table.csv"] = out / "table.md", out / "table.csv"
    files["table.md"].write_text(table.to_markdown(), encoding="utf-8")
    files["table.csv"].write_text(table.to_csv(), encoding="utf-8")
    return result


def _hyperparameters_json(kwargs: Mapping[str, Any]) -> dict[str, Any]:
    # The optimizer by class name and its arguments, in place of the (unserialisable) policy_kwargs.
    policy_kwargs = kwargs.get("policy_kwargs", {})
    optimizer = policy_kwargs.get("optimizer_class")
    return {k: v for k, v in kwargs.items() if k != "policy_kwargs"} | {
        "optimizer": "default" if optimizer is None else optimizer.__name__,
        **policy_kwargs.get("optimizer_kwargs", {}),
    }


def _write_json(
    result: DemoResult, evals: Any, monitor: Mapping[str, np.ndarray], random_validation: float, path: Path
) -> Path:
    config = result.config
    data = {
        "format": RESULTS_FORMAT,
        "config": asdict(config),
        "hyperparameters": _hyperparameters_json(demo_hyperparameters(config.timesteps, config.env_id)),
        "model_evaluated": str(result.model_path),
        "timings": result.timings,
        "test": {
            "scenarios": config.n_eval_scenarios,
            "policies": {
                name: {
                    "summary": {m: asdict(e.summary[m]) for m in METRICS},
                    "analysis_rmse": [r.analysis_rmse for r in e.rows],
                    "background_rmse": [r.background_rmse for r in e.rows],
                }
                for name, e in result.evaluations.items()
            },
        },
        "comparisons": [c.to_json() for c in result.comparisons],
        "verdict": result.verdict.verdict,
        "verdict_line": result.verdict.line(),
        "validation": {
            "start_index": VALIDATION_START,
            "timesteps": [int(t) for t in evals["timesteps"]],
            "analysis_rmse": np.asarray(evals["analysis_rmse"]).tolist(),
            "random_analysis_rmse": random_validation,
        },
        "training": {
            "episodes": len(monitor["r"]),
            "last_100_mean_return": float(monitor["r"][-100:].mean()) if len(monitor["r"]) else None,
        },
        "files": {k: str(v) for k, v in result.files.items()},
    }
    path.write_text(json.dumps(data, indent=1), encoding="utf-8")
    return path


#: Columns of :func:`metrics_markdown`: metric, heading, decimals.
METRIC_COLUMNS: tuple[tuple[str, str, int], ...] = (
    ("analysis_rmse", "analysis RMSE (K)", 5),
    ("reduction_percent", "reduction (%)", 2),
    ("analysis_rmse_last", "last-frame RMSE (K)", 5),
    ("dfs", "DFS", 2),
    ("illegal_moves", "refused moves", 2),
    ("episode_return", "return", 1),
)


def metrics_markdown(evaluations: Mapping[str, AssimilationEvaluation]) -> str:
    """Per policy, the means (± standard error) of the main metrics, as a Markdown table.

    :param evaluations: policy name -> its test evaluation
    """
    head = "| policy | " + " | ".join(h for _, h, _ in METRIC_COLUMNS) + " |"
    lines = [head, "|---|" + "---:|" * len(METRIC_COLUMNS)]
    for name, e in evaluations.items():
        cells = [f"{e.summary[m].mean:.{d}f} ± {e.summary[m].sem:.{d}f}" for m, _, d in METRIC_COLUMNS]
        lines.append(f"| {COLUMN_LABELS.get(name, name)} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def summary_markdown(result: DemoResult) -> str:
    """The run as Markdown: setup, the paper-style table, the paired comparisons, the verdict, timings.

    :param result: the demo's result
    """
    c = result.config
    t = result.timings
    lines = [
        f"# sb3-ocean demo: D3RQN on {c.env_id}",
        "",
        f"D3RQN trained {c.timesteps} steps with the `{c.reward}` reward (seed {c.seed}); model evaluated: "
        f"`{result.model_path.name}`. Test: {c.n_eval_scenarios} held-out scenarios of the evaluation "
        "stream.",
        "",
        result.table.to_markdown(),
        metrics_markdown(result.evaluations),
        "Paired differences (D3RQN minus baseline, same scenarios and sensor noise):",
        "",
        *[f"- {cmp.line()}" for cmp in result.comparisons],
        "",
        f"**Verdict:** {result.verdict.line()}",
        "",
        "Time (wall / CPU, s): " + ", ".join(
            f"{phase} {v['wall_s']:.1f} / {v['cpu_s']:.1f}" for phase, v in t.items()),
        "",
        *[f"![{name}]({name})" for name in FIGURES],
        "",
    ]
    return "\n".join(lines)
