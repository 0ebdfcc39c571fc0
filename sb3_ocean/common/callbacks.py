"""Training callbacks (SB3's file name for them).

Sections, one concern each:

- **Checkpoint and resume**: :class:`ResumableCheckpointCallback` writes crash-safe checkpoints (model,
  replay buffer, ``VecNormalize`` statistics, paired by step count, a marker written last);
  :class:`Checkpoint` reads them back and :func:`load_checkpoint` rebuilds the model to continue with
  ``learn(checkpoint.remaining_timesteps, reset_num_timesteps=False)``.
- **Hyperparameters in TensorBoard**: :class:`HParamCallback`.
- **Assimilation evaluation**: :class:`AssimilationEvalCallback`, an ``EvalCallback`` that scores the
  evaluation surveys by assimilating them and keeps the best model by analysis RMSE.
"""

from __future__ import annotations

import json
import os
import re
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.callbacks import BaseCallback, EvalCallback
from stable_baselines3.common.logger import Figure, HParam
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv, VecNormalize

from sb3_ocean.assimilation import AssimilationConfig
from sb3_ocean.common.utils import (
    atomic_save,
    atomic_save_replay_buffer,
    atomic_write_json,
    remove_stale_temp_files,
)
from sb3_ocean.envs.config import SurveyConfig
from sb3_ocean.envs.settings import barrier_mask
from sb3_ocean.evaluation import AssimilationEvaluation, AssimilationEvaluator
from sb3_ocean.ocean.scenario import Scenario

# ---------------------------------------------------------------------------------------------------
# Checkpoint and resume
# ---------------------------------------------------------------------------------------------------

#: Name of the marker file that names the newest complete checkpoint of a folder.
LATEST_MARKER = "latest_checkpoint.json"
#: Version of the marker layout, bumped on incompatible changes.
MARKER_VERSION = 1


@dataclass(frozen=True)
class Checkpoint:
    """One complete checkpoint, as recorded in a folder's :data:`LATEST_MARKER`.

    File fields are names relative to ``folder``; ``None`` where the part was not saved.

    :param folder: folder holding the checkpoint files and the marker
    :param algorithm: class name of the saved algorithm (e.g. ``"D3RQN"``)
    :param num_timesteps: environment steps done when saved (summed over env slots)
    :param total_timesteps: the run's target step count (``model._total_timesteps``)
    :param model_file: model zip
    :param replay_buffer_file: replay buffer pickle, paired with the model by step count
    :param vecnormalize_file: ``VecNormalize`` statistics pickle
    :param exploration_rate: epsilon of an epsilon-greedy algorithm when saved
    :param replay_buffer_transitions: transitions stored in the buffer when saved (all env slots)
    """

    folder: Path
    algorithm: str
    num_timesteps: int
    total_timesteps: int
    model_file: str
    replay_buffer_file: str | None = None
    vecnormalize_file: str | None = None
    exploration_rate: float | None = None
    replay_buffer_transitions: int | None = None

    def __post_init__(self) -> None:
        if self.num_timesteps < 0:
            raise ValueError(f"num_timesteps must be >= 0, got {self.num_timesteps}")
        if self.total_timesteps < 0:
            raise ValueError(f"total_timesteps must be >= 0, got {self.total_timesteps}")
        for name in ("model_file", "replay_buffer_file", "vecnormalize_file"):
            value = getattr(self, name)
            if value is not None and (Path(value).name != value or not value):
                raise ValueError(
                    f"{name} must be a bare file name inside the checkpoint folder, got {value!r}"
                )

    @property
    def model_path(self) -> Path:
        """Absolute path of the model zip."""
        return self.folder / self.model_file

    @property
    def replay_buffer_path(self) -> Path | None:
        """Path of the replay buffer pickle, or ``None`` if none was saved."""
        return None if self.replay_buffer_file is None else self.folder / self.replay_buffer_file

    @property
    def vecnormalize_path(self) -> Path | None:
        """Path of the ``VecNormalize`` statistics, or ``None`` if none were saved."""
        return None if self.vecnormalize_file is None else self.folder / self.vecnormalize_file

    @property
    def remaining_timesteps(self) -> int:
        """Steps still to do to reach ``total_timesteps`` (0 when the run had finished)."""
        return max(self.total_timesteps - self.num_timesteps, 0)

    def to_json(self) -> dict[str, Any]:
        """The marker content (``folder`` is implied by where the marker lies)."""
        data = asdict(self)
        del data["folder"]
        data["version"] = MARKER_VERSION
        return data

    @classmethod
    def latest(cls, folder: str | Path) -> Checkpoint | None:
        """The newest complete checkpoint of ``folder``, or ``None`` if it has none.

        :param folder: a checkpoint folder (a run folder of ``sb3-ocean train``)
        :return: the checkpoint named by the marker
        :raises ValueError: if the marker is unreadable or names files that are missing
        """
        folder = Path(folder)
        marker = folder / LATEST_MARKER
        if not marker.is_file():
            return None
        try:
            data = json.loads(marker.read_text(encoding="utf-8"))
        except (OSError, json.JSONDecodeError) as error:
            raise ValueError(f"checkpoint marker {marker} is unreadable: {error}") from error
        if not isinstance(data, dict) or data.pop("version", None) != MARKER_VERSION:
            raise ValueError(f"checkpoint marker {marker} is not a version-{MARKER_VERSION} sb3-ocean marker")
        try:
            checkpoint = cls(folder=folder, **data)
        except TypeError as error:
            raise ValueError(f"checkpoint marker {marker} has unexpected fields: {error}") from error
        for path in (checkpoint.model_path, checkpoint.replay_buffer_path, checkpoint.vecnormalize_path):
            if path is not None and not path.is_file():
                raise ValueError(f"checkpoint marker {marker} names {path.name}, which is missing")
        return checkpoint


