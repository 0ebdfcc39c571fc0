"""Running rl_zoo3's own ``train()`` and ``enjoy()`` with our algorithms, manager and fleets."""

from __future__ import annotations

import contextlib
import functools
import sys
from collections.abc import Iterator, Sequence
from typing import Any

from rl_zoo3.utils import ALGOS, StoreDict
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.vec_env import VecEnv

from sb3_ocean.common.literals import parse_literal
from sb3_ocean.zoo.algorithms import OCEAN_ALGORITHMS, register_algorithms
from sb3_ocean.zoo.fleet import FLEET_SETTINGS, FleetEpisodeReport, make_fleet_env
from sb3_ocean.zoo.manager import OceanExperimentManager, OceanOptions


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


def _store_literals(
    action: StoreDict, parser: Any, namespace: Any, values: Sequence[str], option_string: str | None = None
) -> None:
    # rl_zoo3's StoreDict passes each value of -params / --env-kwargs to eval(); parse data only.
    del parser
    parsed = {}
    for item in values:
        key, _, text = item.partition(":")
        parsed[key] = parse_literal(text, f"{option_string} {key}")
    setattr(namespace, action.dest, parsed)


@contextlib.contextmanager
def _literal_options() -> Iterator[None]:
    """While rl_zoo3 parses its command line, ``key:value`` options hold literals only (no eval)."""
    with _patched(StoreDict, "__call__", _store_literals):
        yield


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
    with (
        _patched(rl_zoo3.train, "ExperimentManager", manager),
        _argv(["sb3-ocean train", *zoo_argv]),
        _literal_options(),
    ):
        rl_zoo3.train.train()


def inference_only(algorithm: type[BaseAlgorithm]) -> type[BaseAlgorithm]:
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
        name: inference_only(ALGOS[name])
        for name in OCEAN_ALGORITHMS
        if issubclass(ALGOS[name], OffPolicyAlgorithm)
    }
    originals = {name: ALGOS[name] for name in inference}
    ALGOS.update(inference)
    try:
        with _argv(["sb3-ocean enjoy", *zoo_argv]), fleet_test_env(), _literal_options():
            rl_zoo3.enjoy.enjoy()
    finally:
        ALGOS.update(originals)


def _as_trained(env: VecEnv, stats_path: str | None, hyperparams: dict[str, Any] | None) -> VecEnv:
    """A fleet's test env wrapped as it was trained, as rl_zoo3's ``create_test_env`` wraps a single
    env: the run's ``vec_env_wrapper``, its ``VecNormalize`` statistics (frozen) and frame stack."""
    import os

    from rl_zoo3.utils import get_wrapper_class
    from stable_baselines3.common.vec_env import VecFrameStack, VecNormalize

    hyperparams = dict(hyperparams or {})
    wrapper = get_wrapper_class(hyperparams, "vec_env_wrapper")
    if wrapper is not None:
        env = wrapper(env)  # type: ignore[assignment, arg-type]
    if stats_path is None:
        return env
    if hyperparams.get("normalize"):
        path = os.path.join(stats_path, "vecnormalize.pkl")
        if not os.path.exists(path):
            raise ValueError(f"the run was trained with normalize, but {path} is missing")
        print("Loading running average")
        env = VecNormalize.load(path, env)
        env.training = False
        env.norm_reward = False
    n_stack = hyperparams.get("frame_stack", 0)
    if n_stack:
        env = VecFrameStack(env, n_stack)
    return env


@contextlib.contextmanager
def fleet_test_env() -> Iterator[None]:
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
        env = _as_trained(env, kwargs.get("stats_path"), kwargs.get("hyperparams"))
        return FleetEpisodeReport(env, n_vessels)

    with _patched(rl_zoo3.enjoy, "create_test_env", create):
        yield
