"""``sb3-ocean optimize``."""

from __future__ import annotations

import argparse

from sb3_ocean.cli import (
    CONFIG_FLAGS,
    Subparsers,
    UsageError,
    add_algo_env,
    add_config,
    check_config,
    check_evaluation_counts,
    check_n_timesteps,
    check_output_folder,
    check_storage,
    forward,
    prepare,
)

HELP = "tune hyperparameters with Optuna through rl_zoo3 (shareable study)"


def add_parser(subparsers: Subparsers) -> argparse.ArgumentParser:
    """Declare ``sb3-ocean optimize`` and its options.

    :param subparsers: the ``sb3-ocean`` parser's subparsers
    :return: the subcommand's parser
    """
    parser: argparse.ArgumentParser = subparsers.add_parser("optimize", help=HELP, description=run.__doc__)
    add_algo_env(parser)
    add_config(parser)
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
    return parser


def run(args: argparse.Namespace) -> int:
    """Search hyperparameters with Optuna (rl_zoo3's -optimize), starting from zoo_configs/<algo>.yml.

    Several processes or machines work on one study when they share --storage and --study-name:

      sb3-ocean optimize --algo d3qn --env CartPole-v1 -n 20000 --storage study.log --study-name d3qn-cp
    """
    from sb3_ocean import zoo

    check_n_timesteps(args.n_timesteps)
    check_evaluation_counts(args)
    for flag, value, minimum in (
        ("--n-trials", args.n_trials, 1),
        ("--n-jobs", args.n_jobs, 1),
        ("--n-startup-trials", args.n_startup_trials, 0),
        ("--n-evaluations", args.n_evaluations, 1),
        ("--max-total-trials", args.max_total_trials, 1),
    ):
        if value is not None and value < minimum:
            raise UsageError(f"{flag} must be >= {minimum}, got {value}")
    shared = prepare(args)
    conf = check_config(args.conf_file, args.algo, args.env)
    check_storage(args.storage, args.study_name)
    check_output_folder("-f/--log-folder", args.log_folder)
    if args.optimization_log_path is not None:
        check_output_folder("--optimization-log-path", args.optimization_log_path)
    argv = [*shared, "-optimize", *forward(args, CONFIG_FLAGS)]
    argv += forward(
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
