"""Bad inputs, second round: alias bombs, inputs used as outputs, names checked before any import.

Every CLI case asserts exit status 2, a single stderr line without a traceback, the option, field or
file named in it, and that the user's files are byte-identical afterwards.
"""

from __future__ import annotations

import time
from pathlib import Path

import pytest

from sb3_ocean import cli, zoo
from sb3_ocean.envs.settings import load_barrier_map, load_setting
from sb3_ocean.envs.yaml_files import MAX_YAML_NODES, expanded_size, read_yaml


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


# -- YAML alias bombs ----------------------------------------------------------------------------------


def _bomb(levels: int = 9, width: int = 9, indent: str = "") -> str:
    """``width ** levels`` leaves written in a few hundred bytes."""
    lines = [f"{indent}a0: &a0 [" + ", ".join(["x"] * width) + "]"]
    for i in range(1, levels):
        lines.append(f"{indent}a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * width) + "]")
    return "\n".join(lines) + "\n"


def test_the_size_bound_counts_aliases_in_full(tmp_path: Path) -> None:
    import yaml

    small = yaml.compose(_bomb(levels=3, width=3))  # 3 + 9 + 27 leaves, shared
    # mapping + 3 keys + 3 sequences + (3) + (3 + 9) + (3 + 9 + 27) leaves and inner sequences
    assert expanded_size(small) == 1 + 3 + (1 + 3) + (1 + 3 * 4) + (1 + 3 * 13)
    with pytest.raises(yaml.YAMLError, match="more than 50 nodes"):
        expanded_size(small, limit=50)
    path = tmp_path / "ok.yml"
    path.write_text(_bomb(levels=3, width=3))
    assert read_yaml(path)["a2"] == [[["x"] * 3] * 3] * 3


@pytest.mark.parametrize(
    ("content", "message"),
    [
        (_bomb(), f"aliases expand to more than {MAX_YAML_NODES} nodes"),
        ("a: &a [1, *a]\n", "refers to a node that contains it"),
        ("[" * 2000 + "]" * 2000 + "\n", "nested deeper than 100 levels"),
        (
            "a: !!python/object/apply:os.system ['true']\n",
            "refused tag '!!python/object/apply:os.system' at line 1",
        ),
    ],
)
def test_read_yaml_refuses_bombs_and_code_tags_quickly(content: str, message: str, tmp_path: Path) -> None:
    path = tmp_path / "bad.yml"
    path.write_text(content)
    start = time.process_time()  # CPU time: a hang, not a loaded machine, fails
    with pytest.raises(ValueError, match=r"bad\.yml") as error:
        read_yaml(path)
    assert time.process_time() - start < 5.0
    assert message in str(error.value) and "\n" not in str(error.value)


def test_the_setting_and_barrier_readers_refuse_a_bomb(tmp_path: Path) -> None:
    (tmp_path / "setting.yaml").write_text("n_vessels: 1\n" + _bomb())
    (tmp_path / "map.yaml").write_text("name: m\n" + _bomb())
    for read, path in ((load_setting, "setting.yaml"), (load_barrier_map, "map.yaml")):
        start = time.process_time()  # CPU time: a hang, not a loaded machine, fails
        with pytest.raises(ValueError, match=rf"{path} is refused: its aliases expand"):
            read(str(tmp_path / path))
        assert time.process_time() - start < 5.0


def test_a_python_tag_in_a_barrier_map_is_a_one_line_error(tmp_path: Path) -> None:
    path = tmp_path / "map.yaml"
    path.write_text("name: m\nrectangles: !!python/object/apply:os.system ['true']\n")
    with pytest.raises(ValueError, match=r"map\.yaml: refused .*python/object/apply.* at line 2"):
        load_barrier_map(str(path))


def test_a_run_file_bomb_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "config.yml"
    path.write_text(_bomb())
    start = time.process_time()  # CPU time: a hang, not a loaded machine, fails
    with pytest.raises(ValueError, match=r"config\.yml is refused: its aliases expand"):
        zoo.read_run_yaml(path)
    assert time.process_time() - start < 5.0


