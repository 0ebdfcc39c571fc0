"""The ``sb3-ocean`` command.

Each subcommand is one function decorated with :func:`subcommand`, which registers it (name, help,
arguments) in :data:`SUBCOMMANDS`; :func:`build_parser` and :func:`main` read only that table. A new
subcommand is added by writing one such function (in this module or one imported by it).

``train``, ``optimize`` and ``enjoy`` delegate to rl_zoo3 (:mod:`sb3_ocean.zoo`). Their options are
declared here with units and defaults, checked before anything heavy starts, and forwarded to rl_zoo3.
Usage errors (unknown algorithm, env id, hyperparameter, missing file) are one line on stderr with
exit status 2; ``--traceback`` shows the full trace instead.
"""

from __future__ import annotations

import argparse
import difflib
import importlib
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NoReturn

#: Exit status for usage errors (as argparse uses).
USAGE_ERROR = 2

DEFAULT_ALGO = "d3rqn"
DEFAULT_ENV = "sb3_ocean/USVSampling-v0"


class UsageError(ValueError):
    """A bad command line or configuration; reported as one line with exit status 2."""


class _Parser(argparse.ArgumentParser):
    """``ArgumentParser`` whose errors are one line (no usage dump), exit status 2."""

    def error(self, message: str) -> NoReturn:
        self.exit(USAGE_ERROR, f"{self.prog}: error: {message}\n")


class _Formatter(argparse.ArgumentDefaultsHelpFormatter, argparse.RawDescriptionHelpFormatter):
    """Show defaults after each option's help and keep the description's line breaks."""


@dataclass(frozen=True)
class Subcommand:
    """One ``sb3-ocean`` subcommand.

    :param name: the word after ``sb3-ocean``
    :param help: one line for ``sb3-ocean --help``
    :param add_arguments: declares the subcommand's options on its parser
    :param run: runs it on the parsed arguments and returns the exit status
    """

    name: str
    help: str
    add_arguments: Callable[[argparse.ArgumentParser], None]
    run: Callable[[argparse.Namespace], int]


#: name -> subcommand, in registration order (the order of ``sb3-ocean --help``).
SUBCOMMANDS: dict[str, Subcommand] = {}


def subcommand(
    name: str, *, help: str, arguments: Callable[[argparse.ArgumentParser], None]
) -> Callable[[Callable[[argparse.Namespace], int]], Callable[[argparse.Namespace], int]]:
    """Register the decorated function as subcommand ``name``; its docstring is the long help.

    :param name: the subcommand's name
    :param help: one-line summary
    :param arguments: function adding the subcommand's options to its parser
    :return: the decorator
    """

    def register(run: Callable[[argparse.Namespace], int]) -> Callable[[argparse.Namespace], int]:
        if name in SUBCOMMANDS:
            raise ValueError(f"subcommand {name!r} is registered twice")
        SUBCOMMANDS[name] = Subcommand(name=name, help=help, add_arguments=arguments, run=run)
        return run

    return register


