"""The examples run end to end with a tiny budget, and their printed figures are consistent.

Every example is run as a user runs it (``python examples/<name>.py ...``, a fresh interpreter, its
outputs in ``tmp_path``); the tests check the exit status, the files written and relations that must
hold between the printed numbers (the same background RMSE for every policy on the same scenarios,
the reduction equal to ``100 (RMSE_b - RMSE_a) / RMSE_b``, the best model's score equal to the best
evaluation's).
"""

from __future__ import annotations

import ast
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
#: Examples run by a test below: a new example without a test fails test_every_example_is_run.
RUN_TESTED = {
    "train_d3qn.py",
    "train_drqn.py",
    "train_d3rqn.py",
    "train_fleet.py",
    "evaluate_planners.py",
    "netcdf_scenario.py",
    "optuna_d3qn.py",
}
#: Per run, seconds: a guard against a hang only (a run takes seconds on a quiet machine, and a
#: loaded one has gone past 120).
RUN_TIMEOUT_S = 300
NUMBER = r"(-?\d+(?:\.\d+)?)"


def run_example(name: str, *args: object, cwd: Path) -> str:
    """Run ``examples/<name>`` in a fresh interpreter; return its stdout (and fail with its output).

    :param name: file name in examples/
    :param args: command-line arguments
    :param cwd: working folder (the test's tmp_path, so nothing lands in the repository)
    """
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "MPLBACKEND": "Agg"}
    proc = subprocess.run(
        [sys.executable, str(EXAMPLES / name), *map(str, args)],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=RUN_TIMEOUT_S,
    )
    assert proc.returncode == 0, f"{name} exited with {proc.returncode}\n{proc.stdout}\n{proc.stderr}"
    return proc.stdout


def policy_scores(out: str, names: tuple[str, ...]) -> dict[str, dict[str, float]]:
    """Parse ``<name> ... background RMSE X K ... analysis RMSE Y K ...`` lines into numbers.

    :param out: the example's stdout
    :param names: the policies expected, each on exactly one line
    """
    scores: dict[str, dict[str, float]] = {}
    for name in names:
        lines = [line for line in out.splitlines() if line.split() and line.split()[0] == name]
        assert len(lines) == 1, f"expected one score line for {name!r} in:\n{out}"
        line = lines[0]
        found = {
            key: re.search(pattern, line)
            for key, pattern in (
                ("background", rf"background(?: RMSE)? {NUMBER} K"),
                ("analysis", rf"analysis RMSE {NUMBER}"),
                ("reduction", rf"reduction {NUMBER} %"),
            )
        }
        scores[name] = {key: float(m.group(1)) for key, m in found.items() if m is not None}
        assert "analysis" in scores[name] and "background" in scores[name], line
    return scores


def check_reduction(scores: dict[str, float]) -> None:
    """The printed reduction is 100 (RMSE_b - RMSE_a) / RMSE_b, to the rounding of the printed RMSEs.

    Only for one scenario: over several, the mean reduction is not the reduction of the mean RMSEs.
    """
    b, a = scores["background"], scores["analysis"]
    # RMSEs are printed to 1e-4 K: the reduction recomputed from them is good to about 100 * 1e-4 / b.
    assert scores["reduction"] == pytest.approx(100 * (b - a) / b, abs=100 * 1.1e-4 / b)


def example_files() -> list[Path]:
    return sorted(EXAMPLES.glob("*.py"))


@pytest.mark.parametrize("path", example_files(), ids=lambda p: p.name)
def test_docstring_gives_the_command(path: Path) -> None:
    module = ast.parse(path.read_text(encoding="utf-8"))
    first = module.body[0] if module.body else None
    assert isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant), (
        f"{path.name}: no docstring first"
    )
    docstring = ast.get_docstring(module)
    assert docstring is not None and f"python examples/{path.name}" in docstring, (
        f"{path.name}: the docstring must give the command `python examples/{path.name} ...`"
    )
    # Runnable as a script: a main guard, an argparse interface.
    source = path.read_text(encoding="utf-8")
    assert 'if __name__ == "__main__":' in source and "argparse.ArgumentParser" in source


def test_every_example_is_run() -> None:
    assert {p.name for p in example_files()} == RUN_TESTED


def test_the_training_examples_show_sb3s_progress_bar() -> None:
    # SB3's progress bar needs tqdm and rich, both dependencies of the package.
    pyproject = (EXAMPLES.parent / "pyproject.toml").read_text(encoding="utf-8")
    dependencies = re.search(r"^dependencies = \[(.*?)^\]", pyproject, flags=re.MULTILINE | re.DOTALL)
    assert dependencies is not None
    assert '"tqdm",' in dependencies.group(1) and '"rich",' in dependencies.group(1)
    calls = []
    for path in example_files():
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Call) and getattr(node.func, "attr", None) == "learn":
                keywords = {k.arg: k.value for k in node.keywords}
                flag = keywords.get("progress_bar")
                assert isinstance(flag, ast.Constant) and flag.value is True, f"{path.name}:{node.lineno}"
                calls.append(path.name)
    assert sorted(calls) == ["train_d3qn.py", "train_d3rqn.py", "train_drqn.py", "train_fleet.py"]
    # The Optuna example trains its best trial through sb3-ocean train, whose -P is that bar.
    assert '"-P",' in (EXAMPLES / "optuna_d3qn.py").read_text(encoding="utf-8")


