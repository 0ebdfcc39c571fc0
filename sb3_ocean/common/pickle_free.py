"""Pickle-free files for what SB3 pickles: replay buffers, ``VecNormalize`` statistics and model settings.

SB3 saves a replay buffer and ``VecNormalize`` as pickles, and the entries of a model zip's ``data``
that are not JSON (spaces, classes, schedules, ``train_freq``, the episode-info deque) as cloudpickles:
loading any of them runs whatever code the file's author put in it. The files written here hold the
same content as plain data, and reading them imports nothing and decodes no pickle:

- a replay buffer (:func:`save_replay_buffer`, :func:`load_replay_buffer`): an ``.npz`` archive of
  its arrays (``observations``, ``next_observations``, ``actions``, ``rewards``, ``dones``,
  ``timeouts``, and a :class:`~sb3_ocean.common.recurrent.SequenceReplayBuffer`'s ``episode_steps``
  and ``_next_episode_step``) with a JSON header (class, sizes, ``pos``, ``full``);
- ``VecNormalize`` statistics (:func:`save_vecnormalize`, :func:`load_vecnormalize`): an ``.npz``
  archive of the running means and variances with a JSON header (counts, ``clip_obs``, ``gamma``, ...);
- a model's settings (:func:`model_state`, :func:`load_training_model`): a JSON record of a plain form
  of every entry the model zip pickles, so that a model is rebuilt for training from that record, the
  zip's plain JSON and its ``.pth`` tensors (read with ``torch.load(weights_only=True)``).

``.npz`` archives are read with ``np.load(allow_pickle=False)``, so an object array is refused. A class
is named by module and name and looked up in a fixed table (:data:`REPLAY_BUFFER_CLASSES`, the
algorithm's own policies, :data:`~sb3_ocean.common.weights_only.WEIGHTS_ONLY_CLASSES`), never imported.
"""

from __future__ import annotations

import collections
import json
import math
import zipfile
from collections.abc import Mapping
from pathlib import Path
from typing import IO, Any

import numpy as np
import torch as th
from gymnasium import spaces
from rl_zoo3.utils import SimpleLinearSchedule
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.buffers import DictReplayBuffer, ReplayBuffer
from stable_baselines3.common.running_mean_std import RunningMeanStd
from stable_baselines3.common.save_util import is_json_serializable, load_from_zip_file, recursive_setattr
from stable_baselines3.common.type_aliases import TrainFreq
from stable_baselines3.common.utils import (
    ConstantSchedule,
    FloatSchedule,
    LinearSchedule,
    check_for_correct_spaces,
)
from stable_baselines3.common.vec_env import VecEnv, VecNormalize

from sb3_ocean.common.recurrent.buffers import SequenceReplayBuffer
from sb3_ocean.common.weights_only import WEIGHTS_ONLY_CLASSES

__all__ = [
    "MODEL_STATE_FORMAT",
    "REPLAY_BUFFER_CLASSES",
    "REPLAY_BUFFER_FORMAT",
    "VECNORMALIZE_FORMAT",
    "UnreadableFileError",
    "load_replay_buffer",
    "load_training_model",
    "load_vecnormalize",
    "model_state",
    "save_replay_buffer",
    "save_vecnormalize",
]

#: ``format`` of a replay-buffer archive's header.
REPLAY_BUFFER_FORMAT = "sb3-ocean replay buffer"
#: ``format`` of a ``VecNormalize`` archive's header.
VECNORMALIZE_FORMAT = "sb3-ocean vecnormalize"
#: ``format`` of a model-state record (:func:`model_state`).
MODEL_STATE_FORMAT = "sb3-ocean model state"
#: Version of the three layouts, bumped on incompatible changes.
FORMAT_VERSION = 1
#: Name of the JSON header inside an ``.npz`` archive (a uint8 array of UTF-8 text).
HEADER = "__header__"


def _dotted(cls: type) -> str:
    return f"{cls.__module__}.{cls.__qualname__}"


#: The replay buffer classes a buffer archive may name (by module and name).
REPLAY_BUFFER_CLASSES: dict[str, type[ReplayBuffer]] = {
    _dotted(cls): cls for cls in (ReplayBuffer, DictReplayBuffer, SequenceReplayBuffer)
}
#: The classes a ``policy_kwargs`` (or other settings) entry of a model state may name.
_SETTING_CLASSES: dict[str, type] = {_dotted(cls): cls for cls in WEIGHTS_ONLY_CLASSES.values()}


