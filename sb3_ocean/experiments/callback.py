"""`AssimilationEvalCallback`: SB3's EvalCallback, scored by the assimilation of the eval surveys.

It lives here rather than in ``sb3_ocean/common/callbacks.py`` while that file is being written by the
zoo/CLI work; it is meant to move there (or be re-exported from there) unchanged.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.callbacks import BaseCallback, EvalCallback
from stable_baselines3.common.logger import Figure
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv

from sb3_ocean.assimilation import AssimilationConfig
from sb3_ocean.envs.config import SurveyConfig
from sb3_ocean.envs.settings import barrier_mask
from sb3_ocean.experiments.evaluation import AssimilationEvaluation, AssimilationEvaluator
from sb3_ocean.ocean.scenario import Scenario

#: Scalars logged at every evaluation (besides SB3's ``eval/mean_reward`` and ``eval/mean_ep_length``).
LOGGED_METRICS: dict[str, str] = {
    "eval/analysis_rmse": "analysis_rmse",
    "eval/background_rmse": "background_rmse",
    "eval/rmse_reduction": "reduction_percent",
    "eval/trace_ratio": "trace_ratio",
    "eval/dfs": "dfs",
    "eval/illegal_moves": "illegal_moves",
    "eval/collisions": "collisions",
}
#: TensorBoard only: figures are not written to stdout, text logs, JSON or CSV.
FIGURE_EXCLUDE = ("stdout", "log", "json", "csv")


def survey_config_of(env: Any) -> SurveyConfig:
    """The :class:`SurveyConfig` of a survey env, a wrapped one, or a VecEnv of single-vessel envs.

    :param env: a ``USVSamplingEnv``/``USVFleetEnv`` (possibly wrapped) or an SB3 VecEnv of them
    :raises ValueError: the config cannot be read from ``env`` (then pass ``config=`` explicitly)
    """
    candidate: Any = None
    if isinstance(env, VecEnv):
        try:
            candidate = env.get_attr("config", [0])[0]
        except (AttributeError, TypeError):  # SuperSuit's fleet VecEnv has no per-slot get_attr
            candidate = None
    else:
        candidate = getattr(getattr(env, "unwrapped", env), "config", None)
    if not isinstance(candidate, SurveyConfig):
        raise ValueError(
            f"eval_env: cannot read a SurveyConfig from {type(env).__name__}; pass config= explicitly"
        )
    return candidate


class AssimilationEvalCallback(EvalCallback):
    """Evaluate the model on held-out scenarios every ``eval_freq`` calls, scored by assimilation.

    At each evaluation the model surveys every evaluation scenario (deterministic by default; the
    same scenarios and per-scenario seeds every time, so evaluations are comparable), the surveys are
    assimilated, and the logger gets ``eval/analysis_rmse``, ``eval/background_rmse``,
    ``eval/rmse_reduction`` (percent), ``eval/trace_ratio``, ``eval/dfs``, ``eval/illegal_moves``,
    ``eval/collisions`` (means over scenarios), SB3's ``eval/mean_reward`` and ``eval/mean_ep_length``,
    and, when ``plot_paths``, the figure ``eval/paths`` of the first scenario's paths over its truth
    (TensorBoard only). The best model is the one with the lowest mean analysis RMSE; it is saved as
    ``best_model.zip`` in ``best_model_save_path`` and triggers ``callback_on_new_best``.

    As in SB3's EvalCallback, ``eval_freq`` counts calls, one per ``env.step`` of the training VecEnv:
    with ``n_envs`` slots (a fleet VecEnv has ``n_vessels * n_envs``) that is ``eval_freq * n_envs``
    timesteps, so pass ``max(eval_freq // n_envs, 1)`` to evaluate every ``eval_freq`` timesteps.

    The episodes run on the callback's own survey env built from ``config`` (read from ``eval_env``
    when not given) over the evaluation scenarios, not on ``eval_env`` itself: ``eval_env`` only says
    which survey to evaluate (and is what SB3's parent class keeps). A ``VecNormalize`` on the
    training env is applied to the observations before ``predict``.

    :param eval_env: a survey env or VecEnv describing the survey; None: built from ``config``
    :param config: the survey configuration (required when ``eval_env`` is None or a fleet VecEnv)
    :param scenarios: explicit evaluation scenarios, or None for the ``"eval"`` seed stream
    :param season: season of generated scenarios, default the config's
    :param n_eval_scenarios: generated evaluation scenarios, > 0
    :param assimilation: the analysis error model, default ``AssimilationConfig()``
    :param eval_freq: evaluate every ``eval_freq`` callback calls (``env.step`` calls); <= 0 never
    :param log_path: folder for ``evaluations.npz`` (SB3's arrays plus ``analysis_rmse`` and
        ``background_rmse``, (n_evaluations, n_scenarios), K)
    :param best_model_save_path: folder for ``best_model.zip``
    :param deterministic: deterministic actions in evaluation
    :param seed: evaluation seed (per-scenario reset seeds derive from it)
    :param plot_paths: log the ``eval/paths`` figure
    :param callback_on_new_best: called when the mean analysis RMSE reaches a new minimum
    :param callback_after_eval: called after every evaluation
    :param verbose: 0 silent, 1 one line per evaluation
    """

    def __init__(
        self,
        eval_env: gym.Env | VecEnv | None = None,
        *,
        config: SurveyConfig | None = None,
        scenarios: Sequence[Scenario] | None = None,
        season: str | None = None,
        n_eval_scenarios: int = 10,
        assimilation: AssimilationConfig | None = None,
        eval_freq: int = 10_000,
        log_path: str | None = None,
        best_model_save_path: str | None = None,
        deterministic: bool = True,
        seed: int = 0,
        plot_paths: bool = True,
        callback_on_new_best: BaseCallback | None = None,
        callback_after_eval: BaseCallback | None = None,
        verbose: int = 1,
    ) -> None:
        if config is None:
            if eval_env is None:
                raise ValueError("AssimilationEvalCallback needs eval_env or config")
            config = survey_config_of(eval_env)
        elif not isinstance(config, SurveyConfig):
            raise ValueError(f"config must be a SurveyConfig, got {type(config).__name__}")
        n = n_eval_scenarios
        if isinstance(n, bool) or not isinstance(n, int) or n <= 0:
            raise ValueError(f"n_eval_scenarios must be a positive integer, got {n_eval_scenarios!r}")
        if isinstance(eval_freq, bool) or not isinstance(eval_freq, int):
            raise ValueError(f"eval_freq must be an integer, got {eval_freq!r}")
        if eval_env is None:
            from sb3_ocean.envs.usv_env import USVSamplingEnv

            if config.n_vessels == 1:
                eval_env = DummyVecEnv([lambda: USVSamplingEnv(config.replace(split="eval"))])
            else:
                from sb3_ocean.common.vec_env import make_fleet_vec_env

                eval_env = make_fleet_vec_env(config.n_vessels, config.replace(split="eval"))
        n_scenarios = len(scenarios) if scenarios is not None else n_eval_scenarios
        super().__init__(
            eval_env,
            callback_on_new_best=callback_on_new_best,
            callback_after_eval=callback_after_eval,
            n_eval_episodes=n_scenarios,
            eval_freq=eval_freq,
            log_path=log_path,
            best_model_save_path=best_model_save_path,
            deterministic=deterministic,
            render=False,
            verbose=verbose,
            warn=False,
        )
        self.survey_config = config
        self.plot_paths = plot_paths
        self._evaluator_args: dict[str, Any] = dict(
            scenarios=scenarios,
            config=config,
            season=season,
            n_scenarios=n_eval_scenarios,
            assimilation=assimilation,
            seed=seed,
        )
        self.evaluator: AssimilationEvaluator | None = None
        self.best_analysis_rmse = np.inf
        self.last_analysis_rmse = np.inf
        self.last_evaluation: AssimilationEvaluation | None = None
        self.evaluations_analysis_rmse: list[list[float]] = []
        self.evaluations_background_rmse: list[list[float]] = []

    def _init_callback(self) -> None:
        super()._init_callback()
        if self.evaluator is None:
            # Generated (and preprocessed) once; every evaluation reuses the same scenarios.
            self.evaluator = AssimilationEvaluator(**self._evaluator_args)

    def _policy(self) -> Any:
        vec_normalize = self.model.get_vec_normalize_env()
        if vec_normalize is None:
            return self.model
        return _NormalizedPolicy(self.model, vec_normalize)

    def _path_figure(self, evaluation: AssimilationEvaluation) -> Any:
        # A bare Agg figure (no pyplot state): safe in workers and closed by the TensorBoard writer.
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure as MplFigure

        from sb3_ocean.envs.rendering import plot_survey

        assert self.evaluator is not None and evaluation.tracks is not None
        fig = MplFigure(figsize=(5.5, 4.5), dpi=80)
        FigureCanvasAgg(fig)
        ax = fig.add_subplot(1, 1, 1)
        row = evaluation.rows[0]
        scenario = self.evaluator.scenarios[row.scenario_index]
        barrier = scenario.barrier | barrier_mask(self.evaluator.config, scenario.grid)
        plot_survey(
            scenario,
            evaluation.tracks[0],
            ax,
            barrier=barrier,
            title=(
                f"step {self.num_timesteps}: analysis RMSE {row.analysis_rmse:.4f} K "
                f"(background {row.background_rmse:.4f} K)"
            ),
        )
        return fig

    def _on_step(self) -> bool:
        if not (self.eval_freq > 0 and self.n_calls % self.eval_freq == 0):
            return True
        assert self.evaluator is not None
        evaluation = self.evaluator.evaluate(
            self._policy(), deterministic=self.deterministic, keep_tracks=self.plot_paths
        )
        self.last_evaluation = evaluation
        rewards = [r.episode_return for r in evaluation.rows]
        lengths = [r.n_samples // r.n_vessels - 1 for r in evaluation.rows]
        if self.log_path is not None:
            self.evaluations_timesteps.append(self.num_timesteps)
            self.evaluations_results.append(rewards)
            self.evaluations_length.append(lengths)
            self.evaluations_analysis_rmse.append([r.analysis_rmse for r in evaluation.rows])
            self.evaluations_background_rmse.append([r.background_rmse for r in evaluation.rows])
            np.savez(
                self.log_path,
                timesteps=self.evaluations_timesteps,
                results=self.evaluations_results,
                ep_lengths=self.evaluations_length,
                analysis_rmse=self.evaluations_analysis_rmse,
                background_rmse=self.evaluations_background_rmse,
            )
        mean_reward = float(np.mean(rewards))
        self.last_mean_reward = mean_reward
        self.best_mean_reward = max(self.best_mean_reward, mean_reward)
        analysis_rmse = evaluation.mean("analysis_rmse")
        self.last_analysis_rmse = analysis_rmse
        if self.verbose >= 1:
            print(
                f"Eval num_timesteps={self.num_timesteps}, analysis RMSE {analysis_rmse:.5f} K "
                f"(background {evaluation.mean('background_rmse'):.5f} K, "
                f"{evaluation.mean('reduction_percent'):+.2f} %), episode_reward={mean_reward:.2f}"
            )
        self.logger.record("eval/mean_reward", mean_reward)
        self.logger.record("eval/mean_ep_length", float(np.mean(lengths)))
        for key, metric in LOGGED_METRICS.items():
            self.logger.record(key, evaluation.mean(metric))
        if self.plot_paths:
            self.logger.record("eval/paths", Figure(self._path_figure(evaluation), close=True),
                               exclude=FIGURE_EXCLUDE)
        self.logger.record("time/total_timesteps", self.num_timesteps, exclude="tensorboard")
        self.logger.dump(self.num_timesteps)

        continue_training = True
        if analysis_rmse < self.best_analysis_rmse:
            if self.verbose >= 1:
                print("New best analysis RMSE!")
            if self.best_model_save_path is not None:
                self.model.save(os.path.join(self.best_model_save_path, "best_model"))
            self.best_analysis_rmse = analysis_rmse
            if self.callback_on_new_best is not None:
                continue_training = self.callback_on_new_best.on_step()
        if self.callback is not None:
            continue_training = continue_training and self._on_event()
        return continue_training


class _NormalizedPolicy:
    """A model whose observations go through the training env's VecNormalize first."""

    def __init__(self, model: Any, vec_normalize: Any) -> None:
        self.model = model
        self.vec_normalize = vec_normalize

    def predict(
        self, observation: Any, state: Any = None, episode_start: Any = None, deterministic: bool = False
    ) -> tuple[np.ndarray, Any]:
        return self.model.predict(  # type: ignore[no-any-return]
            self.vec_normalize.normalize_obs(observation),
            state=state,
            episode_start=episode_start,
            deterministic=deterministic,
        )