def test_a_conf_file_bomb_is_refused_by_train(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.chdir(tmp_path)
    entry = "CartPole-v1:\n  n_timesteps: 100\n  policy: MlpPolicy\n"
    (tmp_path / "bomb.yml").write_text(entry + _bomb(indent="  "))
    start = time.perf_counter()
    line = _one_line_error(["train", "--algo", "dqn", "--env", "CartPole-v1", "-conf", "bomb.yml"], capsys)
    assert time.perf_counter() - start < 5.0  # the CLI's imports included
    assert line.startswith("sb3-ocean train: error: --conf-file bomb.yml is refused: its aliases"), line
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bomb.yml"]


def test_a_conf_file_that_is_a_directory_is_called_one(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.chdir(tmp_path)
    (tmp_path / "conf.yml").mkdir()
    line = _one_line_error(["train", "--algo", "dqn", "--env", "CartPole-v1", "-conf", "conf.yml"], capsys)
    assert "--conf-file conf.yml is a directory" in line


def test_a_settings_bomb_is_refused_by_evaluate(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.chdir(tmp_path)
    (tmp_path / "bomb.yaml").write_text("n_vessels: 1\n" + _bomb())
    argv = ["evaluate", "--planner", "random", "--settings", "bomb.yaml", "--n-scenarios", "1"]
    argv += ["--out", "out"]
    start = time.perf_counter()
    line = _one_line_error(argv, capsys)
    assert time.perf_counter() - start < 5.0
    assert "--settings: bomb.yaml is refused: its aliases expand" in line
    assert not (tmp_path / "out").exists()


# -- inputs are never outputs; files the tool did not write are replaced only with --force ---------------


@pytest.fixture(scope="module")
def forecast_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from test_io import oisst

    return oisst(tmp_path_factory.mktemp("round2") / "oisst_forecast.nc", offset=0.3)


def _plan(forecast: Path, *extra: str) -> list[str]:
    box = ["--box", "124", "129", "16", "21", "--resolution", "0.1"]
    return ["plan", "--forecast", str(forecast), *box, "--start", "125.0,17.0", *extra]


def test_plan_out_equal_to_the_observations_is_refused_even_with_force(
    forecast_file: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    obs = tmp_path / "day1.csv"
    obs.write_text("time,lon,lat,value\n0,125.0,17.0,22.5\n6,125.0,17.5,22.4\n", encoding="utf-8")
    before = obs.read_bytes()
    for force in ([], ["--force"]):
        argv = _plan(forecast_file, "--observations", str(obs), "--replan-every", "24h", "--out", str(obs))
        line = _one_line_error([*argv, *force], capsys)
        assert f"--out {obs} is also the --observations file" in line
        assert obs.read_bytes() == before


def test_plan_out_equal_to_the_forecast_is_refused(
    forecast_file: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    before = forecast_file.read_bytes()
    line = _one_line_error(_plan(forecast_file, "--plot", str(forecast_file), "--force"), capsys)
    assert "--plot must be a .png file" in line  # the suffix is checked first
    link = tmp_path / "forecast.csv"
    link.symlink_to(forecast_file)
    line = _one_line_error(_plan(forecast_file, "--out", str(link), "--force"), capsys)
    assert "is also the --forecast file" in line
    assert forecast_file.read_bytes() == before


@pytest.mark.parametrize("name", ["notes.csv", "route.gpx", "map.geojson", "figure.png"])
def test_plan_does_not_replace_a_file_it_did_not_write(
    name: str, forecast_file: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    mine = tmp_path / name
    mine.write_bytes(b"the user's own file\n")
    flag = "--plot" if name.endswith(".png") else "--out"
    line = _one_line_error(_plan(forecast_file, flag, str(mine)), capsys)
    assert f"{flag} {mine} exists and was not written by sb3-ocean: give --force" in line
    assert mine.read_bytes() == b"the user's own file\n"


def test_plan_replaces_its_own_outputs_and_others_with_force(
    forecast_file: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    outputs = [tmp_path / "p.geojson", tmp_path / "p.gpx", tmp_path / "p.csv"]
    png = tmp_path / "p.png"
    for out in outputs:
        argv = _plan(forecast_file, "--planner", "lawnmower", "--out", str(out))
        assert cli.main(argv) == 0
        assert cli.main(argv) == 0, capsys.readouterr().err  # its own file: replaced without --force
    argv = _plan(forecast_file, "--planner", "lawnmower", "--plot", str(png))
    assert cli.main(argv) == 0 and cli.main(argv) == 0, capsys.readouterr().err
    other = tmp_path / "other.csv"
    other.write_text("a,b\n1,2\n")
    assert cli.main(_plan(forecast_file, "--planner", "lawnmower", "--out", str(other), "--force")) == 0
    assert other.read_text().startswith("vessel,sample,")
    capsys.readouterr()


def test_plan_out_naming_a_directory_is_one_line(
    forecast_file: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (tmp_path / "plan.csv").mkdir()
    line = _one_line_error(_plan(forecast_file, "--out", str(tmp_path / "plan.csv")), capsys)
    assert f"--out {tmp_path / 'plan.csv'} is a directory, not a file" in line
    line = _one_line_error(["plan", "--forecast", str(tmp_path), "--start", "1,1", "--out", "x.csv"], capsys)
    assert f"--forecast: {tmp_path} is a directory" in line


def test_evaluate_csv_onto_a_model_zip_is_refused(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.chdir(tmp_path)
    model = tmp_path / "model.zip"
    model.write_bytes(b"PK\x03\x04 a model zip")
    argv = ["evaluate", "--model", f"d3qn:{model}", "--n-scenarios", "1", "--csv", str(model)]
    for force in ([], ["--force"]):
        line = _one_line_error([*argv, *force], capsys)
        assert f"--csv {model} is also the --model file" in line
    other = tmp_path / "results.csv"
    other.write_bytes(b"PK\x03\x04 another zip")
    argv = ["evaluate", "--planner", "random", "--n-scenarios", "1", "--csv", str(other)]
    assert "--csv results.csv exists and was not written by sb3-ocean" in _one_line_error(
        [*argv[:-1], "results.csv"], capsys
    )
    assert model.read_bytes() == b"PK\x03\x04 a model zip" and other.read_bytes() == b"PK\x03\x04 another zip"


def test_scenario_out_does_not_replace_an_input_or_a_foreign_file(
    forecast_file: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.chdir(tmp_path)
    before = forecast_file.read_bytes()
    argv = ["scenario", "--truth", str(forecast_file), "--background-start", "2021-01-01", "--out"]
    line = _one_line_error([*argv, str(forecast_file), "--force"], capsys)
    assert f"--out {forecast_file} is also the --truth file" in line
    assert forecast_file.read_bytes() == before
    foreign = tmp_path / "foreign.nc"
    foreign.write_bytes(b"CDF\x01 not a scenario")
    line = _one_line_error(["scenario", "--season", "winter", "--out", "foreign.nc"], capsys)
    assert "--out foreign.nc exists and was not written by sb3-ocean: give --force" in line
    assert foreign.read_bytes() == b"CDF\x01 not a scenario"


def test_scenario_replaces_its_own_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    from sb3_ocean.ocean.netcdf import holds_scenario

    monkeypatch.chdir(tmp_path)
    assert cli.main(["scenario", "--season", "winter", "--out", "s.nc"]) == 0
    assert holds_scenario(tmp_path / "s.nc")
    assert cli.main(["scenario", "--season", "winter", "--index", "1", "--out", "s.nc"]) == 0
    assert "eval scenario 1" in capsys.readouterr().out


def test_resume_of_a_run_without_args_yml_is_refused(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    from sb3_ocean.common.checkpoints import Checkpoint
    from sb3_ocean.zoo.manager import check_resumed_run

    run = tmp_path / "logs" / "d3qn" / "sb3_ocean-USVSampling-v0_1"
    run.mkdir(parents=True)
    checkpoint = Checkpoint(run, "D3QN", num_timesteps=10, total_timesteps=20, model_file="m.zip")
    with pytest.raises(ValueError, match=r"has no <env>/args.yml naming its env"):
        check_resumed_run(run, checkpoint, "D3QN", "sb3_ocean/USVSamplingBarrier-v0")
    (run / "sb3_ocean-USVSampling-v0").mkdir()
    (run / "sb3_ocean-USVSampling-v0" / "args.yml").write_text("algo: d3qn\n")
    with pytest.raises(ValueError, match=r"has no <env>/args.yml naming its env"):
        check_resumed_run(run, checkpoint, "D3QN", "sb3_ocean/USVSamplingBarrier-v0")
    (run / "sb3_ocean-USVSampling-v0" / "args.yml").write_text("env: sb3_ocean/USVSampling-v0\n")
    with pytest.raises(ValueError, match="is a run of env sb3_ocean/USVSampling-v0, not of"):
        check_resumed_run(run, checkpoint, "D3QN", "sb3_ocean/USVSamplingBarrier-v0")
    check_resumed_run(run, checkpoint, "D3QN", "sb3_ocean/USVSampling-v0")


def test_every_grid_dimension_is_in_the_reproduction_fingerprint(tmp_path: Path) -> None:
    from sb3_ocean.experiments import reproduce as rp

    base = {"out": str(tmp_path / "r"), "profile": "smoke"}
    rp._check_folder(rp.ReproduceConfig(**base), force=False)
    changes = {
        "seeds": (1,),
        "rows": ("single",),
        "seasons": ("summer",),
        "algos": ("d3qn",),
        "planners": ("random",),
        "rewards": ("assimilation",),
    }
    for name, value in changes.items():
        with pytest.raises(ValueError, match=rf"made with {name}=.*, not {name}="):
            rp._check_folder(rp.ReproduceConfig(**base, **{name: value}), force=False)
    rp._check_folder(rp.ReproduceConfig(**base), force=False)  # the same grid resumes
    (tmp_path / "r" / rp.CONFIG_FILE).write_text("{not json")
    with pytest.raises(ValueError, match=r"reproduce\.json cannot be read as JSON"):
        rp._check_folder(rp.ReproduceConfig(**base), force=False)


def test_reproduce_seeds_in_a_folder_of_other_seeds_is_a_one_line_error(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    from sb3_ocean.experiments import reproduce as rp

    monkeypatch.chdir(tmp_path)
    rp._check_folder(rp.ReproduceConfig(out="r", profile="smoke"), force=False)
    marker = (tmp_path / "r" / rp.CONFIG_FILE).read_bytes()
    line = _one_line_error(["reproduce", "--profile", "smoke", "--out", "r", "--seeds", "1"], capsys)
    assert "made with seeds=[0], not seeds=[1]" in line
    assert (tmp_path / "r" / rp.CONFIG_FILE).read_bytes() == marker
    assert sorted(p.name for p in (tmp_path / "r").iterdir()) == [rp.CONFIG_FILE]


# -- class names are checked without importing their modules ------------------------------------------


def _fresh_interpreter(code: str) -> str:
    import subprocess
    import sys

    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    return done.stdout


@pytest.mark.parametrize(
    "name",
    [
        "rl_zoo3.benchmark.X",  # a script: importing it runs its module code
        "rl_zoo3.record_video.X",
        "sb3_ocean.cli.__main__.X",  # importing it runs the command line
    ],
)
def test_check_named_classes_imports_no_module_it_is_given(name: str) -> None:
    module = name.rpartition(".")[0]
    code = (
        "import sys\n"
        "from sb3_ocean import zoo\n"
        f"assert {module!r} not in sys.modules\n"
        "try:\n"
        f"    zoo.check_named_classes({{'callback': [{name!r}]}}, 'conf.yml')\n"
        "except ValueError as error:\n"
        "    print(error)\n"
        f"print({module!r} in sys.modules)\n"
    )
    message, imported = _fresh_interpreter(code).strip().splitlines()
    assert imported == "False"
    assert f"conf.yml callback: {name!r} names module {module!r}, which is not among" in message


def test_classes_of_the_loaded_api_are_still_taken() -> None:
    entry = {
        "env_wrapper": [
            "stable_baselines3.common.atari_wrappers.AtariWrapper",
            "rl_zoo3.wrappers.HistoryWrapper",
        ],
        "callback": [
            "rl_zoo3.callbacks.SaveVecNormalizeCallback",
            "sb3_ocean.common.callbacks.HParamCallback",
        ],
        "vec_env_wrapper": "sb3_ocean.common.vec_env.FleetVecEnv",
    }
    zoo.check_named_classes(entry, "conf.yml")
    with pytest.raises(ValueError, match=r"'rl_zoo3\.callbacks\.Nope'"):
        zoo.check_named_classes({"callback": "rl_zoo3.callbacks.Nope"}, "conf.yml")


# -- tracebacks and silent acceptances ------------------------------------------------------------------

TRAIN = ["train", "--algo", "dqn", "--env", "CartPole-v1"]
ENJOY = ["enjoy", "--algo", "dqn", "--env", "CartPole-v1"]


@pytest.mark.parametrize(
    ("argv", "field"),
    [
        ([*TRAIN, "--log-interval", "0"], "--log-interval must be >= 1 (episodes or rollouts) or -1"),
        ([*TRAIN, "--log-interval", "-3"], "--log-interval must be >= 1 (episodes or rollouts) or -1"),
        ([*TRAIN, "--num-threads", "0"], "--num-threads must be >= 1 or -1 (PyTorch's default), got 0"),
        ([*ENJOY, "--num-threads", "-2"], "--num-threads must be >= 1 or -1 (PyTorch's default), got -2"),
        ([*TRAIN, "--seed", "-5"], "--seed must be >= 0 or -1 (draw one and print it), got -5"),
        ([*ENJOY, "--seed", "-1"], "--seed must be >= 0, got -1"),
        (["reproduce", "--profile", "smoke", "--n-scenarios", "20000", "--dry-run"],
         "n_scenarios (--n-scenarios) must be in [1, 5,000]"),
    ],
)
def test_flags_out_of_range_are_one_line_errors(
    argv: list[str], field: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    monkeypatch.chdir(tmp_path)
    assert field in _one_line_error(argv, capsys)
    assert list(tmp_path.iterdir()) == []


def test_a_trial_id_beyond_the_study_is_a_one_line_error(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    import optuna

    monkeypatch.chdir(tmp_path)
    storage = optuna.storages.JournalStorage(optuna.storages.journal.JournalFileBackend("study.log"))
    study = optuna.create_study(storage=storage, study_name="s")
    study.enqueue_trial({"x": 1.0})
    study.optimize(lambda trial: trial.suggest_float("x", 0, 2), n_trials=2)
    before = (tmp_path / "study.log").read_bytes()
    for trial_id in ("2", "-1"):
        argv = [*TRAIN, "--storage", "study.log", "--study-name", "s", "--trial-id", trial_id]
        line = _one_line_error(argv, capsys)
        assert f"--trial-id must be a trial of study 's': allowed [0, 1], got {trial_id}" in line
    assert sorted(p.name for p in tmp_path.iterdir()) == ["study.log"]
    assert (tmp_path / "study.log").read_bytes() == before


def test_training_more_steps_than_asked_prints_a_note(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.chdir(tmp_path)
    argv = ["train", "--algo", "ppo", "--env", "CartPole-v1", "-n", "100", "--eval-freq", "-1"]
    argv += ["--verbose", "0"]
    assert cli.main(argv) == 0
    err = capsys.readouterr().err
    # rl_zoo3's CartPole entry for PPO: 8 envs of 32 steps per rollout
    note = "Note: trained 256 environment steps, not the 100 asked for: PPO collects whole rollouts of "
    assert note + "n_steps x n_envs = 32 x 8 = 256 steps" in err


def test_a_fleet_trained_past_a_small_n_prints_a_note(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.chdir(tmp_path)
    argv = ["train", "--algo", "d3qn", "--env", "sb3_ocean/USVFleet5-v0", "-n", "10", "--eval-freq", "-1"]
    argv += ["--verbose", "0"]
    assert cli.main(argv) == 0
    err = capsys.readouterr().err
    # zoo_configs/d3qn.yml: train_freq 4 on each of the fleet's 5 vessel slots, 20 steps at a time
    note = "Note: trained 20 environment steps, not the 10 asked for: D3QN collects whole train_freq units "
    assert note + "(4 step(s) on each of its 5 env slot(s))" in err
    assert sum(line.startswith("Note: trained") for line in err.splitlines()) == 1


def test_a_buffer_larger_than_the_memory_is_refused_at_once() -> None:
    from sb3_ocean import D3QN, D3RQN, DRQN
    from sb3_ocean.common.validation import physical_memory_bytes

    assert physical_memory_bytes() is not None
    for cls in (D3QN, DRQN, D3RQN):
        start = time.process_time()  # CPU time: a hang, not a loaded machine, fails
        with pytest.raises(ValueError, match=r"^buffer_size=1,000,000,000,000 transitions needs .* TiB"):
            cls("MlpPolicy", "CartPole-v1", buffer_size=10**12)
        assert time.process_time() - start < 5.0


def test_start_headings_outside_a_turn_are_refused() -> None:
    from sb3_ocean.envs.config import default_config

    for heading in (720.0, 360.0, -360.0):
        with pytest.raises(ValueError, match=r"start_headings_deg must lie in \(-360, 360\) degrees"):
            default_config(start_cells=((10.0, 10.0),), start_headings_deg=(heading,))
    config = default_config(start_cells=((10.0, 10.0),), start_headings_deg=(345.0,))
    assert config.start_headings_deg == (345.0,)
    config = default_config(start_cells=((10.0, 10.0),), start_headings_deg=(-45.0,))
    assert config.start_headings_deg == (-45.0,)


def _pond():
    """A 5 x 5 pond inside an island: no 5-cell move leaves it."""
    import numpy as np

    from sb3_ocean.ocean.grid import Grid
    from sb3_ocean.ocean.scenario import Scenario

    grid = Grid.from_box(124, 129, 16, 21, 0.1)
    sea = np.ones(grid.shape, bool)
    sea[20:31, 20:31] = False
    sea[23:28, 23:28] = True
    truth = np.where(sea, 25.0, np.nan) + np.zeros((21, 1, 1))
    return Scenario(grid=grid, truth=truth, background=truth[::2], sea=sea, barrier=~sea)


def test_a_boxed_in_start_warns_and_an_open_one_does_not() -> None:
    import warnings

    from sb3_ocean.envs.usv_env import USVSamplingEnv

    boxed = USVSamplingEnv(scenarios=[_pond()], start_cells=((25.0, 25.0),), start_headings_deg=(0.0,))
    from sb3_ocean.envs import BoxedInWarning

    with pytest.warns(BoxedInWarning, match=r"vessel 0 starts boxed in at cell \(25, 25\).*every step is"):
        boxed.reset(seed=0)
    assert boxed.step(3)[4]["refused"]
    open_water = USVSamplingEnv(scenarios=[_pond()], start_cells=((10.0, 10.0),), start_headings_deg=(0.0,))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        open_water.reset(seed=0)


def test_env_step_refuses_bools_and_reset_names_unknown_options() -> None:
    import numpy as np

    from sb3_ocean.envs.fleet import USVFleetEnv
    from sb3_ocean.envs.usv_env import USVSamplingEnv

    env = USVSamplingEnv(scenarios=[_pond()], start_cells=((10.0, 10.0),), start_headings_deg=(0.0,))
    unused = r"reset options \['scenario_idx'\] are not used \(did you mean 'scenario_index'\?\)"
    with pytest.warns(UserWarning, match=unused):
        env.reset(seed=0, options={"scenario_idx": 0})
    for action in (True, np.bool_(False)):
        with pytest.raises(ValueError, match=r"action must be an int in 0\.\.6"):
            env.step(action)
    fleet = USVFleetEnv(
        scenarios=[_pond()],
        n_vessels=2,
        start_cells=((10.0, 10.0), (10.0, 40.0)),
        start_headings_deg=(0.0, 0.0),
    )
    fleet.reset(seed=0)
    with pytest.raises(ValueError, match=r"actions names agent\(s\) \['usv_9'\] not in the fleet"):
        fleet.step({**{a: 3 for a in fleet.agents}, "usv_9": 3})
    with pytest.raises(ValueError, match=r"must be an int in 0\.\.6, got True"):
        fleet.step({a: True for a in fleet.agents})
    fleet.step({a: 3 for a in fleet.agents})


@pytest.mark.parametrize(
    ("content", "message"),
    [
        ("time,lon,lat,value,vessel\n0,125.0,17.0,22.5,0\n6,125.0,17.5,22.4,3\n",
         "line 3: vessel 3 does not exist; allowed: 0..0 (one per vessel start)"),
        ("time,lon,lat,value,vessel\n0,125.0,17.0,22.5,0.5\n",
         "line 2: vessel must be an integer >= 0, got '0.5'"),
        ("time,lon,lat,value\n0,125.0,17.0,nan\n", "line 2: value must be a finite number, got 'nan'"),
        (b"time,lon,lat,value\n0,125.0,17.0,\xff\xfe\n", "is not a UTF-8 text CSV file"),
        (b"time,lon,lat,value\n0,125.0,\x0017.0,22\n", "line 2: could not convert string to float"),
    ],
)
def test_bad_observation_files_name_the_file_and_line(
    content: str | bytes,
    message: str,
    forecast_file: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    obs = tmp_path / "obs.csv"
    if isinstance(content, bytes):
        obs.write_bytes(content)
    else:
        obs.write_text(content, encoding="utf-8")
    out = str(tmp_path / "p.csv")
    argv = _plan(forecast_file, "--observations", str(obs), "--replan-every", "24h", "--out", out)
    line = _one_line_error(argv, capsys)
    assert f"observations file '{obs}'" in line and message in line
    assert not (tmp_path / "p.csv").exists()


def test_corrupt_records_name_their_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    from sb3_ocean.experiments import reproduce as rp
    from sb3_ocean.experiments import training

    monkeypatch.chdir(tmp_path)
    (tmp_path / "study.log").write_text('garbage\n{"op_code": 0\n')
    optimize = ["optimize", "--algo", "dqn", "--env", "CartPole-v1", "--study-name", "s", "-n", "10"]
    line = _one_line_error([*optimize, "--storage", "study.log"], capsys)
    assert "--storage study.log cannot be read as an Optuna journal (JSONDecodeError" in line
    (tmp_path / "dir.log").mkdir()
    line = _one_line_error([*optimize, "--storage", "dir.log"], capsys)
    assert "--storage dir.log is a directory" in line
    config = rp.ReproduceConfig(out=str(tmp_path / "r"), profile="smoke")
    run = rp.train_runs(config)[0]
    run.folder(config.out).mkdir(parents=True)
    run.model_path(config.out).write_bytes(b"a model")
    (run.folder(config.out) / "run.json").write_text("{truncated")
    with pytest.raises(ValueError, match=r"run\.json cannot be read as JSON .*remove it to train the run"):
        training.finished_run(run, config.out)
    (run.folder(config.out) / "run.json").write_text("[1]")
    with pytest.raises(ValueError, match=r"run\.json must hold a JSON object, got list"):
        training.finished_run(run, config.out)


# -- first use: west longitudes ---------------------------------------------------------------------------


@pytest.fixture(scope="module")
def atlantic_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """An OISST-shaped daily file west of Greenwich, in 0-360 longitudes (45 W to 33 W)."""
    import numpy as np
    import xarray as xr
    from test_io import daily, field3, write

    lon = np.arange(315.125, 327.0, 0.25)
    lat = np.arange(12.125, 24.0, 0.25)
    times = daily(8) + np.timedelta64(12, "h")
    lon2, lat2 = np.meshgrid(lon, lat)
    ds = xr.Dataset(
        {"sst": (("time", "lat", "lon"), field3(times, lon2, lat2, 0.3, lon0=315.0), {"units": "Celsius"})},
        coords={
            "time": times,
            "lat": ("lat", lat, {"units": "degrees_north"}),
            "lon": ("lon", lon, {"units": "degrees_east"}),
        },
    )
    return write(ds, tmp_path_factory.mktemp("atlantic") / "atlantic.nc")


@pytest.mark.parametrize("box", [["-44", "-34", "14", "22"], ["316", "326", "14", "22"]])
def test_west_longitude_starts_in_either_convention(
    box: list[str], atlantic_file: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    rows = []
    for start in ("-39,18", "321,18"):
        out = tmp_path / f"{start.replace(',', '_')}.csv"
        argv = ["plan", "--forecast", str(atlantic_file), "--box", *box, "--resolution", "0.1"]
        argv += ["--start", start, "--planner", "lawnmower", "--out", str(out)]  # "--start -39,18": two words
        status = cli.main(argv)
        assert status == 0, capsys.readouterr().err
        rows.append(out.read_text().splitlines())
    assert rows[0] == rows[1] and len(rows[0]) == 22  # the header and 21 samples, the same plan
    first = rows[0][1].split(",")
    lon = float(first[5])
    assert lon == pytest.approx(-39.0, abs=0.06)  # the reader gives the box -180..180 longitudes
    capsys.readouterr()


def test_a_one_scenario_table_shows_no_standard_error() -> None:
    from sb3_ocean.evaluation.scores import MetricSummary
    from sb3_ocean.experiments.tables import PaperTable

    def table(n: int) -> str:
        cells = {("single", "random"): MetricSummary(mean=0.31, std=0.0, sem=0.0, n=n)}
        return PaperTable("winter", ("single",), ("random",), cells, 0.5, n_scenarios=n).to_markdown()

    one = table(1)
    assert "±" not in one and "on 1 scenario per cell (no standard error)" in one and "0.31000" in one
    assert "mean ± standard error over 2 scenarios per cell" in table(2) and "0.31000 ± 0.00000" in table(2)