def mark_last_transitions_truncated(replay_buffer: ReplayBuffer) -> None:
    """Close the episode each env slot was in when a checkpoint was taken.

    Resuming resets the environments (their state is not saved), so the newest stored transition of
    every slot is followed by the first step of a *new* episode. Marking it as a time-limit
    truncation keeps bootstrapping correct (``dones * (1 - timeouts)`` is 0, as for a time limit) and
    stops sequence buffers from joining two episodes into one window. With
    ``optimize_memory_usage`` the next observation of that transition is about to be overwritten, so
    SB3's own remedy (a termination, see its issue #46) is used instead.

    :param replay_buffer: buffer loaded from a checkpoint; modified in place
    """
    if replay_buffer.size() == 0:
        return
    last = (replay_buffer.pos - 1) % replay_buffer.buffer_size
    replay_buffer.dones[last] = 1.0
    if not replay_buffer.optimize_memory_usage and replay_buffer.handle_timeout_termination:
        replay_buffer.timeouts[last] = 1.0


def load_checkpoint(
    algorithm_class: type[BaseAlgorithm],
    checkpoint: Checkpoint,
    env: VecEnv,
    **load_kwargs: Any,
) -> BaseAlgorithm:
    """Rebuild a model from ``checkpoint`` so that training continues where it stopped.

    Step count, schedule progress (hence the exploration rate and learning-rate schedule), update
    counters and optimizer state come from the model zip; the replay buffer from its paired pickle,
    with the interrupted episodes closed (:func:`mark_last_transitions_truncated`). ``env`` must
    already carry the checkpoint's ``VecNormalize`` statistics if the run used them. Continue with
    ``model.learn(checkpoint.remaining_timesteps, reset_num_timesteps=False)``.

    :param algorithm_class: the class that saved the checkpoint (``checkpoint.algorithm`` names it)
    :param checkpoint: what to load (:meth:`Checkpoint.latest`)
    :param env: the training environment, built as for the original run
    :param load_kwargs: passed to ``algorithm_class.load`` (``device``, ``tensorboard_log``, ...)
    :return: the model, ready to ``learn``
    :raises ValueError: if the checkpoint was written by another algorithm
    """
    if algorithm_class.__name__ != checkpoint.algorithm:
        raise ValueError(
            f"checkpoint in {checkpoint.folder} was written by {checkpoint.algorithm}, "
            f"not {algorithm_class.__name__}: pass the same --algo as the interrupted run"
        )
    remove_stale_temp_files(checkpoint.folder)
    model = algorithm_class.load(checkpoint.model_path, env=env, **load_kwargs)
    buffer_path = checkpoint.replay_buffer_path
    if buffer_path is not None and isinstance(model, OffPolicyAlgorithm):
        model.load_replay_buffer(buffer_path)
        assert model.replay_buffer is not None
        mark_last_transitions_truncated(model.replay_buffer)
    return model


