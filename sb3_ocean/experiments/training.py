"""One training run of the reproduction (:mod:`sb3_ocean.experiments.reproduce`): its specification
(:class:`TrainRun`), its env, and :func:`train_run`, which trains it to its end with resumable,
pickle-free checkpoints.
"""

from __future__ import annotations

import copy
import functools
import hashlib
import json
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from sb3_ocean.common.utils import atomic_write, atomic_write_json
from sb3_ocean.experiments.grid import GridCell
from sb3_ocean.registry import ALGORITHMS, PaperSetting, setting_of_row, survey_setting_of_row

__all__ = ["EPISODE_STEPS", "RUN_FORMAT", "VARIANTS", "TrainRun", "finished_run", "train_run"]

#: Steps of one survey episode (21 samples, the first at reset).
EPISODE_STEPS = 20
#: Algorithm variants beside the registry's algorithms: name -> (algorithm, constructor overrides).
#: ``d3rqn_uni`` is D3RQN with a one-directional LSTM, i.e. DRQN with the dueling head and the
#: double-Q target, the ablation that isolates the bidirectional layer (claim b).
VARIANTS: dict[str, tuple[str, dict[str, Any]]] = {
    "d3rqn_uni": ("d3rqn", {"policy_kwargs": {"bidirectional": False}}),
}
RUN_FORMAT = "sb3_ocean.experiments.reproduce/1"  #: recorded in every finished run's ``run.json``


@dataclass(frozen=True)
class TrainRun:
    """One training run of the grid.

    :param row: the table row
    :param season: the season of the training scenarios
    :param algo: a registry algorithm or a :data:`VARIANTS` name
    :param seed: the training seed
    :param episodes: training episodes (each 20 steps of every vessel)
    :param reward: the training reward
    :param twin: the generator's error model, None for the setting's
    :param hyperparameters: constructor arguments as sorted (name, value) pairs (from the algorithm's
        zoo config; values may be classes, e.g. an optimizer); the variant's overrides are applied on top
    :param checkpoint_every: steps between checkpoints
    :param recipe: the training recipe (:data:`RECIPES`); ``"survey"`` trains on the recipe's setting
        of the row, with its own reward
    """

    row: str
    season: str
    algo: str
    seed: int
    episodes: int
    reward: str = "paper"
    twin: str | None = None
    hyperparameters: tuple[tuple[str, Any], ...] = ()
    checkpoint_every: int = 10_000
    recipe: str = "paper"

    @property
    def setting(self) -> PaperSetting:
        """The setting the run trains on: the row's, or the recipe's version of it."""
        return survey_setting_of_row(self.row) if self.recipe == "survey" else setting_of_row(self.row)

    @property
    def variant(self) -> str:
        """What the report groups the run's tables by: its reward, or ``"survey"`` for the recipe."""
        return "survey" if self.recipe == "survey" else self.reward

    @property
    def base_algo(self) -> str:
        """The registry algorithm that trains and loads the run."""
        return VARIANTS[self.algo][0] if self.algo in VARIANTS else self.algo

    @property
    def total_timesteps(self) -> int:
        """Environment steps summed over vessel slots, as SB3 counts them."""
        return self.episodes * EPISODE_STEPS * self.setting.n_vessels

    @property
    def group(self) -> str:
        """``<row>_<season>``, with the reward and twin when they are not the paper's."""
        parts = [self.row, self.season]
        if self.recipe != "paper":
            parts.append(self.recipe)
        elif self.reward != "paper":
            parts.append(self.reward)
        if self.twin is not None:
            parts.append(self.twin)
        return "_".join(parts)

    @property
    def name(self) -> str:
        """``<ALGO>_<seed>``, the TensorBoard run name (the variant name for a variant)."""
        label = ALGORITHMS[self.algo].class_name if self.algo in ALGORITHMS else self.algo
        return f"{label}_{self.seed}"

    def folder(self, out: str | Path) -> Path:
        """Where the run keeps its model, checkpoints and monitor files: one folder per specification,
        so a run with other episodes or hyperparameters never resumes this one's checkpoints."""
        digest = hashlib.sha1(json.dumps(self.record(), sort_keys=True).encode()).hexdigest()[:8]
        return Path(out) / "models" / self.group / f"{self.name}__{digest}"

    def model_path(self, out: str | Path) -> Path:
        """The finished run's model."""
        return self.folder(out) / "final_model.zip"

    def record(self) -> dict[str, Any]:
        """The run as JSON-ready data (classes by their import path), as ``run.json`` stores it; the
        paper's recipe is left out, so that runs written before recipes existed keep their folders."""
        record = json.loads(json.dumps(asdict(self), default=_import_path))
        if record["recipe"] == "paper":
            del record["recipe"]
        return record

    def constructor_kwargs(self) -> dict[str, Any]:
        """The algorithm's constructor arguments: the zoo config's, then the variant's overrides."""
        kwargs = copy.deepcopy(dict(self.hyperparameters))
        for key, value in (VARIANTS[self.algo][1] if self.algo in VARIANTS else {}).items():
            if isinstance(value, dict):
                kwargs[key] = {**kwargs.get(key, {}), **value}
            else:
                kwargs[key] = value
        return kwargs

    def env_overrides(self) -> dict[str, Any]:
        """The SurveyConfig fields the run changes from its setting (training scenarios)."""
        return {
            "season": self.season,
            "split": "train",
            **GridCell(
                self.row, self.season, "random", twin=self.twin,
                reward=None if self.recipe == "survey" else self.reward,
            ).survey_overrides(),
        }


