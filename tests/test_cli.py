"""The `sb3-ocean` command: registry, --help texts, one-line usage errors, shared Optuna studies."""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import types
from pathlib import Path

import optuna
import pytest

from sb3_ocean import cli

ZOO_CONFIGS = Path(__file__).resolve().parent.parent / "zoo_configs"


def _subparsers(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    (action,) = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    return dict(action.choices)


def test_subcommands_come_from_the_registry() -> None:
    names = [name.rsplit(".", 1)[1] for name in cli.SUBCOMMANDS]
    assert names[:3] == ["train", "optimize", "enjoy"]
    assert list(_subparsers(cli.build_parser())) == names


def test_one_module_adds_a_subcommand(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    hello = types.ModuleType("hello_command")

    def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
        parser: argparse.ArgumentParser = subparsers.add_parser("hello", help="say hello", description="Hi.")
        parser.add_argument("--count", type=int, default=3, help="how many")
        return parser

    def run(args: argparse.Namespace) -> int:
        print("hello " * args.count)
        return 0

    hello.add_parser = add_parser  # type: ignore[attr-defined]
    hello.run = run  # type: ignore[attr-defined]
    monkeypatch.setitem(sys.modules, "hello_command", hello)
    monkeypatch.setattr(cli, "SUBCOMMANDS", [*cli.SUBCOMMANDS, "hello_command"])
    assert "hello" in _subparsers(cli.build_parser())
    assert cli.main(["hello", "--count", "2"]) == 0
    assert capsys.readouterr().out.split() == ["hello", "hello"]
    del hello.run
    with pytest.raises(TypeError, match="hello_command lacks run"):
        cli.build_parser()


@pytest.mark.parametrize("command", ["train", "optimize", "enjoy", "plan"])
def test_every_option_is_explained(command: str, capsys: pytest.CaptureFixture[str]) -> None:
    parser = _subparsers(cli.build_parser())[command]
    for action in parser._actions:
        assert action.help and action.help != argparse.SUPPRESS, action.option_strings
    with pytest.raises(SystemExit) as exit_info:
        cli.main([command, "--help"])
    assert exit_info.value.code == 0
    text = " ".join(capsys.readouterr().out.split())
    assert "(default: " in text  # defaults are printed beside the options
    if command in ("train", "optimize"):
        assert "environment steps to train, summed over env slots" in text


def _one_line_error(argv: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    try:
        status = cli.main(argv)
    except SystemExit as exit_info:  # argparse's own errors
        status = exit_info.code
    err = capsys.readouterr().err
    assert status == cli.USAGE_ERROR, err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert "Traceback" not in err
    return lines[0]


@pytest.mark.parametrize(
    ("argv", "expected"),
    [
        (
            ["train", "--algo", "d3rnq", "--env", "CartPole-v1"],
            "unknown algorithm 'd3rnq' (did you mean 'd3rqn'?)",
        ),
        (
            ["train", "--algo", "dqn", "--env", "CartPol-v1"],
            "unknown env id 'CartPol-v1'; did you mean 'CartPole-v1'?",
        ),
        (["enjoy", "--algo", "dqn", "--env", "Nope-v0"], "unknown env id 'Nope-v0'"),
        (
            ["train", "--algo", "dqn", "--env", "CartPole-v1", "-conf", "missing.yml"],
            "--conf-file missing.yml does not exist",
        ),
        (["train", "--algo", "dqn", "--env", "Pendulum-v1"], "has no entry for 'Pendulum-v1'"),
        (
            ["train", "--algo", "dqn", "--env", "CartPole-v1", "-params", "learning_rat:1e-3"],
            "unknown hyperparameter 'learning_rat' for dqn (did you mean 'learning_rate'?)",
        ),
        (["train", "--algo", "dqn", "--env", "CartPole-v1", "-params", "lr=3"], "expected key:value"),
        (["train", "--algo", "dqn", "--env", "CartPole-v1", "--save-freq", "0"], "--save-freq must be"),
        (["train", "--algo", "dqn", "--env", "CartPole-v1", "--resume", "no/such/run"], "does not exist"),
        (
            ["train", "--algo", "dqn", "--env", "CartPole-v1", "--resume"],
            "--resume: no run of dqn on CartPole-v1 with a checkpoint under logs/dqn",
        ),
        (
            ["optimize", "--algo", "dqn", "--env", "CartPole-v1", "--storage", "s.log"],
            "--storage needs --study-name",
        ),
        (
            ["optimize", "--algo", "dqn", "--env", "CartPole-v1", "--storage", "s.db", "--study-name", "x"],
            "--storage must be a journal file ending in .log or an RDB URL",
        ),
        (["enjoy", "--algo", "dqn", "--env", "CartPole-v1", "-f", "nowhere"], "no trained model to play"),
        (["train", "--n-timesteps", "many"], "invalid int value: 'many'"),
        (["fly"], "invalid choice: 'fly'"),
    ],
)
def test_usage_errors_are_one_line_with_status_2(
    argv: list[str],
    expected: str,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    monkeypatch.chdir(tmp_path)
    line = _one_line_error(argv, capsys)
    assert expected in line
    assert line.startswith("sb3-ocean")


def test_bad_yaml_and_unknown_yaml_key(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.chdir(tmp_path)
    (tmp_path / "bad.yml").write_text("CartPole-v1: [unclosed\n", encoding="utf-8")
    line = _one_line_error(["train", "--algo", "dqn", "--env", "CartPole-v1", "-conf", "bad.yml"], capsys)
    assert "is not valid YAML" in line
    (tmp_path / "typo.yml").write_text(
        "CartPole-v1:\n  n_timesteps: 10\n  polcy: MlpPolicy\n", encoding="utf-8"
    )
    line = _one_line_error(
        ["train", "--algo", "dqn", "--env", "CartPole-v1", "-conf", "typo.yml", "-f", "l"], capsys
    )
    assert "typo.yml [CartPole-v1]: unknown hyperparameter 'polcy' for dqn (did you mean 'policy'?)" in line


def _command() -> list[str]:
    script = Path(sys.executable).parent / "sb3-ocean"
    return [str(script)] if script.exists() else [sys.executable, "-m", "sb3_ocean.cli"]


def test_console_script_reports_errors_without_traceback(tmp_path: Path) -> None:
    result = subprocess.run(
        [*_command(), "train", "--algo", "nope", "--env", "CartPole-v1"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert result.returncode == 2
    assert (
        result.stderr.strip().splitlines() == [result.stderr.strip()]
        and "unknown algorithm 'nope'" in result.stderr
    )


def test_two_processes_share_one_journal_study(tmp_path: Path) -> None:
    storage = tmp_path / "study.log"
    argv = [*_command(), "optimize", "--algo", "dqn", "--env", "CartPole-v1", "-n", "200", "--n-trials", "2",
            "--storage", str(storage), "--study-name", "shared", "--sampler", "random", "--pruner", "none",
            "--n-evaluations", "1", "--eval-episodes", "1", "--num-threads", "1", "--verbose", "0",
            "-params", "learning_starts:50", "buffer_size:500"]  # fmt: skip
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    workers = [
        subprocess.Popen(
            [*argv, "--seed", str(seed), "-f", f"logs{seed}"],
            cwd=tmp_path,
            env=env,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
        )
        for seed in (1, 2)
    ]
    for worker in workers:
        _, err = worker.communicate(timeout=120)
        assert worker.returncode == 0, err.decode()[-3000:]
    study = optuna.load_study(
        study_name="shared",
        storage=optuna.storages.JournalStorage(optuna.storages.journal.JournalFileBackend(str(storage))),
    )
    trials = study.get_trials(states=[optuna.trial.TrialState.COMPLETE])
    assert len(trials) == 4  # two from each process, in one study
    assert len({t.number for t in trials}) == 4
    # Each worker wrote its own report into its own log folder.
    for seed in (1, 2):
        assert list(
            (tmp_path / f"logs{seed}" / "dqn").glob("report_CartPole-v1_2-trials-200-random-none_*.csv")
        )


def test_trials_keep_the_configured_optimizer(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from stable_baselines3 import DQN

    monkeypatch.chdir(tmp_path)
    status = cli.main(
        ["optimize", "--algo", "d3qn", "--env", "CartPole-v1", "-n", "150", "--n-trials", "1", "--seed", "0",
         "--sampler", "random", "--pruner", "none", "--n-evaluations", "1", "--eval-episodes", "1",
         "--num-threads", "1", "--verbose", "0", "--optimization-log-path", "trials",
         "-params", "learning_starts:50", "buffer_size:500",
         "policy_kwargs:dict(optimizer_class=th.optim.RMSprop, optimizer_kwargs=dict(eps=0.01))"]
    )  # fmt: skip
    assert status == 0
    model = DQN.load(tmp_path / "trials" / "trial_0" / "best_model.zip")
    optimizer = model.policy.optimizer
    assert type(optimizer).__name__ == "RMSprop" and optimizer.param_groups[0]["eps"] == 0.01
    # ... and the sampled architecture on top of it
    assert model.policy_kwargs["net_arch"] in ([64, 64], [256, 256])