class ResumableCheckpointCallback(BaseCallback):
    """Save crash-safe checkpoints every ``save_freq`` environment steps and at the end of training.

    Each checkpoint is ``<prefix>_<steps>_steps.zip`` (the model; the names rl_zoo3's enjoy
    ``--load-checkpoint`` looks for), ``<prefix>_replay_buffer_<steps>_steps.pkl`` and
    ``<prefix>_vecnormalize_<steps>_steps.pkl`` when they apply, every file written atomically
    (:mod:`sb3_ocean.common.utils`), then :data:`LATEST_MARKER` naming them, written last. A kill at
    any moment therefore leaves the previous checkpoint intact and named by the marker.

    The save happens at the start of the rollout that follows the step crossing a multiple of
    ``save_freq``: there the previous rollout's transitions are all stored and its gradient steps
    done, so the saved state is exactly a state the learning loop passes through and resuming
    replays nothing and skips nothing. (SB3's ``CheckpointCallback`` saves inside ``on_step``,
    before the current transition is stored.) The recorded step count is therefore the first rollout
    boundary at or after the multiple, e.g. 1000 or 1004 with ``train_freq=4`` and 2 env slots.

    :param save_path: folder for the checkpoint files and the marker (created if missing)
    :param save_freq: interval between checkpoints, in environment steps summed over env slots (> 0)
    :param name_prefix: file name prefix (letters, digits, ``_`` and ``-``)
    :param keep_last: number of newest checkpoints kept on disk (>= 1); older ones are deleted
        after the marker moved on
    :param save_replay_buffer: also save the replay buffer (off-policy algorithms; needed to resume
        with the same buffer)
    :param save_vecnormalize: also save ``VecNormalize`` statistics when the env has them
    :param verbose: 1 prints a line per checkpoint
    """

    def __init__(
        self,
        save_path: str | Path,
        save_freq: int,
        name_prefix: str = "rl_model",
        keep_last: int = 2,
        save_replay_buffer: bool = True,
        save_vecnormalize: bool = True,
        verbose: int = 0,
    ) -> None:
        super().__init__(verbose)
        if save_freq <= 0:
            raise ValueError(f"save_freq must be a positive number of environment steps, got {save_freq}")
        if keep_last < 1:
            raise ValueError(
                f"keep_last must be >= 1 (the newest checkpoint is always kept), got {keep_last}"
            )
        if not re.fullmatch(r"[A-Za-z0-9_-]+", name_prefix):
            raise ValueError(f"name_prefix may hold letters, digits, '_' and '-' only, got {name_prefix!r}")
        self.save_path = Path(save_path)
        self.save_freq = save_freq
        self.name_prefix = name_prefix
        self.keep_last = keep_last
        self.save_replay_buffer = save_replay_buffer
        self.save_vecnormalize = save_vecnormalize
        self._next_save = save_freq
        self._save_pending = False
        self._last_saved: int | None = None
        self.saved: list[Checkpoint] = []

    def _init_callback(self) -> None:
        self.save_path.mkdir(parents=True, exist_ok=True)
        # A resumed run continues on the same grid of multiples of save_freq.
        self._next_save = (self.model.num_timesteps // self.save_freq + 1) * self.save_freq
        self._last_saved = self.model.num_timesteps if self.model.num_timesteps > 0 else None

    def _on_step(self) -> bool:
        if self.num_timesteps >= self._next_save:
            self._save_pending = True
        return True

    def _on_rollout_start(self) -> None:
        if self._save_pending:
            self.save()

    def _on_training_end(self) -> None:
        if self._last_saved != self.model.num_timesteps:
            self.save()

    def _file(self, part: str, steps: int, suffix: str) -> str:
        middle = f"_{part}" if part else ""
        return f"{self.name_prefix}{middle}_{steps}_steps.{suffix}"

    def save(self) -> Checkpoint:
        """Write a checkpoint of the current model now and move the marker to it.

        :return: the checkpoint written
        """
        model = self.model
        steps = model.num_timesteps
        model_file = self._file("", steps, "zip")
        atomic_save(model, self.save_path / model_file)

        buffer_file = None
        transitions = None
        if (
            self.save_replay_buffer
            and isinstance(model, OffPolicyAlgorithm)
            and model.replay_buffer is not None
        ):
            buffer_file = self._file("replay_buffer", steps, "pkl")
            atomic_save_replay_buffer(model, self.save_path / buffer_file)
            transitions = model.replay_buffer.size() * model.replay_buffer.n_envs

        vecnormalize_file = None
        vec_normalize = model.get_vec_normalize_env()
        if self.save_vecnormalize and isinstance(vec_normalize, VecNormalize):
            vecnormalize_file = self._file("vecnormalize", steps, "pkl")
            atomic_save(vec_normalize, self.save_path / vecnormalize_file)

        exploration = getattr(model, "exploration_rate", None)
        checkpoint = Checkpoint(
            folder=self.save_path,
            algorithm=type(model).__name__,
            num_timesteps=steps,
            total_timesteps=int(model._total_timesteps),
            model_file=model_file,
            replay_buffer_file=buffer_file,
            vecnormalize_file=vecnormalize_file,
            exploration_rate=None if exploration is None else float(exploration),
            replay_buffer_transitions=transitions,
        )
        # The marker goes last: until it is replaced, it names the previous complete checkpoint.
        atomic_write_json(self.save_path / LATEST_MARKER, checkpoint.to_json())
        self.saved.append(checkpoint)
        self._last_saved = steps
        self._save_pending = False
        self._next_save = (steps // self.save_freq + 1) * self.save_freq
        self._prune()
        if self.verbose >= 1:
            print(f"Checkpoint at {steps} steps: {self.save_path / model_file}")
        return checkpoint

    def _prune(self) -> None:
        pattern = re.compile(
            rf"{re.escape(self.name_prefix)}(?:_replay_buffer|_vecnormalize)?_(\d+)_steps\.(?:zip|pkl)"
        )
        by_step: dict[int, list[Path]] = {}
        for path in self.save_path.iterdir():
            match = pattern.fullmatch(path.name)
            if match:
                by_step.setdefault(int(match.group(1)), []).append(path)
        for step in sorted(by_step)[: -self.keep_last]:
            for path in by_step[step]:
                path.unlink(missing_ok=True)


# ---------------------------------------------------------------------------------------------------
# Hyperparameters in TensorBoard
# ---------------------------------------------------------------------------------------------------

#: Metrics the TensorBoard HPARAMS tab shows beside each run's hyperparameters. A metric appears
#: there once a scalar of that name was logged (``eval/*`` only with an evaluation callback).
DEFAULT_HPARAM_METRICS: tuple[str, ...] = (
    "rollout/ep_rew_mean",
    "rollout/ep_len_mean",
    "train/loss",
    "eval/mean_reward",
    "eval/analysis_rmse",
    "eval/rmse_reduction",
)

# Algorithm attributes recorded when present (DQN family, recurrent extras, generic SB3).
_ALGORITHM_HPARAMS = (
    "learning_rate",
    "gamma",
    "batch_size",
    "buffer_size",
    "learning_starts",
    "tau",
    "train_freq",
    "gradient_steps",
    "target_update_interval",
    "exploration_initial_eps",
    "exploration_final_eps",
    "exploration_fraction",
    "max_grad_norm",
    "n_steps",
    "window_length",
    "sequence_length",
    "double_q",
    "n_envs",
    "seed",
)
# Policy attributes recorded when present.
_POLICY_HPARAMS = ("net_arch", "dueling", "lstm_hidden_size", "n_lstm_layers", "bidirectional")


def _hparam_value(value: Any) -> bool | str | float | None:
    # TensorBoard's hparams plugin takes bool, str and numbers only.
    if value is None or isinstance(value, (bool, str)):
        return value
    if isinstance(value, (int, float, np.integer, np.floating)):
        return float(value) if isinstance(value, (float, np.floating)) else int(value)
    if isinstance(value, type):
        return value.__name__
    return str(value)


def collect_hparams(model: BaseAlgorithm) -> dict[str, bool | str | float | None]:
    """The hyperparameters of ``model`` that :class:`HParamCallback` records.

    Algorithm name, policy class, optimizer (class and ``eps``), then every attribute of
    ``_ALGORITHM_HPARAMS`` / ``_POLICY_HPARAMS`` the model or its policy has. The learning rate is the
    schedule's value at the start of training, ``train_freq`` is written as e.g. ``"4 step"``.

    :param model: an SB3 algorithm after ``_setup_model``
    :return: name -> bool, str, int or float
    """
    hparams: dict[str, bool | str | float | None] = {
        "algorithm": type(model).__name__,
        "policy": type(model.policy).__name__,
    }
    for name in _ALGORITHM_HPARAMS:
        if not hasattr(model, name):
            continue
        value = getattr(model, name)
        if name == "learning_rate":
            value = model.lr_schedule(1.0)
        elif name == "train_freq" and hasattr(value, "frequency"):
            value = f"{value.frequency} {value.unit.value}"
        hparams[name] = _hparam_value(value)
    policy = model.policy
    for name in _POLICY_HPARAMS:
        if hasattr(policy, name):
            hparams[f"policy/{name}"] = _hparam_value(getattr(policy, name))
    optimizer = getattr(policy, "optimizer", None)
    if optimizer is not None:
        hparams["optimizer"] = type(optimizer).__name__
        group = optimizer.param_groups[0]
        for key in ("eps", "alpha", "momentum", "weight_decay"):
            if key in group:
                hparams[f"optimizer/{key}"] = _hparam_value(group[key])
    return hparams


class HParamCallback(BaseCallback):
    """Record the run's hyperparameters for TensorBoard's HPARAMS tab at the start of training.

    Logs one :class:`stable_baselines3.common.logger.HParam` (TensorBoard output only) built by
    :func:`collect_hparams`, plus ``extra_hparams`` (e.g. the env setting), so runs can be compared
    by hyperparameter against the ``metrics``.

    :param extra_hparams: additional name -> value pairs (bool, str, int or float), e.g.
        ``{"env": "sb3_ocean/USVSampling-v0", "n_vessels": 2}``
    :param metrics: scalar tags to link with the hyperparameters (non-empty)
    :param verbose: verbosity (unused beyond SB3's convention)
    """

    def __init__(
        self,
        extra_hparams: Mapping[str, bool | str | float | None] | None = None,
        metrics: Sequence[str] = DEFAULT_HPARAM_METRICS,
        verbose: int = 0,
    ) -> None:
        super().__init__(verbose)
        if len(metrics) == 0:
            raise ValueError(
                "metrics must name at least one scalar tag (TensorBoard needs one to show hparams)"
            )
        extra = dict(extra_hparams or {})
        for key, value in extra.items():
            if not isinstance(value, (bool, str, int, float)) and value is not None:
                raise ValueError(
                    f"extra_hparams[{key!r}] must be a bool, str, int, float or None, "
                    f"got {type(value).__name__}"
                )
        self.extra_hparams = extra
        self.metrics = tuple(metrics)
        self.hparams: dict[str, bool | str | float | None] = {}

    def _on_training_start(self) -> None:
        self.hparams = {**collect_hparams(self.model), **self.extra_hparams}
        # The metric values are placeholders: TensorBoard links them to the scalars of the same tag.
        metric_dict = dict.fromkeys(self.metrics, 0.0)
        self.logger.record(
            "hparams",
            HParam(self.hparams, metric_dict),
            exclude=("stdout", "log", "json", "csv"),
        )

    def _on_step(self) -> bool:
        return True


# ---------------------------------------------------------------------------------------------------
# Assimilation evaluation
# ---------------------------------------------------------------------------------------------------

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
