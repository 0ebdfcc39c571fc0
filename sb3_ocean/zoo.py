"""rl_zoo3 glue: our algorithms, Optuna samplers, fleet settings, checkpoints and resume.

``sb3-ocean train|optimize|enjoy`` (:mod:`sb3_ocean.cli`) run rl_zoo3's own ``train()`` and ``enjoy()``
after :func:`register_algorithms` has put D3QN, DRQN and D3RQN into ``rl_zoo3.ALGOS`` (the dict that
train, the experiment manager and enjoy all read) and their samplers into
``rl_zoo3.hyperparams_opt.HYPERPARAMS_SAMPLER`` / ``HYPERPARAMS_CONVERTER``.

What rl_zoo3 cannot do by configuration is done by :class:`OceanExperimentManager`, a subclass of
its ``ExperimentManager`` that ``train()`` builds in place of the original while :func:`run_train`
runs (rl_zoo3 names the class in ``rl_zoo3.train``'s namespace; nothing else is patched):

- crash-safe checkpoints (``--save-freq``) with the replay buffer, and ``--resume`` continuing the
  step count, schedules and buffer (:mod:`sb3_ocean.common.callbacks`);
- the run's hyperparameters in TensorBoard (:class:`~sb3_ocean.common.callbacks.HParamCallback`);
- unknown hyperparameter names rejected with the allowed ones, instead of a ``TypeError`` deep in
  the algorithm constructor;
- fleet settings: env ids naming 2 or 5 vessels become one SB3 VecEnv with a slot per vessel;
- Optuna trials keep the configuration's ``policy_kwargs`` (optimizer!) under the sampled ones.
"""

from __future__ import annotations

import contextlib
import difflib
import functools
import inspect
import json
import os
import sys
import time
from collections import OrderedDict
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

import numpy as np
import optuna
from rl_zoo3.exp_manager import ExperimentManager
from rl_zoo3.hyperparams_opt import HYPERPARAMS_CONVERTER, HYPERPARAMS_SAMPLER, convert_offpolicy_params
from rl_zoo3.utils import ALGOS
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper, VecNormalize

from sb3_ocean.common.callbacks import (
    Checkpoint,
    HParamCallback,
    ResumableCheckpointCallback,
    load_checkpoint,
)
from sb3_ocean.common.utils import atomic_write
from sb3_ocean.registry import ALGORITHMS, PaperSetting, algorithm_class, fleet_settings

# ---------------------------------------------------------------------------------------------------
# Algorithms and their Optuna search spaces
# ---------------------------------------------------------------------------------------------------

#: rl_zoo3 name -> (module, class) of this package's algorithms, imported lazily.
OCEAN_ALGORITHMS: dict[str, tuple[str, str]] = {
    name: (spec.module, spec.class_name) for name, spec in ALGORITHMS.items() if spec.ours
}


def sample_d3qn_params(
    trial: optuna.Trial, n_actions: int, n_envs: int, additional_args: dict[str, Any]
) -> dict[str, Any]:
    """Optuna search space for D3QN (and DQN-like algorithms with soft target updates).

    rl_zoo3's DQN space, except that the target network follows the paper's soft (Polyak) update
    every step (``target_update_interval=1``) with ``tau`` searched on a log scale instead of a hard
    copy interval, and batches stay at 32-256 as in the paper's setting (64).

    :param trial: the Optuna trial
    :param n_actions: action dimension (unused: discrete actions)
    :param n_envs: number of env slots (unused)
    :param additional_args: rl_zoo3's extra sampler arguments (unused)
    :return: algorithm keyword arguments
    """
    del n_actions, n_envs, additional_args
    train_freq = trial.suggest_int("train_freq", 1, 10)
    sampled = {
        "one_minus_gamma": trial.suggest_float("one_minus_gamma", 1e-4, 0.03, log=True),
        "learning_rate": trial.suggest_float("learning_rate", 1e-5, 2e-3, log=True),
        "batch_size_pow": trial.suggest_int("batch_size_pow", 5, 8),
        "train_freq": train_freq,
        "subsample_steps": trial.suggest_int("subsample_steps", 1, min(train_freq, 8)),
        "exploration_fraction": trial.suggest_float("exploration_fraction", 0.0, 0.5),
        "exploration_final_eps": trial.suggest_float("exploration_final_eps", 0.0, 0.2),
        "tau": trial.suggest_float("tau", 1e-3, 0.1, log=True),
        "net_arch": trial.suggest_categorical("net_arch", ["small", "medium"]),
    }
    return convert_d3qn_params(sampled)