class UnreadableFileError(ValueError):
    """A file that is truncated, corrupt or not of the expected format (the message names it)."""


# -- .npz archives with a JSON header -----------------------------------------------------------------


def _write_archive(file: IO[bytes], header: dict[str, Any], arrays: Mapping[str, np.ndarray]) -> None:
    if HEADER in arrays:
        raise ValueError(f"an array may not be named {HEADER!r}")
    text = json.dumps(header, sort_keys=True, allow_nan=False).encode("utf-8")
    named: dict[str, Any] = {HEADER: np.frombuffer(text, dtype=np.uint8), **arrays}
    np.savez(file, **named)


def _read_archive(path: str | Path, expected_format: str) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    try:
        with np.load(path, allow_pickle=False) as archive:
            names = list(archive.files)
            if HEADER not in names:
                raise UnreadableFileError(f"{path} is not an {expected_format} file (no {HEADER})")
            header = json.loads(bytes(archive[HEADER]).decode("utf-8"))
            arrays = {name: archive[name] for name in names if name != HEADER}
    except UnreadableFileError:
        raise
    except (OSError, EOFError, zipfile.BadZipFile, ValueError, KeyError, UnicodeDecodeError) as error:
        # np.load's own ValueError is also what it raises for an object array (allow_pickle=False).
        detail = " ".join(str(error).split())[:160]
        raise UnreadableFileError(
            f"{path} is truncated or corrupt, or not an {expected_format} file "
            f"({type(error).__name__}: {detail})"
        ) from None
    if not isinstance(header, dict) or header.get("format") != expected_format:
        raise UnreadableFileError(f"{path} is not an {expected_format} file")
    if header.get("version") != FORMAT_VERSION:
        raise UnreadableFileError(
            f"{path} is version {header.get('version')!r} of the {expected_format} layout; this "
            f"sb3-ocean reads version {FORMAT_VERSION}"
        )
    return header, arrays


def _fill(target: np.ndarray, saved: np.ndarray, name: str, path: str | Path, expected_by: str) -> None:
    if target.shape != saved.shape or target.dtype != saved.dtype:
        raise ValueError(
            f"{path}: {name} holds {saved.dtype}{list(saved.shape)}, {expected_by} expects "
            f"{target.dtype}{list(target.shape)}: another shape (another env, buffer size or number of envs?)"
        )
    np.copyto(target, saved)


# -- replay buffers -----------------------------------------------------------------------------------


def _buffer_arrays(buffer: ReplayBuffer) -> dict[str, np.ndarray]:
    """Every array a buffer holds, by attribute (``name/key`` for the arrays of a Dict space)."""
    arrays: dict[str, np.ndarray] = {}
    for name, value in vars(buffer).items():
        if isinstance(value, np.ndarray):
            arrays[name] = value
        elif isinstance(value, dict) and value and all(isinstance(v, np.ndarray) for v in value.values()):
            for key, item in value.items():
                arrays[f"{name}/{key}"] = item
    return arrays


def _buffer_kwargs(buffer: ReplayBuffer) -> dict[str, Any]:
    return {"window_length": int(buffer.window_length)} if isinstance(buffer, SequenceReplayBuffer) else {}


def save_replay_buffer(buffer: ReplayBuffer, file: IO[bytes]) -> None:
    """Write ``buffer`` as an ``.npz`` archive (no pickle; :func:`load_replay_buffer` reads it).

    :param buffer: a buffer of :data:`REPLAY_BUFFER_CLASSES`
    :param file: a binary file opened for writing (e.g. from :func:`sb3_ocean.common.utils.atomic_write`)
    :raises ValueError: for another buffer class (its state may hold more than its arrays)
    """
    name = _dotted(type(buffer))
    if name not in REPLAY_BUFFER_CLASSES:
        raise ValueError(
            f"replay buffer class {name} has no pickle-free form; allowed: {', '.join(REPLAY_BUFFER_CLASSES)}"
        )
    header = {
        "format": REPLAY_BUFFER_FORMAT,
        "version": FORMAT_VERSION,
        "class": name,
        "buffer_size": int(buffer.buffer_size),  # per env slot, as SB3 stores it
        "n_envs": int(buffer.n_envs),
        "pos": int(buffer.pos),
        "full": bool(buffer.full),
        "optimize_memory_usage": bool(buffer.optimize_memory_usage),
        "handle_timeout_termination": bool(buffer.handle_timeout_termination),
        "kwargs": _buffer_kwargs(buffer),
    }
    _write_archive(file, header, _buffer_arrays(buffer))


