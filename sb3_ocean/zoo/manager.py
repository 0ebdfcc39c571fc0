"""The experiment manager: rl_zoo3's ``ExperimentManager`` with checkpoints, resume, hparams, fleets and
hyperparameter-name checks (built by ``rl_zoo3.train.train()`` while :func:`sb3_ocean.zoo.run_train` runs)."""

from __future__ import annotations

import contextlib
import functools
import io
import json
import os
import pickle
import sys
import time
import zipfile
from collections import OrderedDict
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

from rl_zoo3.callbacks import SaveVecNormalizeCallback
from rl_zoo3.exp_manager import ExperimentManager
from rl_zoo3.hyperparams_opt import HYPERPARAMS_SAMPLER
from rl_zoo3.utils import ALGOS
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback, EvalCallback
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.type_aliases import TrainFreq
from stable_baselines3.common.vec_env import VecEnv, VecNormalize

from sb3_ocean.common import pickle_free
from sb3_ocean.common.callbacks import HParamCallback
from sb3_ocean.common.checkpoints import (
    Checkpoint,
    PickledCheckpointError,
    ResumableCheckpointCallback,
    load_checkpoint,
    load_checkpoint_vecnormalize,
)
from sb3_ocean.common.utils import atomic_write
from sb3_ocean.zoo.fleet import FLEET_SETTINGS, make_fleet_env
from sb3_ocean.zoo.hyperparams import (
    check_hyperparameter_names,
    check_named_classes,
    literal_config_values,
    read_run_yaml,
)

#: File in a run's ``<env>`` folder listing every resumption (JSON lines), for the record and tests.
RESUME_LOG = "resumed.jsonl"
#: The pickle-free copy of rl_zoo3's ``<env>/vecnormalize.pkl`` (:func:`write_vecnormalize_copy`),
#: which ``sb3-ocean enjoy`` reads instead of the pickle.
VECNORMALIZE_COPY = "vecnormalize.npz"


def write_vecnormalize_copy(model: BaseAlgorithm, folder: str | Path) -> None:
    """Write ``model``'s ``VecNormalize`` statistics as ``folder/vecnormalize.npz`` (atomically), beside
    the ``vecnormalize.pkl`` rl_zoo3 writes there; nothing when the model's env does not normalize.

    :param model: the model being trained
    :param folder: the run's ``<env>`` folder
    """
    vec_normalize = model.get_vec_normalize_env()
    if vec_normalize is not None:
        path = Path(folder) / VECNORMALIZE_COPY
        atomic_write(path, lambda f: pickle_free.save_vecnormalize(vec_normalize, f))


class SaveVecNormalizeCopyCallback(SaveVecNormalizeCallback):
    """rl_zoo3's ``SaveVecNormalizeCallback`` (run on each new best evaluation), also writing the
    pickle-free copy of what it saved."""

    def _on_step(self) -> bool:
        super()._on_step()
        if self.n_calls % self.save_freq == 0 and self.name_prefix is None:
            write_vecnormalize_copy(self.model, self.save_path)
        return True


@dataclass(frozen=True)
class OceanOptions:
    """Options of ``sb3-ocean train`` that rl_zoo3's own parser does not know.

    :param resume: ``None`` to start a new run; ``"latest"`` to continue the newest run of this
        algorithm and env in the log folder that has a checkpoint; or the path of a run folder
    :param keep_checkpoints: newest checkpoints kept on disk (>= 1)
    :param hparams: record the hyperparameters in TensorBoard (when ``-tb`` is given)
    :param trust_pickles: with ``resume``, let a checkpoint whose parts exist only as pickles (an older
        version's) be unpickled; without it such a checkpoint is refused
    """

    resume: str | None = None
    keep_checkpoints: int = 2
    hparams: bool = True
    trust_pickles: bool = False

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


