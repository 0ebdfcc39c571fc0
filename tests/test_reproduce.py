"""`sb3_ocean.experiments.reproduce`: the paper's grid trained, evaluated and judged by one call."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from stable_baselines3.common.vec_env import VecEnvWrapper

from sb3_ocean.experiments import costs as cost_model
from sb3_ocean.experiments import reproduce as rp
from sb3_ocean.experiments import training
from sb3_ocean.experiments.report import Comparison
from sb3_ocean.experiments.tables import INTERVAL_CSV_SUFFIXES
from sb3_ocean.ocean.twins import DEFAULT_TWIN, TWINS
from sb3_ocean.planners import PLANNERS
from sb3_ocean.registry import PAPER_ALGORITHMS, setting_of_row


def _smoke(out: Path, **kw) -> rp.ReproduceConfig:
    return rp.ReproduceConfig(out=str(out), **{"profile": "smoke", **kw})


def test_smoke_profile_trains_evaluates_reports_and_resumes(tmp_path: Path) -> None:
    config = _smoke(tmp_path / "r")
    lines: list[str] = []
    results = rp.reproduce(config, n_workers=1, say=lines.append)
    runs = rp.train_runs(config)
    assert len(runs) == 4 and len(results) == 8
    for run in runs:
        record = json.loads((run.folder(config.out) / "run.json").read_text())
        assert record["num_timesteps"] == run.total_timesteps == 6 * 20 * (2 if run.row == "dual" else 1)
        assert (tmp_path / "r" / "tb" / run.group / run.name).is_dir()
    table = (tmp_path / "r" / "tables" / "paper" / "winter.md").read_text()
    assert "| D3RQN | D3QN | Random | Lawnmower |" in table
    assert "| single |" in table and "| dual |" in table
    assert "mean [95 % interval] over 3 scenarios per cell" in table  # one seed: scenarios only
    assert " [0." in table and " ± " not in table
    header = (tmp_path / "r" / "tables" / "paper" / "winter.csv").read_text().splitlines()[0].split(",")
    assert header == ["platform"] + [
        f"{c}{s}" for c in ("d3rqn", "d3qn", "random", "lawnmower") for s in INTERVAL_CSV_SUFFIXES
    ]
    claims = (tmp_path / "r" / "claims.md").read_text()
    assert "Random < background" in claims and "(c) more than 2 platforms" in claims
    tidy = (tmp_path / "r" / "cells.csv").read_text().splitlines()
    assert len(tidy) == 1 + 8 * 3  # a header, then every (cell, scenario)
    for name in ("training_paper_winter.png", "rmse_paper.png", "paths_single_winter.png",
                 "paths_dual_winter.png"):
        assert (tmp_path / "r" / "figures" / name).stat().st_size > 1000
    # Everything done is skipped on a second call, and gives the same numbers.
    stamps = {p: p.stat().st_mtime_ns for p in (tmp_path / "r" / "cells").glob("*.json")}
    lines.clear()
    again = rp.reproduce(config, n_workers=1, say=lines.append)
    assert "training: 4 runs, 4 already finished" in lines
    assert {p: p.stat().st_mtime_ns for p in stamps} == stamps
    assert [r.summary for r in again] == [r.summary for r in results]


class _Crash(VecEnvWrapper):
    """Raises after ``after`` steps, as a kill would stop the run."""

    def __init__(self, venv, after: int) -> None:
        super().__init__(venv)
        self.steps, self.after = 0, after

    def reset(self):
        return self.venv.reset()

    def step_wait(self):
        self.steps += 1
        if self.steps > self.after:
            raise KeyboardInterrupt("killed")
        return self.venv.step_wait()


def test_a_killed_training_resumes_from_its_checkpoint(tmp_path: Path, monkeypatch) -> None:
    run = training.TrainRun("single", "winter", "d3qn", 0, episodes=6, checkpoint_every=40)
    real = training._train_env
    monkeypatch.setattr(training, "_train_env", lambda r, m: _Crash(real(r, m), after=70))
    with pytest.raises(KeyboardInterrupt):
        training.train_run(run, str(tmp_path))
    assert training.finished_run(run, tmp_path) is None
    monkeypatch.setattr(training, "_train_env", real)
    record = training.train_run(run, str(tmp_path))
    assert record["attempts"] == 2 and record["num_timesteps"] == 120
    assert 40 <= record["resumed_from"] < 70
    assert len(list(run.folder(tmp_path).glob("attempt*.monitor.csv"))) == 2
    # A run with other settings never picks up this one's checkpoints.
    other = training.TrainRun("single", "winter", "d3qn", 0, episodes=7, checkpoint_every=40)
    assert other.folder(tmp_path) != run.folder(tmp_path)


def test_bad_configurations_are_refused_with_the_field_named(tmp_path: Path) -> None:
    cases = [
        ({"profile": "huge"}, "profile must be one of"),
        ({"rows": ("triple",)}, r"rows: unknown entry 'triple'"),
        ({"seasons": ("monsoon",)}, r"seasons: unknown entry 'monsoon'"),
        ({"algos": ("ppo",)}, r"algos: unknown entry 'ppo'"),
        ({"planners": ("oracle",)}, r"planners: unknown entry 'oracle'"),
        ({"seeds": (-1,)}, "seeds must be integers >= 0"),
        ({"seeds": ()}, "seeds must not be empty"),
        ({"episodes": 0}, "episodes must be an integer >= 1"),
        ({"n_scenarios": 0}, "n_scenarios must be an integer >= 1"),
        ({"rewards": ("money",)}, r"rewards: unknown entry 'money'"),
        ({"twin": "nope"}, "twin must be one of"),
        ({"rows": ("single", "single")}, "names an entry twice"),
        ({"paths_rows": ("five",)}, r"paths_rows: unknown entry 'five'"),
        ({"paths_season": "summer"}, "paths_season must be one of the grid's seasons"),
        ({"paths_scenario": 3}, r"paths_scenario must be an integer in \[0, 3\)"),
        ({"test_start": -1}, r"test_start \(--test-start\) must be an integer in \[0, 10,000\)"),
        ({"test_start": 10_000}, r"test_start \(--test-start\) must be an integer in \[0, 10,000\)"),
        ({"test_start": 9_999, "n_scenarios": 2}, r"n_scenarios \(--n-scenarios\) must be in \[1, 1\]"),
    ]
    for kwargs, message in cases:
        with pytest.raises(ValueError, match=message):
            _smoke(tmp_path / "x", **kwargs)
    a_file = tmp_path / "file"
    a_file.write_text("x")
    with pytest.raises(ValueError, match="is a file"):
        _smoke(a_file)
    with pytest.raises(ValueError, match="n_workers must be an integer >= 1"):
        rp.reproduce(_smoke(tmp_path / "w"), n_workers=0)
    with pytest.raises(ValueError, match="backend must be one of"):
        rp.reproduce(_smoke(tmp_path / "w"), backend="dask")
    assert not (tmp_path / "w").exists()  # refused before any work


def test_a_folder_of_another_configuration_is_not_mixed(tmp_path: Path) -> None:
    (tmp_path / "r").mkdir()
    (tmp_path / "r" / rp.CONFIG_FILE).write_text(json.dumps(_smoke(tmp_path / "r").fingerprint()))
    with pytest.raises(ValueError, match="holds a reproduction made with"):
        rp._check_folder(_smoke(tmp_path / "r", episodes=7), force=False)
    rp._check_folder(_smoke(tmp_path / "r"), force=False)  # the same configuration resumes
    # A folder made when the default twin was recorded as None (the homogeneous twin of earlier
    # versions) is another twin.
    old_default = {**_smoke(tmp_path / "r").fingerprint(), "twin": None}
    (tmp_path / "r" / rp.CONFIG_FILE).write_text(json.dumps(old_default))
    with pytest.raises(ValueError, match="holds a reproduction made with"):
        rp._check_folder(_smoke(tmp_path / "r"), force=False)
    assert _smoke(tmp_path / "r").fingerprint()["twin"] == "paper"
    assert _smoke(tmp_path / "r", twin="homogeneous").fingerprint()["twin"] == "homogeneous"
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "notes.txt").write_text("mine")
    with pytest.raises(ValueError, match="non-empty folder that is not a reproduction"):
        rp._check_folder(_smoke(tmp_path / "other"), force=False)


def test_another_checkpoint_interval_does_not_silently_retrain_finished_runs(tmp_path: Path) -> None:
    # checkpoint_every names each run's folder: another value would start every finished run again.
    config = _smoke(tmp_path / "r", checkpoint_every=300)
    rp._check_folder(config, force=False)
    run_json = tmp_path / "r" / "models" / "group" / "D3RQN_0__abcd1234" / "run.json"
    run_json.parent.mkdir(parents=True)
    run_json.write_text(json.dumps({"run": {"checkpoint_every": 300}}))
    rp._check_folder(config, force=False)  # the same value resumes
    with pytest.raises(ValueError, match=r"checkpoint_every \(--checkpoint-every\) is 400 but the finished"):
        rp._check_folder(_smoke(tmp_path / "r", checkpoint_every=400), force=False)
    rp._check_folder(_smoke(tmp_path / "r", checkpoint_every=400), force=True)


def test_the_cost_estimate_adds_the_measured_costs() -> None:
    config = rp.ReproduceConfig(out="unused", profile="paper")
    runs = rp.train_runs(config)
    assert len(runs) == 5 * 6 * 4 * 3  # 4 algorithms and the ablation, 6 rows, 4 seasons, 3 seeds
    steps = {algo: sum(r.total_timesteps for r in runs if r.algo == algo) for algo in config.resolved.algos}
    assert steps["d3rqn"] == 10_000 * 20 * (1 + 1 + 2 + 2 + 5 + 5) * 4 * 3
    expected = sum(
        r.total_timesteps * cost_model.train_step_cost(r.algo, setting_of_row(r.row).n_vessels)
        for r in runs
    )
    assert rp.estimate_cost(config)["train_cpu_h"] == pytest.approx(expected / 3600)
    costs = cost_model.twin_costs(None)
    assert costs is cost_model.TWIN_COSTS[DEFAULT_TWIN]
    cells = rp.eval_cells(config, runs)
    expected_eval = sum(
        c.n_scenarios * setting_of_row(c.row).n_vessels
        * costs.eval_scenario_s["learned" if c.model_path else c.policy]
        for c in cells
    )
    assert rp.estimate_cost(config)["eval_cpu_h"] == pytest.approx(expected_eval / 3600)
    # The fit goes through both measured points.
    assert set(cost_model.TRAIN_STEP_COST_S) == {*PAPER_ALGORITHMS, *training.VARIANTS}
    for algo, (single, dual) in cost_model.TRAIN_STEP_COST_S.items():
        assert cost_model.train_step_cost(algo, 1) == pytest.approx(single)
        if 2 * dual >= single:
            assert cost_model.train_step_cost(algo, 2) == pytest.approx(dual)
    assert "estimated cost" in rp.profile_summary(config)


def test_every_twin_has_a_measured_cost_for_every_work_item() -> None:
    assert set(cost_model.TWIN_COSTS) == set(TWINS)
    for costs in cost_model.TWIN_COSTS.values():
        assert {"learned", *PLANNERS} - {"oracle"} <= set(costs.eval_scenario_s)
        assert all(v > 0 for v in costs.eval_scenario_s.values()) and costs.assimilation_reward_step_s > 0
        assert costs.survey_step_s > 0


def test_the_cost_estimate_follows_the_twin() -> None:
    # The flow twins' evaluation draws ensemble members and runs the hybrid analysis: dearer than static B.
    def cost(twin: str) -> dict[str, float]:
        return rp.estimate_cost(rp.ReproduceConfig(out="unused", profile="paper", twin=twin))

    assert cost("paper")["eval_cpu_h"] > cost("homogeneous")["eval_cpu_h"]
    assert rp.estimate_cost(rp.ReproduceConfig(out="unused", profile="paper")) == cost(DEFAULT_TWIN)


def test_paired_comparison_verdicts() -> None:
    assert Comparison("a", "b", -1.0, -2.0, -0.5, 3, 10).verdict == "holds"
    assert Comparison("a", "b", 1.0, 0.5, 2.0, 3, 10).verdict == "reversed"
    assert Comparison("a", "b", 0.1, -0.5, 0.7, 1, 10).verdict == "not resolved"


def test_runs_take_the_zoo_configs_with_table_1s_exploration_in_episodes() -> None:
    def table1(algo: str, env_id: str) -> dict:
        return {"learning_rate": 5e-4, "exploration_fraction": 0.018, "policy_kwargs": {"net_arch": [64]}}

    config = rp.ReproduceConfig(out="unused", profile="smoke", algos=("d3rqn", "d3rqn_uni"), episodes=360)
    runs = rp.train_runs(config, table1)
    for run in runs:
        kwargs = run.constructor_kwargs()
        # 0.018 of 10,000 episodes is 180 episodes: half of a 360-episode run.
        assert kwargs["exploration_fraction"] == pytest.approx(0.5)
        assert kwargs["learning_rate"] == 5e-4
        if run.algo == "d3rqn_uni":
            assert kwargs["policy_kwargs"] == {"net_arch": [64], "bidirectional": False}
        else:
            assert kwargs["policy_kwargs"] == {"net_arch": [64]}
    # The variant's overrides never leak into the stored hyperparameters.
    assert dict(runs[0].hyperparameters)["policy_kwargs"] == {"net_arch": [64]}


def test_the_command_line_prints_the_cost_and_refuses_bad_input(tmp_path: Path, capsys) -> None:
    from sb3_ocean import cli

    out = tmp_path / "paper"
    assert cli.main(["reproduce", "--profile", "paper", "--dry-run", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "360 training runs" in printed and "estimated cost" in printed
    assert not out.exists()  # a dry run writes nothing
    for argv, message in [
        (["--rows", "triple"], "rows: unknown entry 'triple'"),
        (["--workers", "0"], "--workers must be >= 1"),
        (["--address", "ray://x:1"], "--address needs --backend ray"),
        (["--algos", "ppo"], "algos: unknown entry 'ppo'"),
    ]:
        assert cli.main(["reproduce", "--profile", "smoke", "--dry-run", *argv]) == 2
        assert message in capsys.readouterr().err


def test_the_training_curve_drops_the_episodes_a_resume_rolled_back(tmp_path: Path) -> None:
    from sb3_ocean.experiments.report import _monitor_returns

    def monitor(name: str, returns: list[float]) -> None:
        rows = "".join(f"{r},20,{i}.0\n" for i, r in enumerate(returns))
        (tmp_path / f"{name}.monitor.csv").write_text('#{"t_start": 0}\nr,l,t\n' + rows)

    monitor("attempt1", [1, 2, 3, 4, 5])  # killed at step 100; its newest checkpoint was at step 60
    (tmp_path / "attempt1.start.json").write_text(json.dumps({"num_timesteps": 0}))
    np.testing.assert_array_equal(_monitor_returns(tmp_path), [1, 2, 3, 4, 5])
    monitor("attempt2", [40, 50])
    (tmp_path / "attempt2.start.json").write_text(json.dumps({"num_timesteps": 60}))
    np.testing.assert_array_equal(_monitor_returns(tmp_path), [1, 2, 3, 40, 50])


def test_small_costs_print_in_cpu_minutes_or_seconds(capsys) -> None:
    from sb3_ocean import cli

    hours = (200.94, 1.0, 0.07, 1 / 60, 0.01, 13 / 3600, 0.1 / 3600, 0.0)
    assert [cost_model.cpu_time(h) for h in hours] == [
        "200.9 CPU-h", "1.0 CPU-h", "4.2 CPU-min", "1.0 CPU-min", "36 CPU-s", "13 CPU-s", "< 1 CPU-s",
        "< 1 CPU-s",
    ]
    assert cost_model.cpu_time(0.5, prefix="") == "30 min"
    assert cli.main(["reproduce", "--profile", "smoke", "--dry-run"]) == 0
    printed = capsys.readouterr().out
    cost = next(line for line in printed.splitlines() if line.startswith("estimated cost"))
    assert "CPU-h" not in cost and "0.0" not in cost and "CPU-s" in cost, cost
    wall = next(line for line in printed.splitlines() if "of wall time" in line)
    assert "0.0 h" not in wall and " s of wall time" in wall, wall


def test_the_learning_recipe_is_a_grid_axis_with_its_own_settings_entries_and_tables(tmp_path: Path) -> None:
    from sb3_ocean.experiments.report import RECIPE_VARIANT, cell_variant
    from sb3_ocean.registry import survey_setting_of_row

    def entries(algo: str, env_id: str) -> dict:
        # the paper's entry decays epsilon over Table 1's episodes; the recipe's over a tenth of the run
        return {"exploration_fraction": 0.018 if "Survey" not in env_id else 0.1, "learning_starts": 50}

    config = _smoke(tmp_path / "r", rows=("single",), algos=("d3qn",), recipes=("paper", "survey"))
    runs = rp.train_runs(config, entries)
    assert [(r.recipe, r.reward) for r in runs] == [("paper", "paper"), ("survey", "assimilation")]
    paper, survey = runs
    assert paper.setting == setting_of_row("single") and survey.setting == survey_setting_of_row("single")
    assert dict(paper.hyperparameters)["exploration_fraction"] == pytest.approx(1.0)  # 0.018 * 10,000 / 6
    assert dict(survey.hyperparameters)["exploration_fraction"] == 0.1  # not rescaled
    assert survey.group == "single_winter_survey" and paper.group == "single_winter"
    # A paper run's folder does not depend on the new field, so finished runs of older grids resume.
    assert "recipe" not in paper.record() and survey.record()["recipe"] == "survey"
    assert survey.env_overrides() == {"season": "winter", "split": "train"}  # the setting's own reward
    cells = rp.eval_cells(config, runs)
    # each recipe's model and planners on its own settings: the recipe's random starts for the recipe
    assert sorted((c.column, str(cell_variant(c))) for c in cells) == sorted(
        [("d3qn", "paper"), ("random", "None"), ("lawnmower", "None"),
         ("d3qn", RECIPE_VARIANT), ("random", RECIPE_VARIANT), ("lawnmower", RECIPE_VARIANT)]
    )
    assert {c.setting for c in cells if cell_variant(c) == RECIPE_VARIANT} == {"survey_single"}
    assert "recipes" in config.fingerprint() and "recipes" not in _smoke(tmp_path / "p").fingerprint()
    with pytest.raises(ValueError, match="recipes: unknown entry 'table1'"):
        _smoke(tmp_path / "x", recipes=("table1",))

    rp.reproduce(config, hyperparameters=entries, n_workers=1, say=lambda line: None)
    out = tmp_path / "r"
    for variant in ("paper", "survey"):
        table = (out / "tables" / variant / "winter.md").read_text()
        assert "| D3QN | Random | Lawnmower |" in table
        assert "held-out scenarios 5,000-5,002 of the evaluation stream" in table
    assert "Test scenarios: the evaluation stream's, from index 5,000 on" in (out / "claims.md").read_text()
    claims = (out / "claims.md").read_text()
    assert "## The paper's settings and Table 1, reward `paper`" in claims
    assert "## The learning recipe (`sb3_ocean/USVSurvey*` settings and their zoo entries)" in claims
    collapse = (out / "collapse.md").read_text()
    assert collapse.count("| Lawnmower |") + collapse.count("| lawnmower |") == 2  # one per recipe
    assert (out / "figures" / "training_survey_winter.png").stat().st_size > 1000
    record = json.loads((survey.folder(config.out) / "run.json").read_text())
    assert record["num_timesteps"] == 6 * 20


def test_the_tables_and_claims_use_fresh_test_scenarios_and_say_which(tmp_path: Path) -> None:
    from sb3_ocean.evaluation import eval_scenarios
    from sb3_ocean.experiments.grid import cell_evaluator

    config = _smoke(tmp_path / "r")
    assert config.test_start == rp.TEST_START == 5_000
    assert config.fingerprint()["test_start"] == 5_000
    cells = rp.eval_cells(config, rp.train_runs(config))
    assert {c.scenario_start for c in cells} == {5_000}
    # the cell's scenarios are the stream's from its start, not its first ones
    evaluator = cell_evaluator(cells[0])
    fresh = eval_scenarios("winter", 3, evaluator.config.generator, start=5_000)
    np.testing.assert_array_equal(evaluator.scenarios[0].truth, fresh[0].truth)
    assert not np.array_equal(evaluator.scenarios[0].truth, eval_scenarios("winter", 1)[0].truth)
    # an older cell (no start) keeps its key, so a grid written before keeps its files
    older = cells[0].__class__(**{**cells[0].__dict__, "scenario_start": None})
    assert older.key != cells[0].key and "scenario_start" not in older.key
    assert "evaluation stream 5,000-5,002" in rp.profile_summary(config)


def test_a_claim_not_resolved_states_the_difference_it_could_have_resolved() -> None:
    from scipy import stats

    from sb3_ocean.experiments.report import POWER

    c = Comparison("d3rqn", "random", -0.5e-3, -2.5e-3, 1.5e-3, 3, 100, se=1.0e-3, df=40.0)
    expected = (stats.t.ppf(0.975, 40) + stats.t.ppf(POWER, 40)) * 1.0e-3
    assert c.detectable == pytest.approx(expected) and 2.8e-3 < expected < 2.9e-3
    assert "the smallest difference it resolves 80 % of the time: 2.9 mK" in c.line()
    resolved = Comparison("d3rqn", "random", -5e-3, -7e-3, -3e-3, 3, 100, se=1.0e-3, df=40.0)
    assert "smallest difference" not in resolved.line()
    assert np.isnan(Comparison("a", "b", 0.0, -1.0, 1.0, 1, 10).detectable)  # no standard error known