def load_replay_buffer(
    path: str | Path,
    observation_space: spaces.Space,
    action_space: spaces.Space,
    device: th.device | str = "auto",
) -> ReplayBuffer:
    """Rebuild a replay buffer from a :func:`save_replay_buffer` archive, bit for bit.

    The buffer is built anew from the header (class, per-slot size, env slots, flags) and the model's
    spaces, then every array is copied in (shape and dtype must match what the class allocates), with
    ``pos`` and ``full``.

    :param path: the ``.npz`` file
    :param observation_space: the model's observation space
    :param action_space: the model's action space
    :param device: the device of the sampled tensors
    :return: the buffer
    :raises UnreadableFileError: for a truncated, corrupt or foreign file
    :raises ValueError: for arrays that do not fit the rebuilt buffer
    """
    header, arrays = _read_archive(path, REPLAY_BUFFER_FORMAT)
    cls = REPLAY_BUFFER_CLASSES.get(str(header.get("class")))
    if cls is None:
        raise ValueError(
            f"{path}: replay buffer class {header.get('class')!r} is not one of "
            f"{', '.join(REPLAY_BUFFER_CLASSES)}"
        )
    try:
        size, n_envs = int(header["buffer_size"]), int(header["n_envs"])
        pos, full = int(header["pos"]), bool(header["full"])
        flags = {key: bool(header[key]) for key in ("optimize_memory_usage", "handle_timeout_termination")}
        extra = dict(header.get("kwargs") or {})
    except (KeyError, TypeError, ValueError) as error:
        raise UnreadableFileError(f"{path}: the header lacks a readable {error}") from None
    allowed = {"window_length"} if issubclass(cls, SequenceReplayBuffer) else set()
    if set(extra) - allowed or not all(
        isinstance(v, int) and not isinstance(v, bool) for v in extra.values()
    ):
        raise ValueError(f"{path}: unexpected buffer arguments {sorted(extra)}")
    if size < 1 or n_envs < 1 or not 0 <= pos < size:
        raise ValueError(f"{path}: buffer_size {size}, n_envs {n_envs} and pos {pos} do not fit together")
    buffer = cls(
        size * n_envs, observation_space, action_space, device=device, n_envs=n_envs, **flags, **extra
    )
    expected = _buffer_arrays(buffer)
    if set(expected) != set(arrays):
        missing, unknown = sorted(set(expected) - set(arrays)), sorted(set(arrays) - set(expected))
        raise ValueError(f"{path}: arrays missing {missing}, unexpected {unknown}")
    for name, target in expected.items():
        _fill(target, arrays[name], name, path, "the rebuilt buffer")
    buffer.pos, buffer.full = pos, full
    return buffer


# -- VecNormalize -------------------------------------------------------------------------------------


def _rms(rms: Any, prefix: str, arrays: dict[str, np.ndarray]) -> float:
    arrays[f"{prefix}/mean"] = np.asarray(rms.mean, dtype=np.float64)
    arrays[f"{prefix}/var"] = np.asarray(rms.var, dtype=np.float64)
    return float(rms.count)


def save_vecnormalize(vec_normalize: VecNormalize, file: IO[bytes]) -> None:
    """Write ``VecNormalize`` statistics and settings as an ``.npz`` archive (no pickle).

    :param vec_normalize: the wrapper
    :param file: a binary file opened for writing
    """
    arrays: dict[str, np.ndarray] = {}
    counts: dict[str, float] = {"ret_rms": _rms(vec_normalize.ret_rms, "ret_rms", arrays)}
    kind = None
    obs_rms = getattr(vec_normalize, "obs_rms", None)
    if isinstance(obs_rms, dict):
        kind = "dict"
        for key, rms in obs_rms.items():
            counts[f"obs_rms/{key}"] = _rms(rms, f"obs_rms/{key}", arrays)
    elif obs_rms is not None:
        kind = "box"
        counts["obs_rms"] = _rms(obs_rms, "obs_rms", arrays)
    keys = vec_normalize.norm_obs_keys
    header = {
        "format": VECNORMALIZE_FORMAT,
        "version": FORMAT_VERSION,
        "training": bool(vec_normalize.training),
        "norm_obs": bool(vec_normalize.norm_obs),
        "norm_reward": bool(vec_normalize.norm_reward),
        "clip_obs": float(vec_normalize.clip_obs),
        "clip_reward": float(vec_normalize.clip_reward),
        "gamma": float(vec_normalize.gamma),
        "epsilon": float(vec_normalize.epsilon),
        "norm_obs_keys": None if keys is None else [str(key) for key in keys],
        "obs_rms": kind,
        "counts": counts,
    }
    _write_archive(file, header, arrays)