def build_parser() -> argparse.ArgumentParser:
    """The ``sb3-ocean`` parser with one sub-parser per registered subcommand."""
    from sb3_ocean import __version__

    parser = _Parser(
        prog="sb3-ocean",
        description="Train, tune and run survey-vessel sampling agents (D3QN, DRQN, D3RQN) with rl_zoo3.",
        formatter_class=_Formatter,
    )
    parser.add_argument("--version", action="version", version=f"sb3-ocean {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for command in SUBCOMMANDS.values():
        run_doc = (command.run.__doc__ or command.help).strip()
        child = sub.add_parser(
            command.name, help=command.help, description=run_doc, formatter_class=_Formatter
        )
        command.add_arguments(child)
        child.add_argument(
            "--traceback",
            action="store_true",
            help="show the full Python traceback on errors (for bug reports)",
        )
    from sb3_ocean import cli_plan

    cli_plan.add_parser(sub).add_argument("--traceback", action="store_true",
                                          help="show the full Python traceback on errors (for bug reports)")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``sb3-ocean`` console script.

    :param argv: arguments without the program name (default: ``sys.argv[1:]``)
    :return: exit status (0 success, 2 usage error)
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help(sys.stderr)
        return USAGE_ERROR
    try:
        if args.command == "plan":
            from sb3_ocean import cli_plan

            return cli_plan.run(args)
        return SUBCOMMANDS[args.command].run(args)
    except (ValueError, FileNotFoundError) as error:
        if args.traceback:
            raise
        message = " ".join(str(error).split())
        print(f"sb3-ocean {args.command}: error: {message}", file=sys.stderr)
        return USAGE_ERROR


# ---------------------------------------------------------------------------------------------------
# Shared options and checks
# ---------------------------------------------------------------------------------------------------


def _key_value(text: str) -> str:
    # rl_zoo3 parses "key:value" itself (value eval()ed as Python); only the shape is checked here.
    key, sep, value = text.partition(":")
    if not sep or not key.isidentifier() or not value:
        raise argparse.ArgumentTypeError(f"expected key:value (e.g. learning_rate:5e-4), got {text!r}")
    return text


def _add_algo_env(parser: argparse.ArgumentParser, seed: int = -1) -> None:
    parser.add_argument(
        "--algo",
        default=DEFAULT_ALGO,
        help="algorithm: d3qn, drqn, d3rqn (this package) or any rl_zoo3 name (dqn, qrdqn, ppo, ...)",
    )
    parser.add_argument(
        "--env",
        default=DEFAULT_ENV,
        help="gymnasium env id: sb3_ocean/USVSampling-v0, sb3_ocean/USVSamplingBarrier-v0, a fleet setting "
        "(sb3_ocean/USVFleet2-v0, sb3_ocean/USVFleet2Barrier-v0, sb3_ocean/USVFleet5-v0, "
        "sb3_ocean/USVFleet5Barrier-v0) or any registered id (CartPole-v1, CartPoleNoVel-v1, ...)",
    )
    parser.add_argument(
        "--env-kwargs",
        nargs="+",
        type=_key_value,
        metavar="KEY:VALUE",
        help="env constructor arguments, overriding the config's env_kwargs (values are Python literals)",
    )
    parser.add_argument(
        "--gym-packages",
        nargs="+",
        default=[],
        metavar="MODULE",
        help="extra modules to import so that they register env ids (sb3_ocean is always imported)",
    )
    parser.add_argument("--device", default="auto", help="PyTorch device: cpu, cuda, cuda:1 or auto")
    parser.add_argument(
        "--num-threads",
        type=int,
        default=-1,
        help="PyTorch CPU threads (-1: PyTorch's default; 1 is fastest on CPU)",
    )
    parser.add_argument(
        "--seed",
        type=int,
        default=seed,
        help="random seed (-1: draw one and print it)" if seed < 0 else "random seed",
    )
    parser.add_argument("--verbose", type=int, default=1, choices=[0, 1, 2], help="0 quiet, 1 info, 2 debug")


def _add_config(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "-conf",
        "--conf-file",
        default=None,
        help="hyperparameter file (rl_zoo3 YAML keyed by env id); default zoo_configs/<algo>.yml of "
        "sb3-ocean, or rl_zoo3's own file for algorithms sb3-ocean does not configure",
    )
    parser.add_argument(
        "-params",
        "--hyperparams",
        nargs="+",
        type=_key_value,
        metavar="KEY:VALUE",
        help="override config entries, e.g. learning_rate:1e-3 batch_size:32 (values are Python literals)",
    )
    parser.add_argument(
        "-n",
        "--n-timesteps",
        type=int,
        default=-1,
        help="environment steps to train, summed over env slots (a 21-step episode of a 2-vessel fleet "
        "counts 42); -1: the config's n_timesteps (Table 1: 10,000 episodes)",
    )
    parser.add_argument(
        "-f", "--log-folder", default="logs", help="folder for models, checkpoints and monitor files"
    )
    parser.add_argument(
        "--vec-env",
        default="dummy",
        choices=["dummy", "subproc"],
        help="VecEnv class for n_envs > 1 (not fleets)",
    )
    parser.add_argument(
        "--eval-episodes", type=int, default=5, help="episodes per evaluation (per env slot for fleets)"
    )
    parser.add_argument(
        "--n-eval-envs", type=int, default=1, help="environments (or fleets) used for evaluation"
    )


def _add_train(parser: argparse.ArgumentParser) -> None:
    _add_algo_env(parser)
    _add_config(parser)
    parser.add_argument(
        "--eval-env-kwargs",
        nargs="+",
        type=_key_value,
        metavar="KEY:VALUE",
        help="env arguments for evaluation only",
    )
    parser.add_argument(
        "-tb", "--tensorboard-log", default="", help="TensorBoard folder; runs land in <dir>/<env>/<ALGO>_<k>"
    )
    parser.add_argument(
        "--eval-freq",
        type=int,
        default=25000,
        help="evaluate every N environment steps (rl_zoo3 divides N by n_envs); -1: no evaluation",
    )
    parser.add_argument(
        "--save-freq",
        type=int,
        default=-1,
        help="write a crash-safe checkpoint (model, replay buffer, normalization) every N environment "
        "steps, summed over env slots; -1: none (the final model is always saved)",
    )
    parser.add_argument(
        "--keep-checkpoints", type=int, default=2, help="number of newest checkpoints kept on disk (>= 1)"
    )
    parser.add_argument(
        "--resume",
        nargs="?",
        const="latest",
        default=None,
        metavar="RUN_DIR",
        help="continue an interrupted run from its newest checkpoint, with the same step count, "
        "exploration rate and replay buffer; RUN_DIR is <log-folder>/<algo>/<env>_<k> (without it: "
        "the newest such run with a checkpoint); hyperparameters come from the checkpoint except those "
        "given again with -params",
    )
    parser.add_argument(
        "--save-replay-buffer", action="store_true", help="also save the replay buffer beside the final model"
    )
    parser.add_argument(
        "--log-interval",
        type=int,
        default=-1,
        help="log every N episodes (off-policy) or rollouts (on-policy); -1: the algorithm's default",
    )
    parser.add_argument("-P", "--progress", action="store_true", help="show a progress bar (tqdm and rich)")
    parser.add_argument("-uuid", "--uuid", action="store_true", help="add a unique id to the run folder name")
    parser.add_argument(
        "--no-hparams",
        action="store_true",
        help="do not record the hyperparameters in TensorBoard's HPARAMS tab",
    )
    parser.add_argument(
        "--storage", default=None, help="with --study-name and --trial-id: Optuna storage to read"
    )
    parser.add_argument("--study-name", default=None, help="with --storage and --trial-id: study to read")
    parser.add_argument(
        "--trial-id",
        type=int,
        default=None,
        help="train with the hyperparameters of this trial of --study-name",
    )


def _add_optimize(parser: argparse.ArgumentParser) -> None:
    _add_algo_env(parser)
    _add_config(parser)
    parser.add_argument(
        "--n-trials",
        type=int,
        default=20,
        help="trials this process runs (each trains for --n-timesteps steps)",
    )
    parser.add_argument(
        "--max-total-trials",
        type=int,
        default=None,
        help="stop when the shared study holds this many trials (all processes together); "
        "overrides --n-trials",
    )
    parser.add_argument(
        "--n-jobs", type=int, default=1, help="trials run in parallel threads in this process"
    )
    parser.add_argument("--sampler", default="tpe", choices=["tpe", "random"], help="Optuna sampler")
    parser.add_argument(
        "--pruner", default="median", choices=["median", "halving", "none"], help="Optuna pruner"
    )
    parser.add_argument(
        "--n-startup-trials", type=int, default=10, help="random trials before the sampler and pruner start"
    )
    parser.add_argument(
        "--n-evaluations",
        type=int,
        default=None,
        help="evaluations per trial, for pruning (default: one per 100,000 steps, at least one)",
    )
    parser.add_argument(
        "--storage",
        default=None,
        help="shared study storage: a journal file ending in .log (several processes or machines on one "
        "file system) or an RDB URL such as sqlite:///study.db or postgresql://host/db; default: in memory",
    )
    parser.add_argument(
        "--study-name",
        default=None,
        help="study name; required with --storage so that workers join the same study",
    )
    parser.add_argument(
        "--optimization-log-path", default=None, help="folder for each trial's evaluations and best model"
    )
    parser.add_argument(
        "--optim-plots", action="store_true", help="open Optuna's plots when done (needs plotly)"
    )


def _add_enjoy(parser: argparse.ArgumentParser) -> None:
    _add_algo_env(parser, seed=0)
    parser.add_argument("-f", "--folder", default="logs", help="log folder the model was trained into")
    parser.add_argument(
        "--exp-id", type=int, default=0, help="run number <env>_<k> (0: the newest; -1: no run folder)"
    )
    parser.add_argument("-n", "--n-timesteps", type=int, default=1000, help="environment steps to play")
    parser.add_argument("--n-envs", type=int, default=1, help="environments (or fleets) played at once")
    parser.add_argument("--no-render", action="store_true", help="do not render (headless machines, tests)")
    parser.add_argument(
        "--stochastic",
        action="store_true",
        help="sample actions (epsilon-greedy) instead of the greedy policy",
    )
    parser.add_argument("--load-best", action="store_true", help="play best_model.zip of the evaluations")
    parser.add_argument(
        "--load-checkpoint",
        type=int,
        default=None,
        metavar="STEPS",
        help="play the checkpoint taken at STEPS",
    )
    parser.add_argument("--load-last-checkpoint", action="store_true", help="play the newest checkpoint")
    parser.add_argument(
        "--reward-log", default="", help="folder for a monitor file of the played episodes (empty: none)"
    )
    parser.add_argument("-P", "--progress", action="store_true", help="show a progress bar (tqdm and rich)")


def _check_algo(algo: str) -> None:
    from rl_zoo3.utils import ALGOS

    from sb3_ocean import zoo

    if algo in zoo.UNAVAILABLE_ALGORITHMS:
        raise UsageError(f"algorithm {algo!r} is not available: {zoo.UNAVAILABLE_ALGORITHMS[algo]}")
    if algo not in ALGOS:
        close = difflib.get_close_matches(algo, list(ALGOS), n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise UsageError(f"unknown algorithm {algo!r}{hint}; available: {', '.join(sorted(ALGOS))}")


def _check_env(env_id: str, gym_packages: Sequence[str]) -> None:
    import gymnasium as gym

    for module in gym_packages:
        try:
            importlib.import_module(module)
        except ImportError as error:
            raise UsageError(f"--gym-packages: cannot import {module!r} ({error})") from error
    if env_id not in gym.registry:
        close = difflib.get_close_matches(env_id, list(gym.registry), n=1)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        raise UsageError(f"unknown env id {env_id!r}{hint}")


def _check_config(conf_file: str | None, algo: str, env_id: str) -> str | None:
    import yaml

    from sb3_ocean import zoo

    if conf_file is None:
        default = zoo.default_config_file(algo)
        if default is None:
            return None  # rl_zoo3's own hyperparams/<algo>.yml
        conf_file = str(default)
    path = Path(conf_file)
    if path.suffix not in (".yml", ".yaml", ".py"):
        # rl_zoo3 also accepts an importable module holding a `hyperparams` dict.
        try:
            module = importlib.import_module(conf_file)
        except ImportError as error:
            raise UsageError(
                f"--conf-file {conf_file!r} is neither a .yml/.yaml/.py file nor a module"
            ) from error
        if not isinstance(getattr(module, "hyperparams", None), dict):
            raise UsageError(f"--conf-file module {conf_file!r} has no 'hyperparams' dict")
        return conf_file
    if not path.is_file():
        raise UsageError(f"--conf-file {conf_file} does not exist")
    if path.suffix == ".py":
        return conf_file
    try:
        content = yaml.safe_load(path.read_text(encoding="utf-8"))
    except yaml.YAMLError as error:
        raise UsageError(f"--conf-file {conf_file} is not valid YAML: {error}") from error
    if not isinstance(content, dict):
        raise UsageError(f"--conf-file {conf_file} must map env ids to hyperparameters")
    if env_id not in content and "default" not in content:
        raise UsageError(
            f"--conf-file {conf_file} has no entry for {env_id!r} and no 'default' entry; "
            f"it configures: {', '.join(map(str, content))}"
        )
    return conf_file


def _forward(args: argparse.Namespace, flags: Sequence[tuple[str, str]]) -> list[str]:
    """rl_zoo3 arguments for the attributes ``flags`` names (attribute, rl_zoo3 flag)."""
    argv: list[str] = []
    for attribute, flag in flags:
        value: Any = getattr(args, attribute)
        if value is None or value is False or value == "":
            continue
        if value is True:
            argv.append(flag)
        elif isinstance(value, list):
            if value:
                argv += [flag, *map(str, value)]
        else:
            argv += [flag, str(value)]
    return argv


_COMMON_FLAGS = (
    ("algo", "--algo"),
    ("env", "--env"),
    ("env_kwargs", "--env-kwargs"),
    ("device", "--device"),
    ("num_threads", "--num-threads"),
    ("seed", "--seed"),
    ("verbose", "--verbose"),
)
_CONFIG_FLAGS = (
    ("hyperparams", "-params"),
    ("n_timesteps", "-n"),
    ("log_folder", "-f"),
    ("vec_env", "--vec-env"),
    ("eval_episodes", "--eval-episodes"),
    ("n_eval_envs", "--n-eval-envs"),
)


def _prepare(args: argparse.Namespace) -> list[str]:
    """Register our algorithms and envs, check algo / env / config, return the shared zoo arguments."""
    from sb3_ocean import zoo

    zoo.prepare_zoo()
    _check_algo(args.algo)
    _check_env(args.env, args.gym_packages)
    gym_packages = ["sb3_ocean", *(module for module in args.gym_packages if module != "sb3_ocean")]
    return [*_forward(args, _COMMON_FLAGS), "--gym-packages", *gym_packages]


def _check_storage(storage: str | None, study_name: str | None) -> None:
    if storage is None:
        return
    if not (storage.endswith(".log") or "://" in storage):
        raise UsageError(f"--storage must be a journal file ending in .log or an RDB URL, got {storage!r}")
    if study_name is None:
        raise UsageError("--storage needs --study-name, so that every worker joins the same study")


# ---------------------------------------------------------------------------------------------------
# Subcommands
# ---------------------------------------------------------------------------------------------------


@subcommand(
    "train", help="train an agent through rl_zoo3 (checkpoints, resume, TensorBoard)", arguments=_add_train
)
def train(args: argparse.Namespace) -> int:
    """Train an agent with rl_zoo3, hyperparameters from zoo_configs/<algo>.yml (the paper's Table 1).

    The model lands in <log-folder>/<algo>/<env>_<k>/<env>.zip, TensorBoard runs in
    <tensorboard-log>/<env>/<ALGO>_<k> ('/' in env ids becomes '-'). Example:

      sb3-ocean train --algo d3rqn --env sb3_ocean/USVSampling-v0 -tb runs --save-freq 20000 -P
      sb3-ocean train --algo d3rqn --env sb3_ocean/USVSampling-v0 -tb runs --save-freq 20000 --resume
    """
    from sb3_ocean import zoo

    shared = _prepare(args)
    conf = _check_config(args.conf_file, args.algo, args.env)
    if args.trial_id is not None and (args.storage is None or args.study_name is None):
        raise UsageError("--trial-id needs --storage and --study-name")
    _check_storage(args.storage, args.study_name)
    if args.save_freq == 0 or args.save_freq < -1:
        raise UsageError(f"--save-freq must be a positive number of steps or -1, got {args.save_freq}")
    if args.resume is not None and args.resume != "latest" and not Path(args.resume).is_dir():
        raise UsageError(f"--resume: run folder {args.resume} does not exist")
    options = zoo.OceanOptions(
        resume=args.resume, keep_checkpoints=args.keep_checkpoints, hparams=not args.no_hparams
    )
    argv = [*shared, *_forward(args, _CONFIG_FLAGS)]
    argv += _forward(
        args,
        (
            ("eval_env_kwargs", "--eval-env-kwargs"),
            ("tensorboard_log", "-tb"),
            ("eval_freq", "--eval-freq"),
            ("save_freq", "--save-freq"),
            ("save_replay_buffer", "--save-replay-buffer"),
            ("log_interval", "--log-interval"),
            ("progress", "-P"),
            ("uuid", "-uuid"),
            ("storage", "--storage"),
            ("study_name", "--study-name"),
            ("trial_id", "--trial-id"),
        ),
    )
    if conf is not None:
        argv += ["-conf", conf]
    zoo.run_train(argv, options)
    return 0


@subcommand(
    "optimize",
    help="tune hyperparameters with Optuna through rl_zoo3 (shareable study)",
    arguments=_add_optimize,
)
def optimize(args: argparse.Namespace) -> int:
    """Search hyperparameters with Optuna (rl_zoo3's -optimize), starting from zoo_configs/<algo>.yml.

    Several processes or machines work on one study when they share --storage and --study-name:

      sb3-ocean optimize --algo d3qn --env CartPole-v1 -n 20000 --storage study.log --study-name d3qn-cp
    """
    from sb3_ocean import zoo

    shared = _prepare(args)
    conf = _check_config(args.conf_file, args.algo, args.env)
    _check_storage(args.storage, args.study_name)
    argv = [*shared, "-optimize", *_forward(args, _CONFIG_FLAGS)]
    argv += _forward(
        args,
        (
            ("n_trials", "--n-trials"),
            ("max_total_trials", "--max-total-trials"),
            ("n_jobs", "--n-jobs"),
            ("sampler", "--sampler"),
            ("pruner", "--pruner"),
            ("n_startup_trials", "--n-startup-trials"),
            ("n_evaluations", "--n-evaluations"),
            ("storage", "--storage"),
            ("study_name", "--study-name"),
            ("optimization_log_path", "--optimization-log-path"),
        ),
    )
    if not args.optim_plots:
        argv.append("--no-optim-plots")
    if conf is not None:
        argv += ["-conf", conf]
    zoo.run_train(argv)
    return 0


@subcommand("enjoy", help="play a trained agent through rl_zoo3", arguments=_add_enjoy)
def enjoy(args: argparse.Namespace) -> int:
    """Load a model trained by `sb3-ocean train` and play it, printing each episode's return.

    sb3-ocean enjoy --algo d3rqn --env sb3_ocean/USVSampling-v0 -f logs --no-render -n 210
    """
    from huggingface_sb3 import EnvironmentName
    from rl_zoo3.utils import get_model_path

    from sb3_ocean import zoo

    shared = _prepare(args)
    try:
        get_model_path(
            args.exp_id,
            args.folder,
            args.algo,
            EnvironmentName(args.env),
            args.load_best,
            args.load_checkpoint,
            args.load_last_checkpoint,
        )
    except (AssertionError, ValueError) as error:
        raise UsageError(f"no trained model to play: {error}") from error
    argv = [
        *shared,
        *_forward(
            args,
            (
                ("folder", "-f"),
                ("exp_id", "--exp-id"),
                ("n_timesteps", "-n"),
                ("n_envs", "--n-envs"),
                ("no_render", "--no-render"),
                ("stochastic", "--stochastic"),
                ("load_best", "--load-best"),
                ("load_checkpoint", "--load-checkpoint"),
                ("load_last_checkpoint", "--load-last-checkpoint"),
                ("reward_log", "--reward-log"),
                ("progress", "-P"),
            ),
        ),
    ]
    zoo.run_enjoy(argv)
    return 0


# ---------------------------------------------------------------------------------------------------
# Evaluation, scenarios and the demo (thin wrappers: the work is in sb3_ocean.experiments and .ocean)
# ---------------------------------------------------------------------------------------------------


def _model_spec(text: str) -> tuple[str, str]:
    algo, sep, path = text.partition(":")
    if not sep or not algo or not path:
        raise argparse.ArgumentTypeError(f"expected ALGO:PATH (e.g. d3rqn:logs/best_model.zip), got {text!r}")
    return algo.lower(), path


def _add_evaluate(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--model",
        nargs="+",
        type=_model_spec,
        default=[],
        metavar="ALGO:PATH",
        help="saved models with their algorithm (dqn, d3qn, drqn, d3rqn), e.g. d3rqn:logs/best_model.zip; "
        "PATH may hold {row}, {setting} and {season}, filled in per table cell",
    )
    parser.add_argument(
        "--planner",
        nargs="+",
        default=[],
        metavar="NAME",
        help="planners: random, lawnmower, greedy_eta, greedy_variance, genetic",
    )
    parser.add_argument(
        "--settings",
        nargs="+",
        default=["single"],
        metavar="SETTING",
        help="table rows: the paper's rows (single, single_obs, dual, dual_obs, five, five_obs), "
        "setting names of envs/ (single_barrier_free, ...) or setting YAML paths",
    )
    parser.add_argument(
        "--seasons", nargs="+", default=["winter"], metavar="SEASON",
        help="seasons: spring, summer, autumn, winter (one table each)",
    )
    parser.add_argument(
        "--n-scenarios",
        type=int,
        default=100,
        help="held-out scenarios per cell, the first N of the season's evaluation seed stream "
        "(the paper's 100 groups)",
    )
    parser.add_argument(
        "--seed", type=int, default=0, help="evaluation seed (random starts, sensor noise, random planner)"
    )
    parser.add_argument(
        "--metric",
        default="analysis_rmse",
        help="tabulated metric: analysis_rmse (K), reduction_percent (%%), background_rmse (K), "
        "trace_ratio, dfs, episode_return, illegal_moves, ...",
    )
    parser.add_argument("--csv", default=None, metavar="FILE", help="also write the tables as one CSV file")
    parser.add_argument(
        "--out", default=None, metavar="DIR",
        help="also write <season>.md and <season>.csv tables and one JSON file per cell into DIR",
    )
    parser.add_argument(
        "--scenario-cache", default=None, metavar="DIR",
        help="keep generated scenarios in DIR (about 1.1 MB each) for later runs",
    )


def _add_scenario(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", required=True, metavar="FILE", help="netCDF scenario file to write (CF-1.8)")
    generate = parser.add_argument_group("generate (the embedded nature run and its degraded forecast)")
    generate.add_argument(
        "--season", default=None,
        help="spring, summer, autumn or winter (generate: default winter; convert: default inferred "
        "from the start month)",
    )
    generate.add_argument("--seed", type=int, default=None, help="generator seed (exclusive with --index)")
    generate.add_argument(
        "--index", type=int, default=None,
        help="scenario number in the --split seed stream (default 0 when --seed is not given)",
    )
    generate.add_argument(
        "--split", default=None, choices=["train", "eval"],
        help="seed stream of --index: train (the env's training pool) or eval (held-out; default)",
    )
    convert = parser.add_argument_group(
        "convert (CF netCDF products: OISST, GHRSST, CMEMS, ROMS, HYCOM, ...)"
    )
    convert.add_argument("--truth", default=None, metavar="FILE", help="truth / nature-run netCDF file")
    convert.add_argument(
        "--background", default=None, metavar="FILE",
        help="forecast netCDF file; without it, --truth must be a scenario file or --background-start "
        "must be given (the truth lagged in time)",
    )
    convert.add_argument("--variable", default=None, help="SST variable of --truth (default: searched)")
    convert.add_argument("--background-variable", default=None, help="SST variable of --background")
    convert.add_argument(
        "--box", nargs=4, type=float, default=None, metavar=("LON_MIN", "LON_MAX", "LAT_MIN", "LAT_MAX"),
        help="target box, cell edges in degrees (default: the source's extent)",
    )
    convert.add_argument(
        "--resolution", type=float, default=None, help="target cell size, degrees (default: the source's)"
    )
    parser.add_argument(
        "--start", default=None,
        help="window start, ISO time (e.g. 2021-01-05T00:00); convert: where the window is read from "
        "(default the truth's first time); generate: the time origin written to the file",
    )
    convert.add_argument(
        "--background-start", default=None,
        help="time of the first background frame, ISO (default --start; earlier: a lagged forecast)",
    )


def _add_demo(parser: argparse.ArgumentParser) -> None:
    from sb3_ocean.experiments import demo as demo_module

    parser.add_argument("--out", default="results/demo", metavar="DIR", help="folder for every file written")
    parser.add_argument(
        "--env", default="sb3_ocean/USVSampling-v0", choices=list(demo_module.DEMO_ENVS),
        help="survey env to train on (its training scenario pool)",
    )
    parser.add_argument(
        "--reward", default=demo_module.DEFAULT_REWARD, choices=list(demo_module.DEMO_REWARDS),
        help="training reward: paper (eq. 10-12, time-gradient eta) or assimilation (drop of the analysis "
        "error variance, truth-free); docs/demo.md has the measurements behind the default",
    )
    parser.add_argument(
        "--timesteps", type=int, default=demo_module.DEFAULT_TIMESTEPS,
        help="training steps (20 per episode); the default takes about 3 CPU minutes with evaluation "
        "and figures",
    )
    parser.add_argument(
        "--n-eval-scenarios", type=int, default=100,
        help="held-out test scenarios (evaluation seed stream 0..N-1; the paper's 100 groups)",
    )
    parser.add_argument(
        "--n-validation-scenarios", type=int, default=10,
        help=f"scenarios of the evaluations during training (evaluation stream from index "
        f"{demo_module.VALIDATION_START}, disjoint from the test scenarios)",
    )
    parser.add_argument("--n-evaluations", type=int, default=5, help="validation evaluations during training")
    parser.add_argument("--seed", type=int, default=0, help="seed of the model, training env and evaluation")
    parser.add_argument("--device", default="auto", help="PyTorch device of the training: cpu, cuda, auto")
    parser.add_argument("--num-threads", type=int, default=1, help="PyTorch CPU threads (1 is fastest here)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar during training")
    parser.add_argument("--verbose", type=int, default=1, choices=[0, 1, 2],
                        help="0 quiet, 1 progress lines, 2 also SB3's training log")


def _evaluation_rows(settings: Sequence[str]) -> list[tuple[str, str | None]]:
    """(table row, setting or None) for each --settings entry."""
    from sb3_ocean.envs.settings import list_settings
    from sb3_ocean.experiments.tables import PAPER_ROWS

    by_setting = {setting: row for row, setting in PAPER_ROWS.items()}
    rows: list[tuple[str, str | None]] = []
    for name in settings:
        if name in PAPER_ROWS:
            rows.append((name, None))
        elif name in by_setting:
            rows.append((by_setting[name], None))
        elif Path(name).suffix in (".yml", ".yaml"):
            if not Path(name).is_file():
                raise UsageError(f"--settings: file {name} does not exist")
            rows.append((Path(name).stem, name))
        else:
            allowed = [*PAPER_ROWS, *list_settings()]
            raise UsageError(
                f"--settings: unknown setting {name!r}; allowed: {', '.join(allowed)} or a YAML path"
            )
    if len({row for row, _ in rows}) != len(rows):
        raise UsageError(f"--settings names one table row twice: {' '.join(settings)}")
    return rows


@subcommand(
    "evaluate",
    help="score models and planners by assimilation on held-out scenarios; paper-style tables",
    arguments=_add_evaluate,
)
def evaluate(args: argparse.Namespace) -> int:
    """Run models and planners on held-out scenarios, assimilate their samples, print the tables.

    Each (setting, season, policy) cell surveys the first --n-scenarios scenarios of the season's
    evaluation seed stream (never seen in training), assimilates the samples into the background and
    scores the analysis against the truth. One Markdown table per season goes to stdout (mean ± standard
    error; the best entry of each row in bold; the background RMSE, RMSE_raw, in the caption):

      sb3-ocean evaluate --planner random lawnmower --n-scenarios 100
      sb3-ocean evaluate --model d3rqn:results/demo/best_model.zip --planner random --csv table.csv
      sb3-ocean evaluate --model d3rqn:runs/{setting}_{season}/best_model.zip --settings single dual \\
          --seasons winter summer --planner random --out results/tables
    """
    import time

    from sb3_ocean.experiments.evaluation import METRICS
    from sb3_ocean.experiments.grid import ALGORITHMS, GridCell, evaluate_cell, grid_tables, write_result
    from sb3_ocean.ocean.scenario import SEASONS
    from sb3_ocean.planners import PLANNERS

    if not args.model and not args.planner:
        raise UsageError("nothing to evaluate: give --model ALGO:PATH and/or --planner NAME")
    if args.n_scenarios < 1:
        raise UsageError(f"--n-scenarios must be >= 1, got {args.n_scenarios}")
    if args.seed < 0:
        raise UsageError(f"--seed must be >= 0, got {args.seed}")
    if args.metric not in METRICS:
        raise UsageError(f"--metric must be one of {', '.join(METRICS)}, got {args.metric!r}")
    for season in args.seasons:
        if season not in SEASONS:
            raise UsageError(f"--seasons: unknown season {season!r}; allowed: {', '.join(SEASONS)}")
    algos = [algo for algo, _ in args.model]
    for algo in algos:
        if algo not in ALGORITHMS:
            raise UsageError(f"--model: unknown algorithm {algo!r}; allowed: {', '.join(ALGORITHMS)}")
    if len(set(algos)) != len(algos):
        raise UsageError("--model: give each algorithm once (it names the table column)")
    for name in args.planner:
        if name in ALGORITHMS:
            raise UsageError(f"--planner {name!r} is an algorithm: give it as --model {name}:PATH")
        if name not in PLANNERS:
            close = difflib.get_close_matches(name, PLANNERS, n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise UsageError(f"--planner: unknown planner {name!r}{hint}; allowed: {', '.join(PLANNERS)}")
    if len(set(args.planner)) != len(args.planner):
        raise UsageError("--planner: give each planner once")
    rows = _evaluation_rows(args.settings)
    cells = []
    for season in args.seasons:
        for row, setting in rows:
            fields = {"row": row, "setting": setting if setting is not None else "", "season": season}
            for algo, template in args.model:
                path = template.format(**fields) if "{" in template else template
                if not Path(path).is_file():
                    raise UsageError(f"--model {algo}: file {path} does not exist")
                cells.append(GridCell(row, season, algo, model_path=path, n_scenarios=args.n_scenarios,
                                      seed=args.seed, setting=setting))
            for name in args.planner:
                cells.append(GridCell(row, season, name, n_scenarios=args.n_scenarios, seed=args.seed,
                                      setting=setting))
    results = []
    for k, cell in enumerate(cells, 1):
        start = time.perf_counter()
        result = evaluate_cell(cell, scenario_cache=args.scenario_cache)
        s = result.summary["analysis_rmse"]
        print(f"[{k}/{len(cells)}] {cell.season} {cell.row} {cell.policy}: analysis RMSE {s.mean:.5f} "
              f"± {s.sem:.5f} K ({time.perf_counter() - start:.1f} s)", file=sys.stderr, flush=True)
        if args.out is not None:
            write_result(result, args.out)
        results.append(result)
    tables = grid_tables(results, metric=args.metric)
    for table in tables.values():
        print(table.to_markdown())
        if args.out is not None:
            table.write(args.out)
    if args.csv is not None:
        lines: list[str] = []
        for season, table in tables.items():
            body = table.to_csv().splitlines()
            if not lines:
                lines.append("season," + body[0])
            lines += [f"{season},{line}" for line in body[1:]]
        Path(args.csv).write_text("\n".join(lines) + "\n", encoding="utf-8")
    return 0


@subcommand(
    "scenario",
    help="generate a scenario or convert netCDF products into one (netCDF out)",
    arguments=_add_scenario,
)
def scenario(args: argparse.Namespace) -> int:
    """Write a scenario file (truth, background, sea and barrier masks) that surveys and evaluations read.

    Generate one from the embedded generator (a nature run and its degraded forecast, deterministic per
    season and seed), or convert a truth and a forecast product (any CF netCDF SST; Kelvin, 0-360
    longitudes and curvilinear grids handled) onto a regular grid:

      sb3-ocean scenario --season summer --index 3 --split eval --out summer_eval_3.nc
      sb3-ocean scenario --truth oisst.nc --background forecast.nc --box 124 129 16 21 \\
          --start 2021-01-05 --out january.nc
    """
    from sb3_ocean.ocean.generator import generate_scenario, scenario_seed
    from sb3_ocean.ocean.io import convert, write_scenario
    from sb3_ocean.ocean.scenario import SEASONS

    out = Path(args.out)
    if out.suffix != ".nc":
        raise UsageError(f"--out must be a netCDF file ending in .nc, got {args.out}")
    if args.season is not None and args.season not in SEASONS:
        raise UsageError(f"--season must be one of {', '.join(SEASONS)}, got {args.season!r}")
    if args.truth is not None:
        given = [flag for flag, value in (("--seed", args.seed), ("--index", args.index),
                                          ("--split", args.split)) if value is not None]
        if given:
            raise UsageError(f"{', '.join(given)} generate a scenario; they do not apply with --truth")
        inputs = [args.truth] if args.background is None else [args.truth, args.background]
        for path in inputs:
            if not Path(path).is_file():
                raise UsageError(f"input file {path} does not exist")
        options = {
            "variable": args.variable,
            "background_variable": args.background_variable,
            "box": None if args.box is None else tuple(args.box),
            "resolution": args.resolution,
            "start": args.start,
            "background_start": args.background_start,
            "season": args.season,
        }
        result = convert(inputs, out, **{k: v for k, v in options.items() if v is not None})
        origin = "converted from " + " and ".join(inputs)
    else:
        given = [flag for flag, value in (("--background", args.background), ("--variable", args.variable),
                                          ("--background-variable", args.background_variable),
                                          ("--box", args.box), ("--resolution", args.resolution),
                                          ("--background-start", args.background_start))
                 if value is not None]
        if given:
            raise UsageError(f"{', '.join(given)} convert netCDF products: give --truth FILE too")
        if args.seed is not None and (args.index is not None or args.split is not None):
            raise UsageError("give either --seed or --index/--split, not both")
        season = args.season or "winter"
        if args.seed is not None:
            if args.seed < 0:
                raise UsageError(f"--seed must be >= 0, got {args.seed}")
            seed = args.seed
            origin = f"generated, {season} seed {seed}"
        else:
            index = 0 if args.index is None else args.index
            split = args.split or "eval"
            if index < 0:
                raise UsageError(f"--index must be >= 0, got {index}")
            seed = scenario_seed(split, season, index)
            origin = f"generated, {season} {split} scenario {index} (seed {seed})"
        result = generate_scenario(season, seed)
        write_scenario(result, out, start=args.start)
    ny, nx = result.shape
    print(f"wrote {out}: {origin}; {result.n_frames} truth frames, {len(result.background)} background "
          f"frames, {nx} x {ny} cells, {int(result.sea.sum())} sea cells, season {result.season}")
    return 0


@subcommand(
    "demo",
    help="train D3RQN briefly and compare its paths with random and lawnmower ones by assimilation",
    arguments=_add_demo,
)
def demo(args: argparse.Namespace) -> int:
    """Train D3RQN on the default survey, evaluate it against random and lawnmower paths, report.

    D3RQN trains on sb3_ocean/USVSampling-v0's training scenarios (Table 1 hyperparameters) with
    validation evaluations by analysis RMSE, keeps the best model, and is evaluated beside random and
    lawnmower paths on held-out scenarios: survey, assimilation, analysis RMSE against the truth. It
    prints the paper-style table and a verdict line computed from the paired differences, and writes
    results.json, summary.md, table.md/.csv and the figures training.png, paths.png, survey.png and
    rmse.png into --out. See docs/demo.md.

      sb3-ocean demo --out results/demo
      sb3-ocean demo --timesteps 2000 --n-eval-scenarios 10 --out /tmp/demo     # a quick look
    """
    from sb3_ocean.experiments.demo import DemoConfig, metrics_markdown, run_demo

    config = DemoConfig(
        out_dir=args.out,
        env_id=args.env,
        reward=args.reward,
        timesteps=args.timesteps,
        n_eval_scenarios=args.n_eval_scenarios,
        n_validation_scenarios=args.n_validation_scenarios,
        n_evaluations=args.n_evaluations,
        seed=args.seed,
        device=args.device,
        num_threads=args.num_threads,
        progress_bar=not args.no_progress,
        verbose=args.verbose,
    )
    result = run_demo(config)
    print()
    print(result.table.to_markdown())
    print(metrics_markdown(result.evaluations))
    for comparison in result.comparisons[1:]:
        print(comparison.line())
    print(f"VERDICT: {result.verdict.line()}")
    timing = result.timings["total"]
    print(f"time: {timing['wall_s']:.0f} s wall, {timing['cpu_s']:.0f} s CPU; files in {config.out_dir}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
