"""Our algorithms in rl_zoo3's registries, with their Optuna search spaces.

:func:`register_algorithms` puts D3QN, DRQN and D3RQN into ``rl_zoo3.ALGOS`` (the dict that train, the
experiment manager and enjoy all read) and their samplers into
``rl_zoo3.hyperparams_opt.HYPERPARAMS_SAMPLER`` / ``HYPERPARAMS_CONVERTER``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import optuna
from rl_zoo3.hyperparams_opt import HYPERPARAMS_CONVERTER, HYPERPARAMS_SAMPLER, convert_offpolicy_params
from rl_zoo3.utils import ALGOS
from stable_baselines3.common.base_class import BaseAlgorithm

from sb3_ocean.registry import ALGORITHMS, algorithm_class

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


SAMPLERS: dict[str, tuple[Callable[..., dict[str, Any]], Callable[[dict[str, Any]], dict[str, Any]]]] = {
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
        sampler, converter = SAMPLERS[name]
        HYPERPARAMS_SAMPLER[name] = sampler
        # rl_zoo3 annotates its dict with the type of its first converter; any dict -> dict fits.
        HYPERPARAMS_CONVERTER[name] = converter  # type: ignore[assignment]
        registered[name] = algorithm
    return registered