def _restore_rms(rms: RunningMeanStd, prefix: str, header: dict, arrays: dict, path: str | Path) -> None:
    for part in ("mean", "var"):
        name = f"{prefix}/{part}"
        if name not in arrays:
            raise ValueError(f"{path}: {name} is missing")
        _fill(getattr(rms, part), arrays[name], name, path, "this env's normalization")
    count = header["counts"].get(prefix)
    if not isinstance(count, int | float) or isinstance(count, bool) or not math.isfinite(count) or count < 0:
        raise ValueError(f"{path}: count of {prefix} must be a finite number >= 0, got {count!r}")
    rms.count = float(count)


def load_vecnormalize(path: str | Path, venv: VecEnv) -> VecNormalize:
    """``VecNormalize.load(path, venv)`` for a :func:`save_vecnormalize` archive: unpickles nothing.

    :param path: the ``.npz`` file
    :param venv: the env to wrap (its observation space must have the saved shapes)
    :return: the wrapper, with the saved statistics and settings (``training`` included)
    :raises UnreadableFileError: for a truncated, corrupt or foreign file
    :raises ValueError: for statistics that do not fit ``venv``
    """
    header, arrays = _read_archive(path, VECNORMALIZE_FORMAT)
    try:
        settings: dict[str, Any] = {
            "training": bool(header["training"]),
            "norm_obs": bool(header["norm_obs"]),
            "norm_reward": bool(header["norm_reward"]),
            "clip_obs": float(header["clip_obs"]),
            "clip_reward": float(header["clip_reward"]),
            "gamma": float(header["gamma"]),
            "epsilon": float(header["epsilon"]),
        }
        keys = header["norm_obs_keys"]
        kind = header["obs_rms"]
        if not isinstance(header["counts"], dict):
            raise TypeError("counts")
    except (KeyError, TypeError, ValueError) as error:
        raise UnreadableFileError(f"{path}: the header lacks a readable {error}") from None
    if keys is not None and not (isinstance(keys, list) and all(isinstance(k, str) for k in keys)):
        raise ValueError(f"{path}: norm_obs_keys must be a list of strings or null")
    vec_normalize = VecNormalize(venv, norm_obs_keys=keys, **settings)
    obs_rms = getattr(vec_normalize, "obs_rms", None)
    if kind != ("dict" if isinstance(obs_rms, dict) else None if obs_rms is None else "box"):
        raise ValueError(
            f"{path}: observation statistics of kind {kind!r} do not fit this env's observations"
        )
    if isinstance(obs_rms, dict):
        for key, rms in obs_rms.items():
            _restore_rms(rms, f"obs_rms/{key}", header, arrays, path)
    elif obs_rms is not None:
        _restore_rms(obs_rms, "obs_rms", header, arrays, path)
    _restore_rms(vec_normalize.ret_rms, "ret_rms", header, arrays, path)
    return vec_normalize


# -- model settings -----------------------------------------------------------------------------------

#: Zip entries that resuming resets: the envs are reset before training continues (SB3's
#: ``force_reset``), which sets all three anew.
RESET_ENTRIES = frozenset({"_last_obs", "_last_episode_starts", "_last_original_obs"})
#: Zip entries ``_setup_model`` rebuilds from plain ones (the learning rate, the exploration fractions,
#: the networks).
REBUILT_ENTRIES = frozenset(
    {"lr_schedule", "exploration_schedule", "batch_norm_stats", "batch_norm_stats_target"}
)


class _NoPlainForm(Exception):
    pass