def check_resumed_run(run: Path, checkpoint: Checkpoint, algorithm: str, env_id: str) -> None:
    """Refuse to ``--resume`` a run of another env or algorithm (it would mix two runs' files).

    :param run: the run folder ``<log_folder>/<algo>/<env>_<k>``
    :param checkpoint: its newest checkpoint
    :param algorithm: class name of the algorithm asked for (``"D3RQN"``)
    :param env_id: the env id asked for (compared with the ``env`` of the run's ``args.yml``)
    :raises ValueError: naming the run's env or algorithm and the one asked for, or a run whose
        ``args.yml`` is missing or names no env (its env cannot be checked)
    """
    if checkpoint.algorithm != algorithm:
        raise ValueError(f"--resume: {run} is a run of {checkpoint.algorithm}, not of {algorithm} (--algo)")
    envs = []
    for args_file in sorted(run.glob("*/args.yml")):
        content = read_run_yaml(args_file)
        env = content.get("env") if isinstance(content, dict) else None
        if env is not None and env != env_id:
            raise ValueError(f"--resume: {run} is a run of env {env}, not of {env_id} (--env)")
        envs.append(env)
    if not any(env is not None for env in envs):
        raise ValueError(
            f"--resume: {run} has no <env>/args.yml naming its env (rl_zoo3 writes one at the start of "
            "every run), so it cannot be checked to be a run of --env; resume only runs of sb3-ocean train"
        )