def convert_d3qn_params(sampled_params: dict[str, Any]) -> dict[str, Any]:
    """Turn sampled D3QN parameters into algorithm kwargs (also used by ``--trial-id``).

    :param sampled_params: the values :func:`sample_d3qn_params` suggested (trial.params)
    :return: algorithm keyword arguments
    """
    hyperparams = convert_offpolicy_params(sampled_params)
    hyperparams["target_update_interval"] = 1
    return hyperparams


def sample_drqn_params(
    trial: optuna.Trial, n_actions: int, n_envs: int, additional_args: dict[str, Any]
) -> dict[str, Any]:
    """Optuna search space for DRQN and D3RQN: the D3QN space plus window and LSTM size.

    The window is searched up to 21 observations, a whole survey episode.

    :param trial: the Optuna trial
    :param n_actions: action dimension (unused)
    :param n_envs: number of env slots (unused)
    :param additional_args: rl_zoo3's extra sampler arguments (unused)
    :return: algorithm keyword arguments
    """
    sampled: dict[str, Any] = {}
    base = sample_d3qn_params(trial, n_actions, n_envs, additional_args)
    sampled["window_length"] = trial.suggest_categorical("window_length", [4, 8, 16, 21])
    sampled["lstm_hidden_size"] = trial.suggest_categorical("lstm_hidden_size", [32, 64, 128])
    return _add_recurrent_params(base, sampled)


def convert_drqn_params(sampled_params: dict[str, Any]) -> dict[str, Any]:
    """Turn sampled DRQN/D3RQN parameters into algorithm kwargs (also used by ``--trial-id``).

    :param sampled_params: the values :func:`sample_drqn_params` suggested (trial.params)
    :return: algorithm keyword arguments
    """
    recurrent: dict[str, Any] = {
        key: sampled_params[key] for key in ("window_length", "lstm_hidden_size") if key in sampled_params
    }
    rest = {key: value for key, value in sampled_params.items() if key not in recurrent}
    return _add_recurrent_params(convert_d3qn_params(rest), recurrent)


def _add_recurrent_params(hyperparams: dict[str, Any], recurrent: dict[str, Any]) -> dict[str, Any]:
    if "window_length" in recurrent:
        hyperparams["window_length"] = recurrent["window_length"]
    if "lstm_hidden_size" in recurrent:
        hyperparams.setdefault("policy_kwargs", {})["lstm_hidden_size"] = recurrent["lstm_hidden_size"]
    return hyperparams


_SAMPLERS: dict[str, tuple[Callable[..., dict[str, Any]], Callable[[dict[str, Any]], dict[str, Any]]]] = {
    "d3qn": (sample_d3qn_params, convert_d3qn_params),
    "drqn": (sample_drqn_params, convert_drqn_params),
    "d3rqn": (sample_drqn_params, convert_drqn_params),
}


def register_algorithms() -> dict[str, type[BaseAlgorithm]]:
    """Put this package's algorithms and their samplers into rl_zoo3's registries (idempotent).

    :return: rl_zoo3 name -> class of the algorithms registered
    """
    registered: dict[str, type[BaseAlgorithm]] = {}
    for name in OCEAN_ALGORITHMS:
        algorithm = algorithm_class(name)
        ALGOS[name] = algorithm
        sampler, converter = _SAMPLERS[name]
        HYPERPARAMS_SAMPLER[name] = sampler
        # rl_zoo3 annotates its dict with the type of its first converter; any dict -> dict fits.
        HYPERPARAMS_CONVERTER[name] = converter  # type: ignore[assignment]
        registered[name] = algorithm
    return registered


# ---------------------------------------------------------------------------------------------------
# Configuration files
# ---------------------------------------------------------------------------------------------------


def zoo_configs_dir() -> Path:
    """The folder of this package's rl_zoo3 hyperparameter files (``<algo>.yml``).

    The repository's top-level ``zoo_configs/`` in a source checkout, else the copy shipped inside the
    package (``sb3_ocean/data/zoo_configs``).

    :return: the folder
    :raises FileNotFoundError: if neither exists
    """
    candidates = (
        Path(__file__).resolve().parent.parent / "zoo_configs",
        Path(__file__).resolve().parent / "data" / "zoo_configs",
    )
    for candidate in candidates:
        if candidate.is_dir():
            return candidate
    raise FileNotFoundError(f"no zoo_configs folder found (looked in {', '.join(map(str, candidates))})")