def _encode_space(space: spaces.Space) -> dict[str, Any]:
    if isinstance(space, spaces.Box):
        return {"type": "Box", "low": space.low.tolist(), "high": space.high.tolist(),
                "shape": list(space.shape), "dtype": str(space.dtype)}  # fmt: skip
    if isinstance(space, spaces.Discrete):
        return {"type": "Discrete", "n": int(space.n), "start": int(space.start)}
    if isinstance(space, spaces.MultiDiscrete):
        return {"type": "MultiDiscrete", "nvec": space.nvec.tolist(), "start": space.start.tolist(),
                "dtype": str(space.dtype)}  # fmt: skip
    if isinstance(space, spaces.MultiBinary):
        return {"type": "MultiBinary", "n": np.asarray(space.n).tolist()}
    if isinstance(space, spaces.Dict):
        return {"type": "Dict", "spaces": [[key, _encode_space(sub)] for key, sub in space.spaces.items()]}
    raise _NoPlainForm(type(space).__name__)


def _decode_space(entry: Any) -> spaces.Space:
    kind = entry.get("type") if isinstance(entry, dict) else None
    if kind == "Box":
        dtype = np.dtype(str(entry["dtype"]))
        shape = tuple(int(n) for n in entry["shape"])
        low, high = np.array(entry["low"], dtype=dtype), np.array(entry["high"], dtype=dtype)
        return spaces.Box(low=low, high=high, shape=shape, dtype=dtype)
    if kind == "Discrete":
        return spaces.Discrete(int(entry["n"]), start=int(entry["start"]))
    if kind == "MultiDiscrete":
        dtype = np.dtype(str(entry["dtype"]))
        return spaces.MultiDiscrete(np.array(entry["nvec"]), dtype=dtype, start=np.array(entry["start"]))
    if kind == "MultiBinary":
        n = entry["n"]
        return spaces.MultiBinary(n if isinstance(n, int) else [int(k) for k in n])
    if kind == "Dict":
        return spaces.Dict({str(key): _decode_space(sub) for key, sub in entry["spaces"]})
    raise ValueError(f"unknown space type {kind!r}")


_SCHEDULES: dict[str, tuple[type, tuple[str, ...]]] = {
    "constant": (ConstantSchedule, ("val",)),
    "linear": (LinearSchedule, ("start", "end", "end_fraction")),
    "rl_zoo3_linear": (SimpleLinearSchedule, ("initial_value",)),
}


def _encode(value: Any) -> dict[str, Any]:
    """A plain, tagged form of one value (a one-key dict); :class:`_NoPlainForm` when there is none."""
    if isinstance(value, TrainFreq):  # a NamedTuple: before tuples
        return {":train_freq:": [int(value.frequency), value.unit.value]}
    if isinstance(value, tuple):
        return {":tuple:": [_encode(item) for item in value]}
    if isinstance(value, np.generic):
        return {":json:": value.item()}
    if isinstance(value, type):
        return {":class:": _dotted(value)}
    if isinstance(value, spaces.Space):
        return {":space:": _encode_space(value)}
    if isinstance(value, FloatSchedule):
        return {":schedule:": {"kind": "float", "of": _encode(value.value_schedule)}}
    for kind, (cls, fields) in _SCHEDULES.items():
        if type(value) is cls:
            return {":schedule:": {"kind": kind, **{f: float(getattr(value, f)) for f in fields}}}
    if isinstance(value, collections.deque):
        return {":deque:": {"maxlen": value.maxlen, "items": [_encode(item) for item in value]}}
    if isinstance(value, dict):
        if not all(isinstance(key, str) for key in value):
            raise _NoPlainForm("dict with non-string keys")
        return {":dict:": {key: _encode(item) for key, item in value.items()}}
    if isinstance(value, list):
        return {":list:": [_encode(item) for item in value]}
    if is_json_serializable(value):
        return {":json:": value}
    raise _NoPlainForm(type(value).__name__)


