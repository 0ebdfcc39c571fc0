"""``sb3-ocean reproduce``: train and evaluate the paper's grid, write its tables, figures and claims."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from sb3_ocean.cli import Subparsers, UsageError, add_trust_pickles

HELP = "train and evaluate the paper's whole grid; tables, figures and a verdict on each claim"


def add_parser(subparsers: Subparsers) -> argparse.ArgumentParser:
    """Declare ``sb3-ocean reproduce`` and its options.

    :param subparsers: the ``sb3-ocean`` parser's subparsers
    :return: the subcommand's parser
    """
    from sb3_ocean.experiments.grid import BACKENDS
    from sb3_ocean.experiments.reproduce import PROFILES, RECIPES, REWARDS, TEST_START

    parser: argparse.ArgumentParser = subparsers.add_parser("reproduce", help=HELP, description=run.__doc__)

    parser.add_argument(
        "--profile",
        default="quick",
        choices=list(PROFILES),
        help="grid size: paper (the whole grid), quick (under an hour on 2 cores), smoke",
    )
    parser.add_argument("--rows", nargs="+", help="table rows (default: the profile's)")
    parser.add_argument("--seasons", nargs="+", help="seasons (default: the profile's)")
    parser.add_argument("--algos", nargs="+", help="dqn d3qn drqn d3rqn d3rqn_uni (default: the profile's)")
    parser.add_argument("--planners", nargs="*", help="planner columns (default: the profile's)")
    parser.add_argument("--seeds", nargs="+", type=int, help="training seeds (default: the profile's)")
    parser.add_argument("--episodes", type=int, help="training episodes per run, 20 steps each")
    parser.add_argument("--n-scenarios", type=int, help="held-out scenarios per cell")
    parser.add_argument(
        "--reward",
        nargs="+",
        default=["paper"],
        choices=list(REWARDS),
        help="training rewards of the paper's settings (each gives its own tables)",
    )
    parser.add_argument(
        "--recipe",
        nargs="+",
        choices=list(RECIPES),
        help="training recipes: paper (the paper's settings and Table 1, with --reward), survey (the "
        "learning recipe's USVSurvey settings and zoo entries); each gives its own tables and claims "
        "(default: the profile's)",
    )
    parser.add_argument("--twin", help="the generator's error model (default: the settings')")
    parser.add_argument("--eval-seed", type=int, default=0, help="evaluation seed, >= 0")
    parser.add_argument(
        "--test-start",
        type=int,
        default=TEST_START,
        help="index of the first test scenario in the evaluation stream (the default is past every index "
        "a preset, recipe or checkpoint was chosen on)",
    )
    parser.add_argument(
        "--checkpoint-every", type=int, default=10_000, help="environment steps between training checkpoints"
    )
    parser.add_argument(
        "--paths-rows", nargs="+", help="rows with a paths figure (Figure 8; default: every row of the grid)"
    )
    parser.add_argument("--paths-season", help="season of the paths figures (default: the grid's first)")
    parser.add_argument(
        "--paths-scenario", type=int, default=0, help="held-out scenario the paths figures show, from 0"
    )
    parser.add_argument("--out", type=Path, help="results folder (default: results/reproduce/<profile>)")
    parser.add_argument(
        "--workers",
        type=int,
        default=os.cpu_count() or 1,
        help="parallel processes (local) or CPUs of a Ray started here",
    )
    parser.add_argument("--backend", default="local", choices=list(BACKENDS), help="where the work runs")
    parser.add_argument("--address", help="address of a running Ray cluster (with --backend ray)")
    parser.add_argument("--dry-run", action="store_true", help="print the grid and its cost, run nothing")
    parser.add_argument(
        "--force",
        action="store_true",
        help="continue in a folder made with other settings (mixes their results)",
    )
    add_trust_pickles(
        parser,
        "resume a training whose checkpoint exists only as pickles (an older version's) with SB3's "
        "unpickling loads; without it such a checkpoint is refused (the trained models are always "
        "evaluated weights-only)",
    )
    return parser


def run(args: argparse.Namespace) -> int:
    """Train DQN, D3QN, DRQN and D3RQN for every (row, season, seed) of the paper, evaluate them beside
    the planners on held-out scenarios, and write the tables, figures and a verdict on each claim.

    Finished runs and cells are skipped and a killed training resumes, so rerunning the same command
    continues. docs/reproduce.md has the profiles, outputs and costs:

      sb3-ocean reproduce --profile quick
      sb3-ocean reproduce --profile paper --dry-run
      sb3-ocean reproduce --profile paper --backend ray --address ray://head:10001
    """
    from sb3_ocean.experiments.costs import cpu_time
    from sb3_ocean.experiments.reproduce import ReproduceConfig, profile_summary, reproduce

    if args.workers < 1:
        raise UsageError(f"--workers must be >= 1, got {args.workers}")
    if args.address is not None and args.backend != "ray":
        raise UsageError("--address needs --backend ray")
    out = args.out if args.out is not None else Path("results") / "reproduce" / args.profile
    config = ReproduceConfig(
        out=str(out),
        profile=args.profile,
        rows=None if args.rows is None else tuple(args.rows),
        seasons=None if args.seasons is None else tuple(args.seasons),
        algos=None if args.algos is None else tuple(args.algos),
        planners=None if args.planners is None else tuple(args.planners),
        seeds=None if args.seeds is None else tuple(args.seeds),
        episodes=args.episodes,
        n_scenarios=args.n_scenarios,
        rewards=tuple(args.reward),
        recipes=None if args.recipe is None else tuple(args.recipe),
        twin=args.twin,
        eval_seed=args.eval_seed,
        test_start=args.test_start,
        checkpoint_every=args.checkpoint_every,
        paths_rows=None if args.paths_rows is None else tuple(args.paths_rows),
        paths_season=args.paths_season,
        paths_scenario=args.paths_scenario,
    )
    print(profile_summary(config), flush=True)
    print(
        f"on {args.workers} {args.backend} worker(s): about "
        f"{cpu_time(_wall_hours(config, args.workers), prefix='')} of wall time; results in {out}",
        flush=True,
    )
    if args.dry_run:
        return 0
    if args.backend == "ray":
        try:
            import ray  # noqa: F401
        except ImportError as error:
            raise UsageError("--backend ray needs Ray: pip install sb3-ocean[ray]") from error
    from sb3_ocean.zoo import zoo_hyperparameters

    reproduce(
        config,
        hyperparameters=zoo_hyperparameters,
        backend=args.backend,
        n_workers=args.workers,
        ray_address=args.address,
        force=args.force,
        trust_pickles=args.trust_pickles,
        say=lambda line: print(line, flush=True),
    )
    print(f"claims: {out / 'claims.md'}", file=sys.stdout)
    return 0


def _wall_hours(config: object, workers: int) -> float:
    from sb3_ocean.experiments.reproduce import estimate_cost

    return estimate_cost(config)["total_cpu_h"] / workers  # type: ignore[arg-type]