def default_config_file(algo: str) -> Path | None:
    """Our configuration file for ``algo``, or ``None`` to let rl_zoo3 use its own.

    :param algo: rl_zoo3 algorithm name (``"d3rqn"``, ``"dqn"``, ...)
    :return: ``zoo_configs/<algo>.yml`` if it exists
    """
    try:
        path = zoo_configs_dir() / f"{algo}.yml"
    except FileNotFoundError:
        return None
    return path if path.is_file() else None


def zoo_hyperparameters(algo: str, env_id: str) -> dict[str, Any]:
    """The constructor keyword arguments our ``zoo_configs/<algo>.yml`` gives ``env_id``.

    For code that builds a model directly (tests, benchmarks, notebooks) from the same entry that
    ``sb3-ocean train`` uses, so that settings live in one place. ``policy_kwargs`` strings are evaluated
    in rl_zoo3's own namespace (``nn``, ``th``, ``np``, ``RMSpropTFLike``), ``train_freq`` lists become
    tuples, and the keys rl_zoo3 consumes itself (``n_timesteps``, ``policy``, ``n_envs``, ...) are left
    out.

    :param algo: rl_zoo3 algorithm name (``"d3rqn"``, ``"dqn"``, ...)
    :param env_id: the entry's env id
    :return: keyword arguments for the algorithm's constructor
    :raises ValueError: no file for ``algo``, no entry for ``env_id``, or a schedule string
    """
    import yaml
    from rl_zoo3 import exp_manager

    path = default_config_file(algo)
    if path is None:
        raise ValueError(f"algo {algo!r} has no zoo_configs file")
    with path.open(encoding="utf-8") as f:
        entries = yaml.safe_load(f)
    if env_id not in entries:
        raise ValueError(f"env_id {env_id!r} has no entry in {path.name}; entries: {sorted(entries)}")
    kwargs = {key: value for key, value in entries[env_id].items() if key not in ZOO_KEYS}
    if isinstance(kwargs.get("policy_kwargs"), str):
        kwargs["policy_kwargs"] = eval(kwargs["policy_kwargs"], vars(exp_manager))
    if isinstance(kwargs.get("train_freq"), list):
        kwargs["train_freq"] = tuple(kwargs["train_freq"])
    schedules = [key for key, value in kwargs.items() if isinstance(value, str) and value.startswith("lin_")]
    if schedules:
        raise ValueError(f"{path.name} [{env_id}]: schedules {schedules} need rl_zoo3; use sb3-ocean train")
    return kwargs


# Keys rl_zoo3 consumes itself before the rest reaches the algorithm constructor.
ZOO_KEYS = frozenset(
    {
        "n_timesteps",
        "policy",
        "n_envs",
        "env_kwargs",
        "env_wrapper",
        "vec_env_wrapper",
        "callback",
        "frame_stack",
        "normalize",
        "monitor_kwargs",
        "noise_type",
        "noise_std",
    }
)
# Constructor arguments rl_zoo3 passes itself: a config must not set them too.
_PASSED_BY_ZOO = frozenset({"env", "tensorboard_log", "seed", "verbose", "device", "_init_setup_model"})


def algorithm_arguments(algorithm: type[BaseAlgorithm]) -> frozenset[str]:
    """Keyword arguments ``algorithm(...)`` accepts, following ``**kwargs`` up the class hierarchy.

    :param algorithm: an SB3 algorithm class
    :return: the argument names
    """
    names: set[str] = set()
    for cls in algorithm.__mro__:
        if "__init__" not in vars(cls):
            continue
        parameters = inspect.signature(vars(cls)["__init__"]).parameters.values()
        names.update(p.name for p in parameters if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY))
        if not any(p.kind is p.VAR_KEYWORD for p in parameters):
            break
    names.discard("self")
    return frozenset(names)