def _decode(entry: Any, classes: Mapping[str, type], where: str) -> Any:
    if not isinstance(entry, dict) or len(entry) != 1:
        raise ValueError(f"{where}: not a tagged value")
    ((tag, value),) = entry.items()
    if tag == ":json:":
        return value
    if tag == ":tuple:":
        return tuple(_decode(item, classes, where) for item in value)
    if tag == ":list:":
        return [_decode(item, classes, where) for item in value]
    if tag == ":dict:":
        return {str(key): _decode(item, classes, f"{where}[{key!r}]") for key, item in value.items()}
    if tag == ":deque:":
        return collections.deque(
            (_decode(item, classes, where) for item in value["items"]), maxlen=value["maxlen"]
        )
    if tag == ":train_freq:":
        frequency, unit = value
        return (int(frequency), str(unit))  # _setup_model makes it a TrainFreq
    if tag == ":class:":
        if value not in classes:
            raise ValueError(f"{where}: class {value} is not one of {', '.join(sorted(classes))}")
        return classes[value]
    if tag == ":space:":
        return _decode_space(value)
    if tag == ":schedule:":
        kind = value.get("kind")
        if kind == "float":
            return FloatSchedule(_decode(value["of"], classes, where))
        if kind not in _SCHEDULES:
            raise ValueError(f"{where}: unknown schedule {kind!r}")
        cls, fields = _SCHEDULES[kind]
        return cls(*(float(value[f]) for f in fields))
    raise ValueError(f"{where}: unknown tag {tag!r}")


def _saved_attributes(model: BaseAlgorithm) -> dict[str, Any]:
    """What ``model.save`` writes into the zip's ``data`` (SB3's selection)."""
    data = model.__dict__.copy()
    exclude = set(model._excluded_save_params())
    state_dicts, torch_variables = model._get_torch_save_params()
    exclude |= {name.split(".")[0] for name in [*state_dicts, *torch_variables]}
    return {key: value for key, value in data.items() if key not in exclude}


def model_state(model: BaseAlgorithm) -> dict[str, Any]:
    """A plain record of the entries ``model.save`` pickles into the zip, for :func:`load_training_model`.

    Spaces, classes (by module and name), ``train_freq``, SB3's and rl_zoo3's schedules, the
    episode-info deques and dicts or lists of those have a plain form; an entry without one is listed in
    ``"unsupported"`` (such a model can only be resumed by unpickling its zip). Entries that resuming
    resets or rebuilds (:data:`RESET_ENTRIES`, :data:`REBUILT_ENTRIES`) are left out.

    :param model: the model, at the moment its zip is saved
    :return: JSON-serialisable record
    """
    entries: dict[str, Any] = {}
    unsupported = []
    for key, value in _saved_attributes(model).items():
        if key in RESET_ENTRIES or key in REBUILT_ENTRIES or is_json_serializable(value):
            continue
        try:
            entries[key] = _encode(value)
        except _NoPlainForm:
            unsupported.append(key)
    return {
        "format": MODEL_STATE_FORMAT,
        "version": FORMAT_VERSION,
        "algorithm": type(model).__name__,
        "entries": entries,
        "unsupported": sorted(unsupported),
    }


def _read_zip_data(path: Path) -> dict[str, Any]:
    try:
        with zipfile.ZipFile(path) as archive:
            data = json.loads(archive.read("data").decode("utf-8"))
    except (
        OSError,
        EOFError,
        zipfile.BadZipFile,
        KeyError,
        json.JSONDecodeError,
        UnicodeDecodeError,
    ) as error:
        raise UnreadableFileError(
            f"model file {path} is truncated or corrupt, or not an SB3 model zip ({type(error).__name__})"
        ) from None
    if not isinstance(data, dict):
        raise UnreadableFileError(f"model file {path}: its data must be a JSON object")
    return data


def _is_pickle(value: Any) -> bool:
    return isinstance(value, dict) and ":serialized:" in value