def _import_path(value: Any) -> str:
    if isinstance(value, type):
        return f"{value.__module__}.{value.__qualname__}"
    raise TypeError(f"{type(value).__name__} is not JSON serialisable")


def _train_env(run: TrainRun, monitor_file: Path | None) -> Any:
    from stable_baselines3.common.vec_env import DummyVecEnv, VecMonitor

    from sb3_ocean.common.vec_env import make_fleet_vec_env
    from sb3_ocean.envs.usv_env import USVSamplingEnv

    setting = run.setting
    overrides = run.env_overrides()
    if setting.is_fleet:
        venv = make_fleet_vec_env(setting.n_vessels, setting=setting.setting, seed=run.seed, **overrides)
    else:
        venv = DummyVecEnv([functools.partial(USVSamplingEnv, setting=setting.setting, **overrides)])
        venv.seed(run.seed)
    return VecMonitor(venv, None if monitor_file is None else str(monitor_file))


def finished_run(run: TrainRun, out: str | Path) -> dict[str, Any] | None:
    """The record of a finished run, None if it has not finished (or was made with other settings).

    :raises ValueError: naming a ``run.json`` that is not a JSON object
    """
    path = run.folder(out) / "run.json"
    if not path.is_file() or not run.model_path(out).is_file():
        return None
    try:
        record = json.loads(path.read_text(encoding="utf-8"))
    except (ValueError, OSError) as error:
        problem = " ".join(str(error).split())
        message = f"{path} cannot be read as JSON ({problem}): remove it to train the run again"
        raise ValueError(message) from None
    if not isinstance(record, dict):
        kind = type(record).__name__
        raise ValueError(f"{path} must hold a JSON object, got {kind}: remove it to train the run again")
    return record if record.get("run") == run.record() else None


def train_run(run: TrainRun, out: str, trust_pickles: bool = False) -> dict[str, Any]:
    """Train one run to its end, resuming from its newest checkpoint; a finished run is skipped.

    Files in ``run.folder(out)``: ``checkpoints/`` (every ``checkpoint_every`` steps, crash-safe),
    ``attempt<k>.monitor.csv`` (one per start; the episodes of a killed attempt stay), then
    ``final_model.zip`` and ``run.json`` (written last: a run is finished when it is there).
    TensorBoard: ``<out>/tb/<group>/<name>``. Resuming unpickles nothing
    (:func:`~sb3_ocean.common.checkpoints.load_checkpoint`).

    :param run: the run
    :param out: the results folder
    :param trust_pickles: let a checkpoint that exists only as pickles (an older version's) be resumed
        by unpickling it; without it such a checkpoint is refused
    :return: the run's record (``run.json``): the run, steps, CPU seconds, attempts
    :raises ~sb3_ocean.common.checkpoints.PickledCheckpointError: for such a checkpoint
    """
    record = finished_run(run, out)
    if record is not None:
        return record
    import torch
    from stable_baselines3.common.logger import configure

    from sb3_ocean.common.checkpoints import Checkpoint, ResumableCheckpointCallback, load_checkpoint
    from sb3_ocean.registry import algorithm_class

    torch.set_num_threads(1)  # the workers give the parallelism
    folder = run.folder(out)
    checkpoint = Checkpoint.latest(folder / "checkpoints")
    if checkpoint is not None and not trust_pickles:
        checkpoint.check_pickle_free()  # before this attempt writes anything
    folder.mkdir(parents=True, exist_ok=True)
    attempt = len(list(folder.glob("attempt*.monitor.csv")))
    env = _train_env(run, folder / f"attempt{attempt}")
    cls = algorithm_class(run.base_algo)
    start = time.process_time()
    if checkpoint is not None:
        model = load_checkpoint(cls, checkpoint, env, trust_pickles=trust_pickles, device="cpu")
        remaining, reset = checkpoint.remaining_timesteps, False
    else:
        model = cls("MlpPolicy", env, seed=run.seed, device="cpu", verbose=0, **run.constructor_kwargs())
        remaining, reset = run.total_timesteps, True
    log_dir = Path(out) / "tb" / run.group / run.name
    if checkpoint is None:
        model.set_logger(configure(str(log_dir), ["tensorboard", "csv"]))
    else:
        # SB3's CSV output truncates its file: a resumed attempt writes its own beside the first.
        from stable_baselines3.common.logger import CSVOutputFormat, Logger, TensorBoardOutputFormat

        log_dir.mkdir(parents=True, exist_ok=True)
        csv_file = log_dir / f"progress_from_{checkpoint.num_timesteps}.csv"
        outputs = [TensorBoardOutputFormat(str(log_dir)), CSVOutputFormat(str(csv_file))]
        model.set_logger(Logger(str(log_dir), outputs))
    # Where this attempt starts: the report drops the episodes an earlier attempt ran past it.
    atomic_write_json(folder / f"attempt{attempt}.start.json",
                      {"num_timesteps": 0 if checkpoint is None else checkpoint.num_timesteps})
    callback = ResumableCheckpointCallback(folder / "checkpoints", run.checkpoint_every, keep_last=1)
    if remaining > 0:
        model.learn(remaining, callback=callback, reset_num_timesteps=reset)
    atomic_write(run.model_path(out), lambda f: model.save(f))  # type: ignore[arg-type]
    record = {
        "format": RUN_FORMAT,
        "run": run.record(),
        "num_timesteps": int(model.num_timesteps),
        "resumed_from": None if checkpoint is None else checkpoint.num_timesteps,
        "cpu_seconds_last_attempt": time.process_time() - start,
        "attempts": attempt + 1,
    }
    atomic_write_json(folder / "run.json", record)
    env.close()
    return record