def check_hyperparameter_names(algo: str, hyperparams: dict[str, Any], source: str) -> None:
    """Reject configuration keys that neither rl_zoo3 nor the algorithm understands.

    :param algo: rl_zoo3 algorithm name (a key of ``rl_zoo3.ALGOS``)
    :param hyperparams: the configuration entry (after ``-params`` overrides)
    :param source: where the entry came from, for the message
    :raises ValueError: naming the first unknown key, the closest allowed name and the allowed set
    """
    allowed = (algorithm_arguments(ALGOS[algo]) - _PASSED_BY_ZOO) | ZOO_KEYS
    for key in hyperparams:
        if key in _PASSED_BY_ZOO:
            raise ValueError(
                f"{source}: {key!r} is set by sb3-ocean itself (a command-line option), not by the config"
            )
        if key not in allowed:
            close = difflib.get_close_matches(key, sorted(allowed), n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise ValueError(
                f"{source}: unknown hyperparameter {key!r} for {algo}{hint}; "
                f"allowed: {', '.join(sorted(allowed))}"
            )
    if "n_timesteps" not in hyperparams:
        raise ValueError(f"{source}: 'n_timesteps' is required (environment steps, summed over env slots)")


# ---------------------------------------------------------------------------------------------------
# Fleet settings: one env id per (number of vessels, barrier) with a VecEnv slot per vessel
# ---------------------------------------------------------------------------------------------------


#: The paper's dual and five-vessel settings (Sec. 4.1), env id -> setting, from
#: :data:`sb3_ocean.registry.PAPER_SETTINGS`. Their ids are registered with gymnasium by
#: :func:`sb3_ocean.envs.register_envs` (so that rl_zoo3 accepts them as ``--env``).
FLEET_SETTINGS: dict[str, PaperSetting] = fleet_settings()


def make_fleet_env(env_id: str, n_envs: int = 1, seed: int | None = None, **env_kwargs: Any) -> VecEnv:
    """The SB3 VecEnv of a fleet setting: ``n_envs`` fleets, one slot per vessel.

    :param env_id: a key of :data:`FLEET_SETTINGS`
    :param n_envs: number of independent fleets (VecEnv slots = ``n_envs * n_vessels``)
    :param seed: seed of the first fleet (the others get ``seed + i``), ``None`` for a random one
    :param env_kwargs: ``make_fleet_vec_env`` arguments (as ``--env-kwargs``): SurveyConfig fields to
        change, or ``setting`` to replace the id's scenario setting
    :return: the VecEnv
    :raises ValueError: for an id that is not a fleet setting
    """
    if env_id not in FLEET_SETTINGS:
        raise ValueError(f"env_id must be one of the fleet settings {sorted(FLEET_SETTINGS)}, got {env_id!r}")
    fleet = FLEET_SETTINGS[env_id]
    from sb3_ocean.common.vec_env import make_fleet_vec_env

    kwargs = {"setting": fleet.setting, **env_kwargs}
    return make_fleet_vec_env(fleet.n_vessels, n_envs=n_envs, seed=seed, **kwargs)


# ---------------------------------------------------------------------------------------------------
# The experiment manager
# ---------------------------------------------------------------------------------------------------

#: File in a run's ``<env>`` folder listing every resumption (JSON lines), for the record and tests.
RESUME_LOG = "resumed.jsonl"


@dataclass(frozen=True)
class OceanOptions:
    """Options of ``sb3-ocean train`` that rl_zoo3's own parser does not know.

    :param resume: ``None`` to start a new run; ``"latest"`` to continue the newest run of this
        algorithm and env in the log folder that has a checkpoint; or the path of a run folder
    :param keep_checkpoints: newest checkpoints kept on disk (>= 1)
    :param hparams: record the hyperparameters in TensorBoard (when ``-tb`` is given)
    """

    resume: str | None = None
    keep_checkpoints: int = 2
    hparams: bool = True

    def __post_init__(self) -> None:
        if self.keep_checkpoints < 1:
            raise ValueError(f"keep_checkpoints must be >= 1, got {self.keep_checkpoints}")
        if self.resume is not None and not self.resume:
            raise ValueError("resume must be 'latest' or a run folder, got an empty string")


def find_resumable_run(log_folder: str | Path, algo: str, env_name: str) -> Path:
    """The newest run folder ``<log_folder>/<algo>/<env_name>_<k>`` that holds a checkpoint.

    :param log_folder: rl_zoo3's ``-f`` folder
    :param algo: rl_zoo3 algorithm name
    :param env_name: the env id as rl_zoo3 writes it in folder names (``/`` becomes ``-``)
    :return: the run folder
    :raises ValueError: if no run there has a checkpoint
    """
    base = Path(log_folder) / algo
    runs = []
    for path in base.glob(f"{env_name}_*"):
        suffix = path.name[len(env_name) + 1 :]
        if suffix.isdigit() and Checkpoint.latest(path) is not None:
            runs.append((int(suffix), path))
    if not runs:
        raise ValueError(
            f"--resume: no run of {algo} on {env_name} with a checkpoint under {base} "
            "(train with --save-freq)"
        )
    return max(runs)[1]


class OceanExperimentManager(ExperimentManager):
    """rl_zoo3's ``ExperimentManager`` with checkpoints, resume, hparams, fleets and key checks.

    Built by ``rl_zoo3.train.train()`` with its usual arguments while :func:`run_train` runs.

    :param args: rl_zoo3's parsed arguments
    :param algo: rl_zoo3 algorithm name
    :param env_id: gymnasium id (or a fleet id of :data:`FLEET_SETTINGS`)
    :param log_folder: rl_zoo3's ``-f`` folder
    :param ocean: the options rl_zoo3 does not know
    :param manager_args: rl_zoo3's remaining positional arguments
    :param manager_kwargs: rl_zoo3's remaining keyword arguments
    """

    def __init__(
        self,
        args: Any,
        algo: str,
        env_id: str,
        log_folder: str,
        *manager_args: Any,
        ocean: OceanOptions,
        **manager_kwargs: Any,
    ) -> None:
        super().__init__(args, algo, env_id, log_folder, *manager_args, **manager_kwargs)
        self.ocean = ocean
        self.fleet = FLEET_SETTINGS.get(env_id)
        self.checkpoint: Checkpoint | None = None
        # rl_zoo3 overwrites the configured total when -n > 0; remember whether the user asked.
        self._n_timesteps_from_command_line = self.n_timesteps > 0
        if ocean.resume is not None:
            if ocean.resume == "latest":
                run = find_resumable_run(log_folder, algo, self.env_name)
            else:
                run = Path(ocean.resume)
            checkpoint = Checkpoint.latest(run)
            if checkpoint is None:
                raise ValueError(f"--resume: {run} holds no checkpoint ({'latest_checkpoint.json'} missing)")
            self.checkpoint = checkpoint
            self.save_path = str(run)
            self.params_path = f"{self.save_path}/{self.env_name}"
            # Append to the run's monitor files instead of truncating them.
            self.monitor_kwargs = {**self.monitor_kwargs, "override_existing": False}

    # -- configuration ------------------------------------------------------------------------------

    def read_hyperparameters(self) -> tuple[dict[str, Any], dict[str, Any]]:
        """rl_zoo3's reading, then :func:`check_hyperparameter_names` on the entry.

        :return: the hyperparameters and the copy rl_zoo3 saves in ``config.yml``
        """
        hyperparams, saved_hyperparams = super().read_hyperparameters()
        if self.storage and self.study_name and self.trial_id == 0:
            # rl_zoo3 tests `self.trial_id` for truth, so `--trial-id 0` silently trained the config's
            # values; apply trial 0 the way it applies any other trial (study first, then -params).
            hyperparams.update(self.load_trial(self.storage, self.study_name, 0))
            if self.custom_hyperparams is not None:
                hyperparams.update(self.custom_hyperparams)
            saved_hyperparams = OrderedDict((key, hyperparams[key]) for key in sorted(hyperparams))
        check_hyperparameter_names(self.algo, hyperparams, f"{self.config} [{self.env_name.gym_id}]")
        return hyperparams, saved_hyperparams

    # -- callbacks ----------------------------------------------------------------------------------

    def create_callbacks(self) -> None:
        """rl_zoo3's callbacks, with our crash-safe checkpoints in place of ``CheckpointCallback``."""
        save_freq, self.save_freq = self.save_freq, -1
        super().create_callbacks()
        self.save_freq = save_freq
        if save_freq > 0 and not self.optimize_hyperparameters:
            self.callbacks.append(
                ResumableCheckpointCallback(
                    self.save_path,
                    save_freq=save_freq,
                    keep_last=self.ocean.keep_checkpoints,
                    save_replay_buffer=True,
                    verbose=self.verbose,
                )
            )
        if (
            self.ocean.hparams
            and self.tensorboard_log is not None
            and not any(isinstance(callback, HParamCallback) for callback in self.callbacks)
        ):
            extra: dict[str, bool | str | float | None] = {"env": self.env_name.gym_id}
            if self.fleet is not None:
                extra["n_vessels"] = self.fleet.n_vessels
            self.callbacks.append(HParamCallback(extra_hparams=extra))

    # -- environments -------------------------------------------------------------------------------

    def create_envs(self, n_envs: int, eval_env: bool = False, no_log: bool = False) -> VecEnv:
        """rl_zoo3's env creation; for a fleet setting, ``n_envs`` fleets with a slot per vessel.

        :param n_envs: number of envs (of fleets, for a fleet setting)
        :param eval_env: whether the env is for evaluation (no monitor file, eval kwargs)
        :param no_log: do not write monitor files
        :return: the VecEnv, wrapped as rl_zoo3 would (normalization, frame stack)
        """
        if self.fleet is None:
            return super().create_envs(n_envs, eval_env=eval_env, no_log=no_log)
        from stable_baselines3.common.vec_env import VecFrameStack, VecMonitor

        env_kwargs = self.eval_env_kwargs if eval_env else self.env_kwargs
        env = make_fleet_env(self.fleet.env_id, n_envs=n_envs, seed=self.seed, **env_kwargs)
        log_dir = None if eval_env or no_log else self.save_path
        # VecMonitor always truncates its file: a resumed run writes a new one beside the first.
        name = "fleet" if self.checkpoint is None else f"fleet_from_{self.checkpoint.num_timesteps}"
        env = VecMonitor(env, filename=None if log_dir is None else os.path.join(log_dir, name))
        if self.vec_env_wrapper is not None:
            env = self.vec_env_wrapper(env)
        env = self._maybe_normalize(env, eval_env)
        if self.frame_stack is not None:
            env = VecFrameStack(env, self.frame_stack)
        return env

    def _maybe_normalize(self, env: VecEnv, eval_env: bool) -> VecEnv:
        if self.checkpoint is None or self.checkpoint.vecnormalize_path is None:
            return super()._maybe_normalize(env, eval_env)
        # Resume: the statistics of the checkpoint, not a fresh VecNormalize.
        env = VecNormalize.load(str(self.checkpoint.vecnormalize_path), env)
        if eval_env:
            env.training = False
            env.norm_reward = False
        return env

    # -- model --------------------------------------------------------------------------------------

    def setup_experiment(self) -> tuple[BaseAlgorithm, dict[str, Any]] | None:
        """rl_zoo3's set-up; with ``--resume``, the model and buffer of the newest checkpoint.

        :return: the model and the saved hyperparameters, or ``None`` when optimizing
        """
        if self.checkpoint is None:
            return super().setup_experiment()
        checkpoint = self.checkpoint
        unprocessed, saved_hyperparams = self.read_hyperparameters()
        processed, self.env_wrapper, self.callbacks, self.vec_env_wrapper = self._preprocess_hyperparams(
            unprocessed
        )
        if not self._n_timesteps_from_command_line:
            self.n_timesteps = checkpoint.total_timesteps
        self.create_log_folder()
        self.create_callbacks()
        env = self.create_envs(self.n_envs, no_log=False)
        # Hyperparameters come from the checkpoint; only those given again with -params change, as
        # rl_zoo3's --trained-agent does (the network cannot: SB3 refuses other policy_kwargs at load).
        overrides = {
            key: processed[key]
            for key in self.custom_hyperparams or {}
            if key in processed and key not in ("policy", "policy_kwargs")
        }
        if overrides:
            print(f"Resuming with -params overrides: {sorted(overrides)}")
        model = load_checkpoint(
            ALGOS[self.algo],
            checkpoint,
            env,
            tensorboard_log=self.tensorboard_log,
            verbose=self.verbose,
            device=self.device,
            **overrides,
        )
        self._record_resume(model, checkpoint)
        return model, saved_hyperparams

    def _record_resume(self, model: BaseAlgorithm, checkpoint: Checkpoint) -> None:
        buffer = model.replay_buffer if isinstance(model, OffPolicyAlgorithm) else None
        record = {
            "time": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            "checkpoint": checkpoint.model_file,
            "num_timesteps": int(model.num_timesteps),
            "total_timesteps": int(self.n_timesteps),
            "exploration_rate": getattr(model, "exploration_rate", None),
            "progress_remaining": float(model._current_progress_remaining),
            "replay_buffer_transitions": None if buffer is None else buffer.size() * buffer.n_envs,
        }
        log = Path(self.params_path) / RESUME_LOG
        previous = log.read_bytes() if log.is_file() else b""
        line = (json.dumps(record, sort_keys=True) + "\n").encode("utf-8")

        def append(handle: IO[bytes]) -> None:
            handle.write(previous + line)

        atomic_write(log, append)
        print(
            f"Resuming {checkpoint.algorithm} from {checkpoint.model_path} at {record['num_timesteps']} of "
            f"{record['total_timesteps']} steps (exploration rate {record['exploration_rate']}, "
            f"{record['replay_buffer_transitions']} transitions in the buffer)"
        )

    def learn(self, model: BaseAlgorithm) -> None:
        """Train ``model``; a resumed run continues its step count (``reset_num_timesteps=False``).

        :param model: the model from :meth:`setup_experiment`
        """
        if self.checkpoint is None:
            super().learn(model)
            return
        remaining = self.n_timesteps - model.num_timesteps
        if remaining <= 0:
            print(f"Nothing to do: the checkpoint is at {model.num_timesteps} of {self.n_timesteps} steps")
            return
        kwargs: dict[str, Any] = {}
        if self.log_interval > -1:
            kwargs["log_interval"] = self.log_interval
        elif self.log_interval < -1:
            kwargs["log_interval"] = None
        callbacks: list[BaseCallback] = self.callbacks
        if callbacks:
            kwargs["callback"] = callbacks
        try:
            # learn() adds num_timesteps to the total, so the schedules see the original run's length.
            model.learn(remaining, reset_num_timesteps=False, **kwargs)
        except KeyboardInterrupt:
            pass
        finally:
            if callbacks:
                callbacks[0].on_training_end()
            assert model.env is not None
            with contextlib.suppress(EOFError):
                model.env.close()

    # -- optimization -------------------------------------------------------------------------------

    def hyperparameters_optimization(self) -> None:
        """rl_zoo3's Optuna loop; each trial keeps the config's ``policy_kwargs`` under the sampled ones.

        rl_zoo3 replaces the whole ``policy_kwargs`` by the sampler's (``net_arch`` only), which would
        drop e.g. the paper's RMSprop optimizer from every trial.
        """
        sampler = HYPERPARAMS_SAMPLER[self.algo]
        base_policy_kwargs = dict(self._hyperparams.get("policy_kwargs") or {})

        @functools.wraps(sampler)
        def keep_policy_kwargs(*args: Any, **kwargs: Any) -> dict[str, Any]:
            sampled = sampler(*args, **kwargs)
            if "policy_kwargs" in sampled:
                sampled["policy_kwargs"] = {**base_policy_kwargs, **sampled["policy_kwargs"]}
            return sampled

        HYPERPARAMS_SAMPLER[self.algo] = keep_policy_kwargs
        try:
            super().hyperparameters_optimization()
        finally:
            HYPERPARAMS_SAMPLER[self.algo] = sampler


# ---------------------------------------------------------------------------------------------------
# Running rl_zoo3
# ---------------------------------------------------------------------------------------------------


@contextlib.contextmanager
def _patched(target: Any, name: str, value: Any) -> Iterator[None]:
    original = getattr(target, name)
    setattr(target, name, value)
    try:
        yield
    finally:
        setattr(target, name, original)


@contextlib.contextmanager
def _argv(argv: Sequence[str]) -> Iterator[None]:
    original = sys.argv
    sys.argv = list(argv)
    try:
        yield
    finally:
        sys.argv = original


def prepare_zoo() -> None:
    """Register algorithms and samplers, and import rl_zoo3's own extra envs.

    The survey env ids (fleet ids included) are registered when ``sb3_ocean`` is imported.
    """
    import rl_zoo3.import_envs  # noqa: F401  # registers CartPoleNoVel-v1 and the other POMDP ids

    register_algorithms()


def run_train(zoo_argv: Sequence[str], options: OceanOptions | None = None) -> None:
    """Run ``rl_zoo3.train.train()`` on ``zoo_argv`` with :class:`OceanExperimentManager`.

    :param zoo_argv: rl_zoo3 train arguments (without the program name)
    :param options: options rl_zoo3 does not know (resume, checkpoints kept, hparams)
    """
    import rl_zoo3.train

    prepare_zoo()
    manager = functools.partial(OceanExperimentManager, ocean=options or OceanOptions())
    with _patched(rl_zoo3.train, "ExperimentManager", manager), _argv(["sb3-ocean train", *zoo_argv]):
        rl_zoo3.train.train()


def _inference_only(algorithm: type[BaseAlgorithm]) -> type[BaseAlgorithm]:
    # rl_zoo3's enjoy passes buffer_size=1 at load to the off-policy algorithms of a hard-coded list
    # only; ours would allocate their full replay buffer to play. This subclass adds the same
    # argument; the model it returns is of the original class.
    class InferenceOnly(algorithm):  # type: ignore[valid-type, misc]
        @classmethod
        def load(cls, path: Any, *args: Any, **kwargs: Any) -> Any:
            kwargs.setdefault("buffer_size", 1)
            kwargs.setdefault("optimize_memory_usage", False)
            return algorithm.load(path, *args, **kwargs)

    InferenceOnly.__name__ = InferenceOnly.__qualname__ = algorithm.__name__
    return InferenceOnly


def _option(argv: Sequence[str], flag: str) -> str | None:
    # The value after `flag` in an argument list built by sb3_ocean.cli (flag and value are separate).
    return argv[argv.index(flag) + 1] if flag in argv else None


def run_enjoy(zoo_argv: Sequence[str]) -> None:
    """Run ``rl_zoo3.enjoy.enjoy()`` on ``zoo_argv`` with our algorithms (and fleets) available.

    :param zoo_argv: rl_zoo3 enjoy arguments (without the program name)
    """
    import rl_zoo3.enjoy

    prepare_zoo()
    zoo_argv = list(zoo_argv)
    fleet = FLEET_SETTINGS.get(_option(zoo_argv, "--env") or "")
    if fleet is not None:
        # rl_zoo3's loop reads `done` as one bool when it plays one slot: ask it for a slot per vessel.
        n_fleets = int(_option(zoo_argv, "--n-envs") or 1)
        if "--n-envs" in zoo_argv:
            index = zoo_argv.index("--n-envs")
            del zoo_argv[index : index + 2]
        zoo_argv += ["--n-envs", str(n_fleets * fleet.n_vessels)]
    inference = {
        name: _inference_only(ALGOS[name])
        for name in OCEAN_ALGORITHMS
        if name in ALGOS and issubclass(ALGOS[name], OffPolicyAlgorithm)
    }
    originals = {name: ALGOS[name] for name in inference}
    ALGOS.update(inference)
    try:
        with _argv(["sb3-ocean enjoy", *zoo_argv]), _fleet_test_env():
            rl_zoo3.enjoy.enjoy()
    finally:
        ALGOS.update(originals)


class _FleetEpisodeReport(VecEnvWrapper):
    """Print each vessel's episode return while enjoying a fleet.

    rl_zoo3's enjoy prints episodes only when it plays one env slot; a fleet has one per vessel.
    """

    def __init__(self, venv: VecEnv, n_vessels: int) -> None:
        super().__init__(venv)
        self.n_vessels = n_vessels
        self._returns = np.zeros(venv.num_envs)

    def reset(self) -> Any:
        self._returns[:] = 0.0
        return self.venv.reset()

    def step_wait(self) -> Any:
        obs, rewards, dones, infos = self.venv.step_wait()
        self._returns += rewards
        for slot in np.flatnonzero(dones):
            fleet, vessel = divmod(int(slot), self.n_vessels)
            print(f"Fleet {fleet} vessel {vessel}: episode reward {self._returns[slot]:.2f}")
            self._returns[slot] = 0.0
        return obs, rewards, dones, infos


@contextlib.contextmanager
def _fleet_test_env() -> Iterator[None]:
    import rl_zoo3.enjoy

    create_test_env = rl_zoo3.enjoy.create_test_env

    @functools.wraps(create_test_env)
    def create(
        env_id: str, n_envs: int = 1, seed: int = 0, env_kwargs: dict[str, Any] | None = None, **kwargs: Any
    ) -> VecEnv:
        if env_id not in FLEET_SETTINGS:
            return create_test_env(env_id, n_envs=n_envs, seed=seed, env_kwargs=env_kwargs, **kwargs)
        # run_enjoy asked rl_zoo3 for one slot per vessel; build that many fleets' worth. The
        # render_mode rl_zoo3 adds for a single env does not apply to a fleet.
        n_vessels = FLEET_SETTINGS[env_id].n_vessels
        fleet_kwargs = {key: value for key, value in (env_kwargs or {}).items() if key != "render_mode"}
        env = make_fleet_env(env_id, n_envs=max(n_envs // n_vessels, 1), seed=seed, **fleet_kwargs)
        return _FleetEpisodeReport(env, n_vessels)

    with _patched(rl_zoo3.enjoy, "create_test_env", create):
        yield