def test_train_d3rqn(tmp_path: Path) -> None:
    out = run_example(
        "train_d3rqn.py",
        *("--timesteps", 300, "--eval-episodes", 2, "--eval-scenarios", 1, "--pool-size", 2),
        *("--out", tmp_path / "run"),
        cwd=tmp_path,
    )
    assert (tmp_path / "run" / "d3rqn_usv.zip").is_file()
    assert "300/300" in out  # SB3's progress bar (rich), written once at its end on a non-terminal stdout
    assert "reloaded model acts like the trained one" in out
    assert re.search(rf"evaluate_policy: return {NUMBER} \+/- {NUMBER} over 2 episodes", out)
    scores = policy_scores(out, ("d3rqn", "random"))
    # The same held-out scenarios for both: one background RMSE.
    assert scores["d3rqn"]["background"] == scores["random"]["background"]
    for s in scores.values():
        check_reduction(s)


def test_train_d3qn(tmp_path: Path) -> None:
    out = run_example(
        "train_d3qn.py",
        *("--timesteps", 500, "--eval-freq", 250, "--eval-scenarios", 2, "--pool-size", 2),
        *("--out", tmp_path / "run"),
        cwd=tmp_path,
    )
    run = tmp_path / "run"
    assert (run / "best" / "best_model.zip").is_file() and (run / "d3qn_final.zip").is_file()
    evaluations = np.load(run / "eval" / "evaluations.npz")
    assert evaluations["analysis_rmse"].shape == (2, 2)  # 2 evaluations x 2 scenarios
    np.testing.assert_array_equal(evaluations["timesteps"], [250, 500])
    printed = [float(v) for v in re.findall(rf"eval analysis RMSE {NUMBER} K", out)]
    np.testing.assert_allclose(printed, evaluations["analysis_rmse"].mean(axis=1), atol=5e-5)
    # The best model, flown again over the callback's validation scenarios with the same seed, scores
    # its best evaluation: the callback kept the right model and the evaluation is deterministic.
    (again,) = re.findall(rf"best model: .*, validation analysis RMSE {NUMBER} K", out)
    assert float(again) == pytest.approx(min(printed), abs=1e-4)
    scores = policy_scores(out, ("d3qn", "random", "lawnmower"))
    # The comparison runs on test scenarios, not the validation ones the model was chosen on.
    assert len({s["background"] for s in scores.values()}) == 1
    validation_background = float(np.mean(evaluations["background_rmse"]))
    assert scores["d3qn"]["background"] != pytest.approx(validation_background, abs=1e-4)
    assert re.search(r"lawnmower .* refused moves 0\.0", out), "the lawnmower never hits a barrier"


def test_train_drqn(tmp_path: Path) -> None:
    out = run_example(
        "train_drqn.py",
        *("--timesteps", 300, "--window-length", 4, "--pool-size", 2, "--out", tmp_path / "run"),
        cwd=tmp_path,
    )
    assert (tmp_path / "run" / "drqn_usv.zip").is_file()
    turns = re.findall(r"^turn\s+([+-]\d+) deg -> frame\s+(\d+)", out, flags=re.MULTILINE)
    # 20 steps after the start sample, frames 1..20 in order, turns from the action set.
    assert [int(f) for _, f in turns] == list(range(1, 21))
    assert {int(t) for t, _ in turns} <= {-45, -30, -15, 0, 15, 30, 45}
    assert "21 samples" in out
    b = float(re.search(rf"background RMSE {NUMBER} K", out).group(1))  # type: ignore[union-attr]
    a = float(re.search(rf"analysis RMSE {NUMBER} K", out).group(1))  # type: ignore[union-attr]
    r = float(re.search(rf"reduction {NUMBER} %", out).group(1))  # type: ignore[union-attr]
    check_reduction({"background": b, "analysis": a, "reduction": r})
    ratio = float(re.search(rf"tr\(Pa\)/tr\(B\) {NUMBER}", out).group(1))  # type: ignore[union-attr]
    assert 0.0 < ratio < 1.0


