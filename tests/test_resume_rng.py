"""Resume restores the random generators' states and times the resumed process alone."""

from __future__ import annotations

import json
import random
import time
from pathlib import Path

import numpy as np
import pytest
import torch as th
from stable_baselines3 import DQN
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.logger import configure

from sb3_ocean.common.checkpoints import (
    Checkpoint,
    ResumableCheckpointCallback,
    load_checkpoint,
    restore_rng_states,
    rng_states,
)

th.set_num_threads(1)


def _dqn(seed: int = 0) -> DQN:
    return DQN(
        "MlpPolicy",
        make_vec_env("CartPole-v1", n_envs=2, seed=seed),
        learning_starts=50,
        train_freq=4,
        buffer_size=2_000,
        seed=seed,
    )


def _draws(model: DQN) -> dict[str, object]:
    """One draw from every generator rng_states() covers."""
    env = model.get_env()
    assert env is not None
    return {
        "python": random.random(),
        "numpy": float(np.random.rand()),  # noqa: NPY002 - the generator SB3 uses
        "torch": float(th.rand(1)),
        "action_space": int(model.action_space.sample()),
        "env": [float(g.random()) for g in env.get_attr("np_random")],
    }


class _Timing(BaseCallback):
    """Records what SB3's fps and time_elapsed are computed from, at the start of learn()."""

    def _on_training_start(self) -> None:
        self.at_start = (self.model._num_timesteps_at_start, self.model.start_time, self.model.num_timesteps)

    def _on_step(self) -> bool:
        return True


def _train_to_checkpoint(tmp_path: Path) -> tuple[Checkpoint, dict]:
    model = _dqn()
    callback = ResumableCheckpointCallback(tmp_path, save_freq=100)
    model.learn(100, callback=callback)
    checkpoint = Checkpoint.latest(tmp_path)
    assert checkpoint is not None and checkpoint.rng_path is not None
    saved = json.loads(checkpoint.rng_path.read_text(encoding="utf-8"))
    # The file holds the states at the save, i.e. those of the training process then.
    assert saved == json.loads(json.dumps(rng_states(model)))
    return checkpoint, saved


def test_resume_restores_every_generator_value_by_value(tmp_path: Path) -> None:
    checkpoint, saved = _train_to_checkpoint(tmp_path)
    assert checkpoint.rng_file == f"rl_model_rng_{checkpoint.num_timesteps}_steps.json"
    assert set(saved) >= {"python", "numpy", "torch", "action_space", "env"}
    assert saved["env"] is not None and len(saved["env"]) == 2

    # A fresh process: other seeds everywhere, a new env seeded differently (as --seed -1 would).
    random.seed(123)
    np.random.seed(123)  # noqa: NPY002
    th.manual_seed(123)
    resumed = load_checkpoint(DQN, checkpoint, make_vec_env("CartPole-v1", n_envs=2, seed=99))
    assert json.loads(json.dumps(rng_states(resumed))) == saved

    # The same draws as a process that restores the saved states itself.
    first = _draws(resumed)
    restore_rng_states(resumed, saved)
    assert _draws(resumed) == first


def test_resumed_training_continues_the_saved_streams(tmp_path: Path) -> None:
    checkpoint, _ = _train_to_checkpoint(tmp_path)
    runs = []
    for seed in (7, 8):  # the env of the resumed process is seeded differently each time
        np.random.seed(seed)  # noqa: NPY002
        resumed = load_checkpoint(DQN, checkpoint, make_vec_env("CartPole-v1", n_envs=2, seed=seed))
        resumed.learn(60, reset_num_timesteps=False)
        runs.append(resumed.replay_buffer.actions[: resumed.replay_buffer.pos].copy())
    np.testing.assert_array_equal(runs[0], runs[1])


def test_checkpoint_without_rng_file_still_loads(tmp_path: Path) -> None:
    checkpoint, _ = _train_to_checkpoint(tmp_path)
    old = Checkpoint(**{**checkpoint.__dict__, "rng_file": None})
    resumed = load_checkpoint(DQN, old, make_vec_env("CartPole-v1", n_envs=2, seed=1))
    assert resumed.num_timesteps == checkpoint.num_timesteps


def test_bad_rng_states_are_refused_naming_the_field(tmp_path: Path) -> None:
    checkpoint, saved = _train_to_checkpoint(tmp_path)
    model = _dqn()
    with pytest.raises(ValueError, match="rng states"):
        restore_rng_states(model, {"version": 0})
    with pytest.raises(ValueError, match="env generators"):
        restore_rng_states(model, {**saved, "env": saved["env"][:1]})
    # A state file names its bit generator; only numpy's bit generators are looked up, nothing else.
    named = [{**state, "bit_generator": "seed"} for state in saved["env"]]
    with pytest.raises(ValueError, match="bit_generator must be one of"):
        restore_rng_states(model, {**saved, "env": named})
    assert checkpoint.rng_path is not None
    checkpoint.rng_path.write_text("{not json", encoding="utf-8")
    with pytest.raises(ValueError, match="rng_file"):
        load_checkpoint(DQN, checkpoint, make_vec_env("CartPole-v1", n_envs=2, seed=1))


def test_fps_after_resume_counts_resumed_steps_and_time_only(tmp_path: Path) -> None:
    checkpoint, _ = _train_to_checkpoint(tmp_path)
    time.sleep(0.2)  # the "kill": time between the checkpoint and the resume
    resumed = load_checkpoint(DQN, checkpoint, make_vec_env("CartPole-v1", n_envs=2, seed=1))
    logs = tmp_path / "logs"
    resumed.set_logger(configure(str(logs), ["csv"]))
    timing = _Timing()
    before = time.time_ns()
    resumed.learn(80, reset_num_timesteps=False, callback=timing, log_interval=1)
    after = time.time_ns()

    at_start, start_time, steps = timing.at_start
    assert at_start == checkpoint.num_timesteps == steps
    assert before <= start_time <= after
    rows = (logs / "progress.csv").read_text(encoding="utf-8").splitlines()
    header = rows[0].split(",")
    first = dict(zip(header, rows[1].split(","), strict=True))
    elapsed = int(first["time/time_elapsed"])
    assert elapsed <= (after - before) / 1e9
    # fps is (steps since the resume) / (time since the resume): at most what the resumed steps allow.
    resumed_steps = int(first["time/total_timesteps"]) - checkpoint.num_timesteps
    assert 0 < resumed_steps <= 80 + 2
    assert int(first["time/fps"]) >= int(resumed_steps / ((after - before) / 1e9))
