"""Tune D3QN's hyperparameters on the survey env with Optuna, in a study several machines can share.

Command (a quick study; for a real one use -n 50000 or more per trial and 20+ trials)::

    python examples/optuna_d3qn.py --trials 4 --timesteps 2000 --out runs/example_optuna

The study is stored in a journal file (``<out>/d3qn_study.log``), so more workers can join it at any
time, on this machine or on others that share the file system; each adds its trials to the same study
and the sampler sees them all. A second worker, started beside the first (give each worker its own
``--seed``: the sampler is seeded with it, and two workers with one seed propose the same trials)::

    python examples/optuna_d3qn.py --trials 4 --timesteps 2000 --out runs/example_optuna --seed 1 \
        --no-train-best

or, without this script, the command it runs::

    sb3-ocean optimize --algo d3qn --env sb3_ocean/USVSampling-v0 -n 2000 --n-trials 4 --seed 1 \
        --storage runs/example_optuna/d3qn_study.log --study-name d3qn-usv-example \
        -f runs/example_optuna/logs --num-threads 1

What it does, end to end:

1. runs ``sb3-ocean optimize`` (rl_zoo3's Optuna loop with this package's D3QN search space: learning
   rate, batch size, gamma, tau, exploration, train frequency, network size; the rest from
   ``zoo_configs/d3qn.yml``, the paper's Table 1). Each trial trains ``--timesteps`` steps and is
   scored by the mean paper reward (eq. 13) of its evaluation episodes;
2. opens the study with Optuna itself and prints every trial (from every worker) and the best one;
3. trains a model with the best trial's hyperparameters (``sb3-ocean train --trial-id K``) and
   reports where rl_zoo3 saved it.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import optuna
from optuna.storages import JournalStorage
from optuna.storages.journal import JournalFileBackend

from sb3_ocean import D3QN
from sb3_ocean.cli import main as sb3_ocean_cli

ENV_ID = "sb3_ocean/USVSampling-v0"
STUDY_NAME = "d3qn-usv-example"


def parse_args() -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=4, help="trials this process runs")
    parser.add_argument("--timesteps", type=int, default=2000, help="training steps per trial")
    parser.add_argument("--eval-episodes", type=int, default=5, help="episodes that score a trial")
    parser.add_argument("--sampler", default="tpe", choices=["tpe", "random"], help="Optuna sampler")
    parser.add_argument(
        "--seed", type=int, default=0, help="seed of the sampler and of training; one per worker"
    )
    parser.add_argument("--no-train-best", action="store_true", help="skip training the best trial")
    parser.add_argument("--out", type=Path, default=Path("runs/example_optuna"), help="output folder")
    return parser.parse_args()


def main() -> None:
    args = parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    storage_path = args.out / "d3qn_study.log"
    logs = args.out / "logs"
    shared = ["--storage", str(storage_path), "--study-name", STUDY_NAME, "-f", str(logs)]
    common = ["--algo", "d3qn", "--env", ENV_ID, "--num-threads", "1", "--seed", str(args.seed)]

    status = sb3_ocean_cli(
        [
            "optimize",
            *common,
            *shared,
            "-n",
            str(args.timesteps),
            "--n-trials",
            str(args.trials),
            "--eval-episodes",
            str(args.eval_episodes),
            "--n-evaluations",
            "1",  # one score per trial: with a few thousand steps, pruning has nothing to compare
            "--sampler",
            args.sampler,
            "--pruner",
            "none",
            "--verbose",
            "0",
        ]
    )
    if status != 0:
        raise SystemExit(status)

    study = optuna.load_study(
        study_name=STUDY_NAME, storage=JournalStorage(JournalFileBackend(str(storage_path)))
    )
    complete = [t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE]
    print(f"study {STUDY_NAME!r} in {storage_path}: {len(study.trials)} trials, {len(complete)} complete")
    print("| trial | mean eval return | sampled hyperparameters |")
    print("|---|---|---|")
    for t in complete:
        sampled = ", ".join(
            f"{k}={v:.3g}" if isinstance(v, float) else f"{k}={v}" for k, v in t.params.items()
        )
        print(f"| {t.number} | {t.value:.1f} | {sampled} |")
    best = study.best_trial
    print(f"best trial: {best.number} (mean eval return {best.value:.1f})")

    if not args.no_train_best:
        status = sb3_ocean_cli(
            [
                "train",
                *common,
                *shared,
                "--trial-id",
                str(best.number),
                "-n",
                str(args.timesteps),
                "--eval-freq",
                "-1",
                "--verbose",
                "0",
                "-P",  # SB3's progress bar (tqdm and rich)
            ]
        )
        if status != 0:
            raise SystemExit(status)
        models = sorted(logs.glob("d3qn/*/*.zip"), key=lambda p: p.stat().st_mtime)
        if not models:
            raise RuntimeError(f"sb3-ocean train wrote no model under {logs / 'd3qn'}")
        model = D3QN.load(models[-1])
        learning_rate = model.lr_schedule(1.0)  # a constant schedule: its value at any progress
        if not math.isclose(learning_rate, best.params["learning_rate"], rel_tol=1e-9):
            raise RuntimeError(
                f"{models[-1]} was trained with learning rate {learning_rate:.6g}, not trial "
                f"{best.number}'s {best.params['learning_rate']:.6g}: its hyperparameters were not applied"
            )
        print(f"trained with trial {best.number}'s hyperparameters: {models[-1]}")
        print(f"  learning rate {learning_rate:.3g}, batch size {model.batch_size}, tau {model.tau:.3g}")


if __name__ == "__main__":
    main()