def test_train_fleet(tmp_path: Path) -> None:
    out = run_example(
        "train_fleet.py",
        *("--timesteps", 400, "--n-fleets", 1, "--eval-scenarios", 1, "--pool-size", 2),
        *("--out", tmp_path / "run"),
        cwd=tmp_path,
    )
    assert "VecEnv slots: 2 (1 fleets x 2 vessels)" in out
    assert (tmp_path / "run" / "d3qn_fleet.zip").is_file()
    figure = tmp_path / "run" / "fleet_paths.png"
    assert figure.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    scores = policy_scores(out, ("d3qn", "random"))
    assert scores["d3qn"]["background"] == scores["random"]["background"]
    for s in scores.values():
        check_reduction(s)


def test_evaluate_planners(tmp_path: Path) -> None:
    planners = ("random", "lawnmower", "greedy_eta", "greedy_variance")
    report = tmp_path / "out" / "planners.md"
    out = run_example(
        "evaluate_planners.py",
        *("--scenarios", 2, "--settings", "single_barrier_free", "--out", report),
        cwd=tmp_path,
    )
    assert report.read_text(encoding="utf-8").strip() in out
    rows = {
        line.split("|")[1].strip(): [cell.strip() for cell in line.split("|")[2:-1]]
        for line in out.splitlines()
        if line.startswith("| ") and line.split("|")[1].strip() in planners
    }
    assert set(rows) == set(planners)
    background = float(re.search(rf"background RMSE {NUMBER} K", out).group(1))  # type: ignore[union-attr]
    for cells in rows.values():
        analysis, sem = (float(v) for v in cells[0].split("±"))
        assert 0.0 < analysis < 1.0 and sem >= 0.0
        assert 0.0 < float(cells[2]) < 1.0  # tr(Pa)/tr(B)
    assert 0.0 < background < 1.0
    # The planners that keep clear of the edges make no refused move; random does (eq. 12).
    assert all(float(rows[name][5]) == 0.0 for name in ("lawnmower", "greedy_eta", "greedy_variance"))
    # The paper-layout table: one row (single) with the four planners' columns, one best entry in bold.
    paper = out[out.index("Table 6. Winter") :]
    single = next(line for line in paper.splitlines() if line.startswith("| single "))
    assert single.count("±") == 4 and single.count("**") == 2


def test_netcdf_scenario(tmp_path: Path) -> None:
    out = run_example(
        "netcdf_scenario.py",
        *("--planners", "lawnmower", "greedy_variance", "--out", tmp_path / "run"),
        cwd=tmp_path,
    )
    for name in ("scenario.nc", "oisst_like.nc", "hycom_like.nc"):
        assert (tmp_path / "run" / name).is_file()
    assert "read back exactly" in out
    assert "12 land cells" in out  # the 4 x 3 island, missing in both files
    assert "variable 'sst' (zlev[0]" in out and "variable 'water_temp' (depth[0]" in out
    scores = policy_scores(out, ("lawnmower", "greedy_variance"))
    assert scores["lawnmower"]["background"] == scores["greedy_variance"]["background"]
    for s in scores.values():
        check_reduction(s)


def optuna_args(tmp_path: Path, seed: int) -> list[str | int | Path]:
    budget: list[str | int | Path] = ["--trials", 1, "--timesteps", 300, "--eval-episodes", 2]
    return [*budget, "--sampler", "random", "--seed", seed, "--out", tmp_path / "study"]


def test_optuna_workers_share_the_study(tmp_path: Path) -> None:
    first = run_example("optuna_d3qn.py", *optuna_args(tmp_path, 0), "--no-train-best", cwd=tmp_path)
    assert "1 trials, 1 complete" in first
    second = run_example("optuna_d3qn.py", *optuna_args(tmp_path, 1), "--no-train-best", cwd=tmp_path)
    # The second process joined the first one's journal file: it sees both trials.
    assert "2 trials, 2 complete" in second
    trials = re.findall(r"^\| (\d+) \| (-?\d+\.\d) \| (.+) \|$", second, flags=re.MULTILINE)
    assert [int(t[0]) for t in trials] == [0, 1]
    assert trials[0][2] != trials[1][2], "workers with different seeds sample different trials"
    assert (tmp_path / "study" / "d3qn_study.log").is_file()


#: What the example prints when the trained model did not get the trial's hyperparameters.
NOT_APPLIED = "its hyperparameters were not applied"


def test_optuna_trains_the_best_trial(tmp_path: Path) -> None:
    # One trial: the best is trial 0.
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    proc = subprocess.run(
        [sys.executable, str(EXAMPLES / "optuna_d3qn.py"), *map(str, optuna_args(tmp_path, 0))],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=RUN_TIMEOUT_S,
    )
    # Trial 0 is the case rl_zoo3 itself skips (it tests the id for truth); sb3_ocean.zoo applies it.
    assert NOT_APPLIED not in proc.stderr
    assert proc.returncode == 0, f"{proc.stdout}\n{proc.stderr}"
    assert "trained with trial 0's hyperparameters" in proc.stdout
    assert list((tmp_path / "study" / "logs" / "d3qn").glob("*/*.zip"))