def note_overshoot(model: BaseAlgorithm, n_timesteps: int) -> str | None:
    """Say on stderr when ``model`` trained more steps than ``n_timesteps`` (``-n``), and why.

    SB3 stops only between rollouts: an on-policy algorithm collects ``n_steps x n_envs`` steps at a
    time, an off-policy one whole ``train_freq`` units over all its env slots (a fleet's vessels).

    :param model: the trained model
    :param n_timesteps: the steps asked for
    :return: the note, or None when the model trained no more than asked
    """
    done = model.num_timesteps
    if done <= n_timesteps:
        return None
    if isinstance(model, OffPolicyAlgorithm):
        freq = model.train_freq
        assert isinstance(freq, TrainFreq)  # SB3 converts it in _setup_model
        unit = (
            f"whole train_freq units ({freq.frequency} {freq.unit.value}(s) on each of its "
            f"{model.n_envs} env slot(s))"
        )
    else:
        steps = getattr(model, "n_steps", 1)
        total = steps * model.n_envs
        unit = f"whole rollouts of n_steps x n_envs = {steps} x {model.n_envs} = {total:,} steps"
    note = (
        f"Note: trained {done:,} environment steps, not the {n_timesteps:,} asked for: "
        f"{type(model).__name__} collects {unit}"
    )
    print(note, file=sys.stderr)
    return note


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
        if env_id.startswith("sb3_ocean/") and "split" not in self.eval_env_kwargs:
            # The evaluations choose among models (best_model.zip, Optuna's pruning): on validation
            # scenarios, never on the training pool nor on the test scenarios of evaluate.
            self.eval_env_kwargs = {**self.eval_env_kwargs, "split": "validation"}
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
            check_resumed_run(run, checkpoint, ALGOS[algo].__name__, env_id)
            if not ocean.trust_pickles:
                try:
                    checkpoint.check_pickle_free()
                except PickledCheckpointError as error:
                    raise ValueError(f"--resume: {error}") from None
            self.checkpoint = checkpoint
            self.save_path = str(run)
            self.params_path = f"{self.save_path}/{self.env_name}"
            # Append to the run's monitor files instead of truncating them.
            self.monitor_kwargs = {**self.monitor_kwargs, "override_existing": False}

    # -- configuration ------------------------------------------------------------------------------

    def read_hyperparameters(self) -> tuple[dict[str, Any], dict[str, Any]]:
        """rl_zoo3's reading, then :func:`check_hyperparameter_names` on the entry.

        rl_zoo3 always prints the hyperparameters; with ``--verbose 0`` they are not printed. String
        values rl_zoo3 would ``eval`` are parsed as literals (:func:`literal_config_values`).

        :return: the hyperparameters and the copy rl_zoo3 saves in ``config.yml``
        """
        quiet = contextlib.redirect_stdout(io.StringIO()) if self.verbose < 1 else contextlib.nullcontext()
        with quiet:
            hyperparams, saved_hyperparams = super().read_hyperparameters()
        if self.storage and self.study_name and self.trial_id == 0:
            # rl_zoo3 tests `self.trial_id` for truth, so `--trial-id 0` silently trained the config's
            # values; apply trial 0 the way it applies any other trial (study first, then -params).
            hyperparams.update(self.load_trial(self.storage, self.study_name, 0))
            if self.custom_hyperparams is not None:
                hyperparams.update(self.custom_hyperparams)
            saved_hyperparams = OrderedDict((key, hyperparams[key]) for key in sorted(hyperparams))
        source = f"{self.config} [{self.env_name.gym_id}]"
        check_hyperparameter_names(self.algo, hyperparams, source)
        check_named_classes(hyperparams, source, trusted=getattr(self.args, "gym_packages", None) or ())
        if self.fleet is not None and hyperparams.get("env_wrapper") is not None:
            raise ValueError(
                f"{source} env_wrapper: a fleet's slots are one PettingZoo env, not gymnasium envs a "
                "gymnasium wrapper could wrap; use vec_env_wrapper (it wraps the fleet's VecEnv)"
            )
        literal_config_values(hyperparams, source)
        return hyperparams, saved_hyperparams

    # -- callbacks ----------------------------------------------------------------------------------

    def create_callbacks(self) -> None:
        """rl_zoo3's callbacks, with our crash-safe checkpoints in place of ``CheckpointCallback``."""
        save_freq, self.save_freq = self.save_freq, -1
        episodes = self.n_eval_episodes
        if self.fleet is not None and self.eval_freq > 0:
            # rl_zoo3 divides eval_freq by n_envs (fleets here) and hands n_eval_episodes to SB3, which
            # counts episodes over slots; --eval-freq counts env steps summed over the slots and
            # --eval-episodes episodes per slot, as --save-freq and the help say.
            self.eval_freq = max(self.eval_freq // self.fleet.n_vessels, 1)
            self.n_eval_episodes = episodes * self.fleet.n_vessels
        super().create_callbacks()
        self.save_freq, self.n_eval_episodes = save_freq, episodes
        for callback in self.callbacks:
            saver = getattr(callback, "callback_on_new_best", None)
            if isinstance(callback, EvalCallback) and type(saver) is SaveVecNormalizeCallback:
                copy = SaveVecNormalizeCopyCallback(saver.save_freq, saver.save_path, saver.name_prefix)
                copy.parent = callback
                callback.callback_on_new_best = copy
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
        env = load_checkpoint_vecnormalize(self.checkpoint, env, trust_pickles=self.ocean.trust_pickles)
        if eval_env and isinstance(env, VecNormalize):
            env.training = False
            env.norm_reward = False
        return env

    # -- model --------------------------------------------------------------------------------------

    def save_trained_model(self, model: BaseAlgorithm) -> None:
        """rl_zoo3's save (model zip, ``vecnormalize.pkl``), and the statistics' pickle-free copy
        ``<env>/vecnormalize.npz`` that ``sb3-ocean enjoy`` reads.

        :param model: the trained model
        """
        super().save_trained_model(model)
        if self.normalize:
            write_vecnormalize_copy(model, self.params_path)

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
        try:
            model = load_checkpoint(
                ALGOS[self.algo],
                checkpoint,
                env,
                tensorboard_log=self.tensorboard_log,
                verbose=self.verbose,
                device=self.device,
                trust_pickles=self.ocean.trust_pickles,
                **overrides,
            )
        except pickle_free.UnreadableFileError as error:
            env.close()
            raise ValueError(
                f"--resume: checkpoint {checkpoint.model_file} of {checkpoint.folder}: {error}; remove it to "
                "resume from an older one, or start a new run"
            ) from None
        except (pickle.UnpicklingError, EOFError, zipfile.BadZipFile) as error:
            env.close()
            raise ValueError(
                f"--resume: checkpoint {checkpoint.model_file} of {checkpoint.folder} (or its replay buffer) "
                f"is truncated or corrupt ({type(error).__name__}: {error}); remove it to resume from an "
                "older one, or start a new run"
            ) from None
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
            note_overshoot(model, self.n_timesteps)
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
        note_overshoot(model, self.n_timesteps)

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
