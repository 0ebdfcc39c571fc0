"""Nothing is unpickled unless asked: evaluate, plan, enjoy, resume and reproduce; the pickle-free files.

A crafted file here carries a pickle whose loading creates a marker file (what a malicious file would
do, harmlessly). Each command is run on it as a user would: by default the marker never appears, and
with ``--trust-pickles`` (SB3's own loads) it does, which shows the crafted pickle is really read there.
"""

from __future__ import annotations

import base64
import contextlib
import io
import json
import os
import pickle
import shutil
import zipfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3 import DQN
from stable_baselines3.common.buffers import DictReplayBuffer
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.save_util import load_from_pkl, save_to_pkl
from stable_baselines3.common.vec_env import VecNormalize

from sb3_ocean import cli
from sb3_ocean.common import pickle_free
from sb3_ocean.common.checkpoints import (
    LATEST_MARKER,
    Checkpoint,
    PickledCheckpointError,
    ResumableCheckpointCallback,
    load_checkpoint,
)
from sb3_ocean.common.utils import atomic_write_json
from sb3_ocean.d3qn import D3QN
from sb3_ocean.d3rqn import D3RQN

th.set_num_threads(1)


class _Payload:
    """Unpickling this creates ``marker``."""

    def __init__(self, marker: Path) -> None:
        self.marker = str(marker)

    def __reduce__(self) -> tuple[Any, tuple[Path]]:
        return (Path.touch, (Path(self.marker),))


def _crafted_zip(path: Path, marker: Path) -> Path:
    """``path`` with its ``_last_obs`` entry replaced by the payload (rewritten in place)."""
    with zipfile.ZipFile(path) as archive:
        members = {name: archive.read(name) for name in archive.namelist()}
    data = json.loads(members["data"])
    payload = base64.b64encode(pickle.dumps(_Payload(marker))).decode()
    data["_last_obs"] = {":type:": "<class 'numpy.ndarray'>", ":serialized:": payload}
    members["data"] = json.dumps(data).encode()
    with zipfile.ZipFile(path, "w") as archive:
        for name, content in members.items():
            archive.writestr(name, content)
    return path


def _crafted_pickle(obj: Any, path: Path, marker: Path) -> Path:
    """``obj`` pickled to ``path`` with one more attribute: the payload."""
    obj.payload = _Payload(marker)
    try:
        save_to_pkl(path, obj)
    finally:
        del obj.payload
    return path