def load_training_model(
    algorithm: type[BaseAlgorithm],
    path: str | Path,
    state: Mapping[str, Any],
    env: VecEnv,
    device: th.device | str = "auto",
    **kwargs: Any,
) -> BaseAlgorithm:
    """``algorithm.load(path, env=env, device=device, **kwargs)`` without unpickling anything.

    The steps are SB3's ``load``: the zip's data set on a model built without networks, ``kwargs`` over
    it, ``_setup_model()``, then the state dicts (policy, optimizer) and torch variables put back. The
    zip's plain JSON entries are taken as they are; each entry it pickled comes from ``state`` (what
    :func:`model_state` recorded when the zip was saved), except those resuming resets (the last
    observation: the envs are reset) or ``_setup_model`` rebuilds (schedules from their plain
    parameters). Tensors are read with ``torch.load(weights_only=True)``. The spaces must match
    ``env``'s, as in SB3.

    :param algorithm: the class that saved the zip
    :param path: the model zip
    :param state: the zip's :func:`model_state` record
    :param env: the training env
    :param device: where to put the model
    :param kwargs: attributes that replace the saved ones (``tensorboard_log``, ``verbose``, ...)
    :return: the model, ready to ``learn``
    :raises UnreadableFileError: for a truncated or corrupt zip
    :raises ValueError: for a record that does not fit the zip or names a class outside the allowed
        tables, or spaces that differ from ``env``'s
    """
    file = Path(path)
    data = _read_zip_data(file)
    if not isinstance(state, Mapping) or state.get("format") != MODEL_STATE_FORMAT:
        raise ValueError(f"model state for {file} is not an {MODEL_STATE_FORMAT} record")
    if state.get("version") != FORMAT_VERSION:
        raise ValueError(f"model state for {file} is version {state.get('version')!r}, not {FORMAT_VERSION}")
    if state.get("algorithm") != algorithm.__name__:
        raise ValueError(f"model state for {file} is of {state.get('algorithm')!r}, not {algorithm.__name__}")
    entries = state.get("entries")
    if not isinstance(entries, Mapping):
        raise ValueError(f"model state for {file} has no entries")
    policies = {_dotted(cls): cls for cls in algorithm.policy_aliases.values()}
    lookup: dict[str, Mapping[str, type]] = {
        "policy_class": policies,
        "replay_buffer_class": REPLAY_BUFFER_CLASSES,
    }
    plain: dict[str, Any] = {}
    decoded: dict[str, Any] = {}
    missing = []
    for key, value in data.items():
        if not _is_pickle(value):
            plain[key] = value
        elif key in RESET_ENTRIES:
            decoded[key] = None
        elif key in REBUILT_ENTRIES:
            continue
        elif key in entries:
            try:
                decoded[key] = _decode(entries[key], lookup.get(key, _SETTING_CLASSES), f"model state {key}")
            except (KeyError, TypeError, ValueError) as error:
                raise ValueError(f"model file {file}: {error}") from None
        else:
            missing.append(key)
    if missing:
        raise ValueError(
            f"model file {file}: {', '.join(sorted(missing))} have no pickle-free form in its model state; "
            "only SB3's load (unpickling the zip) can read them"
        )
    for key in ("policy_class", "observation_space", "action_space"):
        if key not in decoded:
            raise ValueError(f"model file {file}: its model state lacks {key}")
    policy_kwargs = decoded.get("policy_kwargs", plain.get("policy_kwargs")) or {}
    if not isinstance(policy_kwargs, dict):
        raise ValueError(f"model file {file}: policy_kwargs must be a mapping")
    policy_kwargs.pop("device", None)
    decoded["policy_kwargs"] = policy_kwargs
    if "policy_kwargs" in kwargs and kwargs["policy_kwargs"] != policy_kwargs:
        raise ValueError(
            f"the policy_kwargs given ({kwargs['policy_kwargs']}) differ from the saved ones "
            f"({policy_kwargs})"
        )
    env = algorithm._wrap_env(env, plain.get("verbose", 0))
    check_for_correct_spaces(env, decoded["observation_space"], decoded["action_space"])
    plain["n_envs"] = env.num_envs
    model = algorithm(policy=decoded["policy_class"], env=env, device=device, _init_setup_model=False)  # type: ignore[call-arg]
    # What SB3 never saves (the env, the device, the networks, the buffer) never comes from the file.
    excluded = set(model._excluded_save_params())
    model.__dict__.update({key: value for key, value in plain.items() if key not in excluded})
    model.__dict__.update({key: value for key, value in decoded.items() if key not in excluded})
    model.__dict__.update(kwargs)
    model._setup_model()
    try:
        _, params, torch_variables = load_from_zip_file(file, load_data=False, device=device)
    except ValueError as error:
        raise UnreadableFileError(f"model file {file} is truncated or corrupt ({error})") from None
    except Exception as error:  # torch's weights-only unpickler refuses anything but tensors
        raise ValueError(
            f"model file {file}: its .pth members are not plain tensors ({type(error).__name__})"
        ) from None
    model.set_parameters(params, exact_match=True, device=device)
    for name, value in (torch_variables or {}).items():
        if value is not None:
            recursive_setattr(model, f"{name}.data", value.data)
    if model.use_sde:
        model.policy.reset_noise()  # type: ignore[operator]
    return model