def _status(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    try:
        status = cli.main(argv)
    except SystemExit as exit_info:
        status = int(exit_info.code or 0)
    out = capsys.readouterr()
    return status, out.out, out.err


def _one_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


@contextlib.contextmanager
def _cwd(path: Path) -> Iterator[None]:
    previous = Path.cwd()
    os.chdir(path)
    try:
        yield
    finally:
        os.chdir(previous)


# -- the pickle-free files -------------------------------------------------------------------------


def _model(algorithm: type, **kwargs: Any) -> Any:
    return algorithm(
        "MlpPolicy",
        make_vec_env("CartPole-v1", n_envs=2, seed=0),
        learning_starts=20,
        train_freq=4,
        seed=0,
        device="cpu",
        **kwargs,
    )


def _trained(algorithm: type, steps: int, **kwargs: Any) -> Any:
    model = _model(algorithm, **kwargs)
    model.learn(steps)
    return model


def _assert_same_buffer(a: Any, b: Any) -> None:
    assert type(a) is type(b)
    for name in (
        "buffer_size",
        "n_envs",
        "pos",
        "full",
        "optimize_memory_usage",
        "handle_timeout_termination",
    ):
        assert getattr(a, name) == getattr(b, name), name
    names = ["observations", "next_observations", "actions", "rewards", "dones", "timeouts"]
    if hasattr(a, "episode_steps"):
        names += ["episode_steps", "_next_episode_step"]
        assert a.window_length == b.window_length
    for name in names:
        x, y = getattr(a, name, None), getattr(b, name, None)  # no next_observations when optimized
        if isinstance(x, dict):
            assert x.keys() == y.keys()
            pairs = [(x[key], y[key]) for key in x]
        else:
            pairs = [(x, y)]
        for left, right in pairs:
            if left is None:
                assert right is None, name
                continue
            assert left.dtype == right.dtype and left.shape == right.shape, name
            assert left.tobytes() == right.tobytes(), name  # bit for bit


@pytest.mark.parametrize(
    ("algorithm", "kwargs", "steps"),
    [
        (DQN, {"buffer_size": 500}, 240),
        (DQN, {"buffer_size": 100}, 240),  # wrapped around: full
        (
            DQN,
            {
                "buffer_size": 500,
                "optimize_memory_usage": True,
                "replay_buffer_kwargs": {"handle_timeout_termination": False},
            },
            120,
        ),
        (D3RQN, {"buffer_size": 100, "window_length": 4}, 240),  # the sequence buffer, full
    ],
    ids=["replay", "replay-full", "replay-optimized", "sequence-full"],
)
def test_the_replay_buffer_round_trips_bit_exactly(
    algorithm: type, kwargs: dict[str, Any], steps: int, tmp_path: Path
) -> None:
    model = _trained(algorithm, steps, **kwargs)
    buffer = model.replay_buffer
    assert buffer.full == (kwargs["buffer_size"] < steps)
    with (tmp_path / "buffer.npz").open("wb") as f:
        pickle_free.save_replay_buffer(buffer, f)
    loaded = pickle_free.load_replay_buffer(
        tmp_path / "buffer.npz", model.observation_space, model.action_space, device="cpu"
    )
    _assert_same_buffer(buffer, loaded)
    # and the same as SB3's pickle round trip
    model.save_replay_buffer(tmp_path / "buffer.pkl")
    _assert_same_buffer(load_from_pkl(tmp_path / "buffer.pkl"), loaded)


def test_a_dict_observation_buffer_round_trips(tmp_path: Path) -> None:
    space = spaces.Dict({"a": spaces.Box(-1, 1, (3,)), "b": spaces.Discrete(4)})
    buffer = DictReplayBuffer(10, space, spaces.Discrete(2), device="cpu", n_envs=2)
    rng = np.random.default_rng(0)
    for _ in range(7):
        obs = {"a": rng.random((2, 3), dtype=np.float32), "b": rng.integers(0, 4, (2, 1))}
        buffer.add(obs, obs, rng.integers(0, 2, (2, 1)), rng.random(2), rng.random(2) < 0.3, [{}, {}])
    with (tmp_path / "dict.npz").open("wb") as f:
        pickle_free.save_replay_buffer(buffer, f)
    loaded = pickle_free.load_replay_buffer(tmp_path / "dict.npz", space, spaces.Discrete(2), device="cpu")
    _assert_same_buffer(buffer, loaded)


def test_vecnormalize_statistics_round_trip(tmp_path: Path) -> None:
    env = VecNormalize(make_vec_env("CartPole-v1", n_envs=2, seed=0), clip_obs=7.0, gamma=0.9)
    env.reset()
    for _ in range(50):
        env.step(np.array([env.action_space.sample() for _ in range(2)]))
    with (tmp_path / "stats.npz").open("wb") as f:
        pickle_free.save_vecnormalize(env, f)
    loaded = pickle_free.load_vecnormalize(tmp_path / "stats.npz", make_vec_env("CartPole-v1", n_envs=2))
    for name in ("training", "norm_obs", "norm_reward", "clip_obs", "clip_reward", "gamma", "epsilon"):
        assert getattr(loaded, name) == getattr(env, name), name
    for a, b in ((env.obs_rms, loaded.obs_rms), (env.ret_rms, loaded.ret_rms)):
        assert a.mean.tobytes() == b.mean.tobytes() and a.var.tobytes() == b.var.tobytes()
        assert a.count == b.count
    obs = np.ones((2, 4), dtype=np.float32)
    np.testing.assert_array_equal(env.normalize_obs(obs), loaded.normalize_obs(obs))
    with pytest.raises(ValueError, match="shape"):  # another env's observations
        pickle_free.load_vecnormalize(tmp_path / "stats.npz", make_vec_env("Pendulum-v1", n_envs=2))


def test_an_object_array_in_an_archive_is_refused_unread(tmp_path: Path) -> None:
    marker = tmp_path / "ran"
    model = _trained(DQN, 40, buffer_size=100)
    with (tmp_path / "buffer.npz").open("wb") as f:
        pickle_free.save_replay_buffer(model.replay_buffer, f)
    with np.load(tmp_path / "buffer.npz") as archive:
        arrays = {name: archive[name] for name in archive.files}
    arrays["rewards"] = np.array([_Payload(marker)], dtype=object)
    np.savez(tmp_path / "crafted.npz", **arrays)
    with pytest.raises(pickle_free.UnreadableFileError, match=r"crafted\.npz"):
        pickle_free.load_replay_buffer(tmp_path / "crafted.npz", model.observation_space, model.action_space)
    assert not marker.exists()


def test_a_setting_without_a_plain_form_is_named(tmp_path: Path) -> None:
    model = _trained(DQN, 40, buffer_size=100)
    model.custom = object()  # saved by SB3 as a pickle, with no plain form
    model.save(tmp_path / "m.zip")
    state = pickle_free.model_state(model)
    assert state["unsupported"] == ["custom"]
    with pytest.raises(ValueError, match="custom have no pickle-free form"):
        pickle_free.load_training_model(DQN, tmp_path / "m.zip", state, make_vec_env("CartPole-v1", n_envs=2))


# -- resuming --------------------------------------------------------------------------------------


def _legacy(checkpoint: Checkpoint, model: Any, marker: Path | None = None) -> Checkpoint:
    """The checkpoint as an older version wrote it: SB3's replay-buffer pickle, no model state."""
    name = checkpoint.model_file.replace("_steps.zip", "_legacy_buffer.pkl")
    if marker is None:
        model.save_replay_buffer(checkpoint.folder / name)
    else:
        _crafted_pickle(model.replay_buffer, checkpoint.folder / name, marker)
    return Checkpoint(**{**checkpoint.__dict__, "replay_buffer_file": name, "state_file": None})


@pytest.mark.parametrize(
    ("algorithm", "kwargs"),
    [(DQN, {"exploration_fraction": 1.0}), (D3RQN, {"window_length": 4})],
    ids=["dqn", "d3rqn"],
)
def test_a_pickle_free_resume_continues_as_the_pickled_one(
    algorithm: type, kwargs: dict[str, Any], tmp_path: Path
) -> None:
    model = _model(algorithm, buffer_size=300, **kwargs)
    callback = ResumableCheckpointCallback(tmp_path, save_freq=1_000)
    model.learn(160, callback=callback)  # the checkpoint at the end: the state in memory
    checkpoint = Checkpoint.latest(tmp_path)
    assert checkpoint is not None and checkpoint.pickled_files == []
    assert Path(str(checkpoint.replay_buffer_file)).suffix == ".npz"
    legacy = _legacy(checkpoint, model)
    assert legacy.pickled_files == [legacy.model_file, str(legacy.replay_buffer_file)]
    with pytest.raises(PickledCheckpointError, match="--trust-pickles"):
        load_checkpoint(algorithm, legacy, make_vec_env("CartPole-v1", n_envs=2, seed=1))

    resumed = []
    for which, trust in ((checkpoint, False), (legacy, True)):
        run = load_checkpoint(
            algorithm, which, make_vec_env("CartPole-v1", n_envs=2, seed=9), trust_pickles=trust
        )
        assert run.num_timesteps == 160 and run.exploration_rate == model.exploration_rate
        assert list(run.ep_info_buffer) == list(model.ep_info_buffer)
        run.learn(120, reset_num_timesteps=False)
        resumed.append(run)
    pickle_free_run, pickled_run = resumed
    assert pickle_free_run.num_timesteps == pickled_run.num_timesteps == 280
    assert pickle_free_run._n_updates == pickled_run._n_updates > 0
    assert pickle_free_run.exploration_rate == pickled_run.exploration_rate
    assert pickle_free_run.train_freq == pickled_run.train_freq
    _assert_same_buffer(pickle_free_run.replay_buffer, pickled_run.replay_buffer)
    for (name, a), (_, b) in zip(
        pickle_free_run.policy.state_dict().items(), pickled_run.policy.state_dict().items(), strict=True
    ):
        assert th.equal(a, b), name
    optimizers = (pickle_free_run.policy.optimizer.state_dict(), pickled_run.policy.optimizer.state_dict())
    for state_a, state_b in zip(
        optimizers[0]["state"].values(), optimizers[1]["state"].values(), strict=True
    ):
        assert all(th.equal(state_a[key], state_b[key]) for key in state_a)


def test_resume_reads_no_pickle_of_the_checkpoint(tmp_path: Path) -> None:
    marker = tmp_path / "ran"
    model = _model(DQN, buffer_size=300)
    callback = ResumableCheckpointCallback(tmp_path / "ckpt", save_freq=1_000)
    model.learn(80, callback=callback)
    checkpoint = Checkpoint.latest(tmp_path / "ckpt")
    assert checkpoint is not None
    _crafted_zip(checkpoint.model_path, marker)
    resumed = load_checkpoint(DQN, checkpoint, make_vec_env("CartPole-v1", n_envs=2, seed=1))
    resumed.learn(40, reset_num_timesteps=False)
    assert resumed.num_timesteps == 120
    assert not marker.exists()
    # SB3's load of the same zip runs the payload
    DQN.load(checkpoint.model_path)
    assert marker.exists()


# -- the commands ----------------------------------------------------------------------------------

TRAIN = ["train", "--algo", "dqn", "--env", "CartPole-v1", "--num-threads", "1", "--verbose", "0",
         "--eval-freq", "-1", "-f", "logs"]  # fmt: skip
PARAMS = ["-params", "learning_starts:50", "buffer_size:500", "train_freq:4", "gradient_steps:1"]


def test_train_resume_refuses_pickle_only_checkpoints_unless_trusted(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    with _cwd(tmp_path):
        status, _, err = _status([*TRAIN, "-n", "120", "--save-freq", "60", "--seed", "0", *PARAMS], capsys)
        assert status == 0, err
        run = tmp_path / "logs" / "dqn" / "CartPole-v1_1"
        checkpoint = Checkpoint.latest(run)
        assert checkpoint is not None and checkpoint.pickled_files == []

        # A crafted zip in a checkpoint of this version: resumed, its pickle never read.
        zip_marker = tmp_path / "zip_ran"
        _crafted_zip(checkpoint.model_path, zip_marker)
        status, _, err = _status([*TRAIN, "-n", "180", "--save-freq", "60", "--resume", str(run)], capsys)
        assert status == 0, err
        assert not zip_marker.exists()

        # A checkpoint of an older version (a .pkl replay buffer, no model state): refused.
        checkpoint = Checkpoint.latest(run)
        assert checkpoint is not None
        model = DQN.load(checkpoint.model_path)
        _crafted_zip(checkpoint.model_path, zip_marker)
        pkl_marker = tmp_path / "pkl_ran"
        model.replay_buffer = pickle_free.load_replay_buffer(
            checkpoint.replay_buffer_path, model.observation_space, model.action_space
        )
        legacy = _legacy(checkpoint, model, marker=pkl_marker)
        atomic_write_json(run / LATEST_MARKER, legacy.to_json())
        before = sorted(p.name for p in run.rglob("*"))
        status, _, err = _status([*TRAIN, "-n", "240", "--resume", str(run)], capsys)
        line = _one_line(err)
        assert status == cli.USAGE_ERROR
        assert f"--resume: checkpoint in {run} holds {legacy.model_file}, {legacy.replay_buffer_file}" in line
        assert "as pickles only" in line and "--trust-pickles" in line
        assert not zip_marker.exists() and not pkl_marker.exists()
        assert sorted(p.name for p in run.rglob("*")) == before  # nothing written

        status, _, err = _status([*TRAIN, "--trust-pickles", "-n", "120"], capsys)
        assert status == cli.USAGE_ERROR and "--trust-pickles applies to --resume only" in _one_line(err)
        status, _, err = _status([*TRAIN, "-n", "240", "--resume", str(run), "--trust-pickles"], capsys)
        assert status == 0, err
        assert zip_marker.exists() and pkl_marker.exists()
        assert DQN.load(run / "CartPole-v1.zip").num_timesteps == 240


def test_enjoy_loads_weights_only_and_the_statistics_copy(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    with _cwd(tmp_path):
        status, _, err = _status([*TRAIN, "-n", "100", "--seed", "0", *PARAMS, "normalize:True"], capsys)
        assert status == 0, err
        stats = tmp_path / "logs" / "dqn" / "CartPole-v1_1" / "CartPole-v1"
        assert (stats / "vecnormalize.pkl").is_file() and (stats / "vecnormalize.npz").is_file()
        enjoy = ["enjoy", "--algo", "dqn", "--env", "CartPole-v1", "-f", "logs", "--no-render", "-n", "30"]
        status, out, err = _status(enjoy, capsys)
        assert status == 0, err
        assert "vecnormalize.npz (no pickle)" in out and "Episode Reward" in out

        zip_marker, pkl_marker = tmp_path / "zip_ran", tmp_path / "pkl_ran"
        _crafted_zip(stats.parent / "CartPole-v1.zip", zip_marker)
        genuine = VecNormalize.load(str(stats / "vecnormalize.pkl"), make_vec_env("CartPole-v1"))
        _crafted_pickle(genuine, stats / "vecnormalize.pkl", pkl_marker)
        status, _, err = _status(enjoy, capsys)
        assert status == 0, err
        assert not zip_marker.exists() and not pkl_marker.exists()

        (stats / "vecnormalize.npz").unlink()  # a run folder of another tool: only the pickle
        status, _, err = _status(enjoy, capsys)
        line = _one_line(err)
        assert status == cli.USAGE_ERROR
        assert "vecnormalize.pkl is a pickle" in line and "--trust-pickles" in line
        assert not zip_marker.exists() and not pkl_marker.exists()

        status, out, err = _status([*enjoy, "--trust-pickles"], capsys)
        assert status == 0, err
        assert zip_marker.exists() and pkl_marker.exists()


@pytest.fixture(scope="module")
def survey_model(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from sb3_ocean.envs import USVSamplingEnv
    from sb3_ocean.envs.settings import load_setting

    env = USVSamplingEnv(load_setting("single_barrier", season="summer"), scenario_pool_size=1)
    path = tmp_path_factory.mktemp("model") / "d3qn.zip"
    D3QN("MlpPolicy", env, buffer_size=100, learning_starts=10, seed=0, device="cpu").save(path)
    return path


def test_evaluate_loads_weights_only_unless_trusted(
    survey_model: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    marker = tmp_path / "ran"
    crafted = _crafted_zip(Path(shutil.copy(survey_model, tmp_path / "crafted.zip")), marker)
    evaluate = ["evaluate", "--model", f"d3qn:{crafted}", "--settings", "single_barrier", "--seasons",
                "summer", "--n-scenarios", "1"]  # fmt: skip
    threads = th.get_num_threads()
    try:
        tables = []
        for extra in ([], ["--weights-only"]):
            status, out, err = _status([*evaluate, *extra], capsys)
            assert status == 0, err
            tables.append(out)
            assert not marker.exists()
        status, _, err = _status([*evaluate, "--weights-only", "--trust-pickles"], capsys)
        assert status == cli.USAGE_ERROR and "exclude each other" in _one_line(err)
        status, out, err = _status([*evaluate, "--trust-pickles"], capsys)
        assert status == 0, err
        assert marker.exists()
    finally:
        th.set_num_threads(threads)
    assert "| D3QN |" in out and tables[0] == tables[1] == out  # the same table either way


@pytest.mark.slow  # builds a D3QN for the plan's env and plans twice
def test_plan_loads_weights_only_unless_trusted(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from test_io import oisst
    from test_plan import plan_args

    from sb3_ocean.envs import USVSamplingEnv

    forecast = oisst(tmp_path / "oisst.nc", offset=0.3)
    marker = tmp_path / "ran"
    path = tmp_path / "d3qn.zip"
    D3QN("MlpPolicy", USVSamplingEnv(scenario_pool_size=1), buffer_size=100, learning_starts=10, seed=0).save(
        path
    )
    _crafted_zip(path, marker)
    outputs = []
    for extra in ([], ["--trust-pickles"]):
        out = tmp_path / f"plan{len(outputs)}.csv"
        status, stdout, err = _status(
            plan_args(forecast, "--start", "125,17", "--model", f"d3qn:{path}", "--out", str(out), *extra),
            capsys,
        )
        assert status == 0, err
        assert "(D3QN)" in stdout
        assert marker.exists() == bool(extra)
        outputs.append(out.read_text(encoding="utf-8"))
    assert outputs[0] == outputs[1]  # the same waypoints


def test_reproduce_resumes_without_unpickling_and_refuses_old_checkpoints(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from test_reproduce import _Crash

    from sb3_ocean.experiments import training

    run = training.TrainRun("single", "winter", "d3qn", 0, episodes=6, checkpoint_every=40)
    real = training._train_env
    monkeypatch.setattr(training, "_train_env", lambda r, m: _Crash(real(r, m), after=50))
    with pytest.raises(KeyboardInterrupt):
        training.train_run(run, str(tmp_path))
    monkeypatch.setattr(training, "_train_env", real)
    folder = run.folder(tmp_path) / "checkpoints"
    checkpoint = Checkpoint.latest(folder)
    assert checkpoint is not None and 40 <= checkpoint.num_timesteps < 50
    saved_at = checkpoint.num_timesteps

    zip_marker, pkl_marker = tmp_path / "zip_ran", tmp_path / "pkl_ran"
    _crafted_zip(checkpoint.model_path, zip_marker)
    backup = tmp_path / "backup"
    shutil.copytree(folder, backup)
    record = training.train_run(run, str(tmp_path))  # resumed from the crafted zip, which is never unpickled
    assert record["resumed_from"] == saved_at and record["num_timesteps"] == 120
    assert not zip_marker.exists()

    # The same checkpoint as an older version wrote it, in a folder whose run is not finished.
    (run.folder(tmp_path) / "run.json").unlink()
    shutil.rmtree(folder)
    shutil.copytree(backup, folder)
    checkpoint = Checkpoint.latest(folder)
    assert checkpoint is not None
    model = D3QN.load(checkpoint.model_path)
    zip_marker.unlink()
    model.replay_buffer = pickle_free.load_replay_buffer(
        checkpoint.replay_buffer_path, model.observation_space, model.action_space
    )
    legacy = _legacy(checkpoint, model, marker=pkl_marker)
    atomic_write_json(folder / LATEST_MARKER, legacy.to_json())
    attempts = sorted(run.folder(tmp_path).glob("attempt*"))
    with pytest.raises(PickledCheckpointError, match="--trust-pickles"):
        training.train_run(run, str(tmp_path))
    assert sorted(run.folder(tmp_path).glob("attempt*")) == attempts  # refused before writing
    assert not zip_marker.exists() and not pkl_marker.exists()
    record = training.train_run(run, str(tmp_path), trust_pickles=True)
    assert record["resumed_from"] == saved_at and record["num_timesteps"] == 120
    assert zip_marker.exists() and pkl_marker.exists()


def test_the_help_says_what_trusting_risks(capsys: pytest.CaptureFixture[str]) -> None:
    for command in ("evaluate", "plan", "enjoy", "train", "reproduce"):
        with pytest.raises(SystemExit):
            cli.main([command, "--help"])
        text = " ".join(capsys.readouterr().out.split())
        assert "--trust-pickles" in text, command
        assert "unpickling runs any code its author put in a file" in text, command


def test_writes_stay_atomic(tmp_path: Path) -> None:
    # A failing write of the pickle-free buffer leaves the previous file and no temporary behind.
    from sb3_ocean.common.utils import atomic_write

    model = _trained(DQN, 40, buffer_size=100)
    target = tmp_path / "buffer.npz"
    atomic_write(target, lambda f: pickle_free.save_replay_buffer(model.replay_buffer, f))
    before = target.read_bytes()

    def crash(f: io.BufferedWriter) -> None:
        pickle_free.save_replay_buffer(model.replay_buffer, f)
        raise RuntimeError("killed mid-write")

    with pytest.raises(RuntimeError):
        atomic_write(target, crash)
    assert target.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["buffer.npz"]
