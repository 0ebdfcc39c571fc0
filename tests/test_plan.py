"""``sb3-ocean plan``: from a forecast file to waypoints (GeoJSON, GPX, CSV), and re-planning.

The forecast files are written here in the shapes of the products (OISST's packed daily file, real NEMO
output from the optional iris-sample-data package), as tests/test_io.py writes them.
"""

from __future__ import annotations

import csv
import itertools
import json
import math
from pathlib import Path

import numpy as np
import pytest
import xarray as xr
from test_io import daily, field3, oisst, write

from sb3_ocean import cli
from sb3_ocean.envs.starts import wet_stencil
from sb3_ocean.ocean.generator import generate_scenario
from sb3_ocean.ocean.grid import EARTH_RADIUS_KM, Grid, bilinear
from sb3_ocean.ocean.scenario import Scenario
from sb3_ocean.planning import (
    Plan,
    VesselStart,
    cell_size_km,
    load_forecast,
    load_members,
    make_plan,
    observation_samples,
    output_format,
    paper_speed_kmh,
    parse_speed,
    plan_text,
    planning_scenario,
    read_observations,
    replan,
    replan_frame,
    speed_cells,
    write_plan,
)

geojson = pytest.importorskip("geojson")
gpxpy = pytest.importorskip("gpxpy")

PAPER_BOX = ["124", "129", "16", "21"]
LAND = (126.0, 127.0, 19.0, 20.0)  # the OISST fixture's land block (lon, lon, lat, lat)


def haversine_km(lon1: np.ndarray, lat1: np.ndarray, lon2: np.ndarray, lat2: np.ndarray) -> np.ndarray:
    p1, p2 = np.deg2rad(lat1), np.deg2rad(lat2)
    dp, dl = p2 - p1, np.deg2rad(lon2 - lon1)
    a = np.sin(dp / 2) ** 2 + np.cos(p1) * np.cos(p2) * np.sin(dl / 2) ** 2
    return 2 * EARTH_RADIUS_KM * np.arcsin(np.sqrt(a))


def plan_args(forecast_file: Path, *extra: str) -> list[str]:
    """``sb3-ocean plan`` on the forecast file over the paper's box at 1/10 degree, then ``extra``."""
    return ["plan", "--forecast", str(forecast_file), "--box", *PAPER_BOX, "--resolution", "0.1", *extra]


def run_cli(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    try:
        status = cli.main(argv)
    except SystemExit as exit_info:
        status = int(exit_info.code or 0)
    out = capsys.readouterr()
    return status, out.out, out.err


def assert_on_water_in_box(plan: Plan, scenario: Scenario) -> None:
    grid = scenario.grid
    s = plan.samples
    assert np.all((s["lon"] >= grid.lon[0]) & (s["lon"] <= grid.lon[-1]))
    assert np.all((s["lat"] >= grid.lat[0]) & (s["lat"] <= grid.lat[-1]))
    x, y = grid.lonlat_to_xy(s["lon"], s["lat"])
    rows, cols = np.rint(y).astype(int), np.rint(x).astype(int)
    assert scenario.sea[rows, cols].all() and not scenario.barrier[rows, cols].any()
    wet = wet_stencil(scenario.sea)
    corner = np.floor(y).astype(int), np.floor(x).astype(int)
    assert wet[np.minimum(corner[0], grid.shape[0] - 2), np.minimum(corner[1], grid.shape[1] - 2)].all()


@pytest.fixture(scope="module")
def forecast_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return oisst(tmp_path_factory.mktemp("plan") / "oisst_forecast.nc", offset=0.3)


# -- the headline: a plan for 2 vessels from an OISST-shaped file --------------------------------------


def test_two_vessel_plan_from_an_oisst_file(
    forecast_file: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "plan.geojson"
    argv = plan_args(forecast_file, "--start", "125.0,17.0", "--start", "128.0,20.5,180", "--out", str(out))
    status, stdout, err = run_cli(argv, capsys)  # its time is measured in docs/plan.md, not asserted
    assert status == 0, err
    assert "2 vessel(s) x 21 samples" in stdout

    collection = geojson.loads(out.read_text(encoding="utf-8"))
    assert collection.is_valid, collection.errors()
    lines = [f for f in collection["features"] if f["geometry"]["type"] == "LineString"]
    points = [f for f in collection["features"] if f["geometry"]["type"] == "Point"]
    assert len(lines) == 2 and len(points) == 42
    assert lines[0]["geometry"]["coordinates"][0] == [125.0, 17.0]  # lon, lat order (RFC 7946)
    assert lines[1]["geometry"]["coordinates"][0] == [128.0, 20.5]
    for v, line in enumerate(lines):
        mine = [p for p in points if p["properties"]["vessel"] == v]
        assert [p["properties"]["sample"] for p in mine] == list(range(21))
        assert [p["geometry"]["coordinates"] for p in mine] == line["geometry"]["coordinates"]
        times = np.array([np.datetime64(p["properties"]["time"].removesuffix("Z")) for p in mine])
        assert times[0] == np.datetime64("2021-01-01T12:00")  # the file's first time (OISST: noon)
        assert np.all(np.diff(times) == np.timedelta64(6, "h"))
        std = np.array([p["properties"]["posterior_std_k"] for p in mine])
        assert np.all((std > 0) & (std < 0.22))  # below the prior everywhere a sample is taken

    scenario, _ = load_forecast(forecast_file, box=(124, 129, 16, 21), resolution=0.1)
    lon = np.array([p["geometry"]["coordinates"][0] for p in points])
    lat = np.array([p["geometry"]["coordinates"][1] for p in points])
    x, y = scenario.grid.lonlat_to_xy(lon, lat)
    assert scenario.grid.contains_xy(x, y).all()
    assert scenario.sea[np.rint(y).astype(int), np.rint(x).astype(int)].all()
    assert not np.any((lon > LAND[0]) & (lon < LAND[1]) & (lat > LAND[2]) & (lat < LAND[3]))


def test_plan_kinematics_and_every_waypoint_on_water(forecast_file: Path) -> None:
    scenario, start = load_forecast(forecast_file, box=(124, 129, 16, 21), resolution=0.1)
    starts = [VesselStart(125.0, 17.0, 0.0), VesselStart(127.5, 18.5)]
    plan = make_plan(scenario, starts, planner="greedy_eta", start_time=start)
    assert plan.samples.size == 42 and plan.n_vessels == 2
    assert plan.speed_cells == pytest.approx(5.0)  # the paper's speed on the paper's grid
    assert_on_water_in_box(plan, scenario)
    step_km = plan.speed_kmh * 6.0
    shortest = min(scenario.grid.dx_km, scenario.grid.dy_km) * np.cos(np.deg2rad(21 - 16.05)) / 1.0
    for v in range(2):
        rows = plan.vessel(v)
        assert np.all(np.diff(rows["time_h"]) == 6.0)
        legs = haversine_km(rows["lon"][:-1], rows["lat"][:-1], rows["lon"][1:], rows["lat"][1:])
        moved = legs > 1e-6
        assert moved.sum() >= 15
        # No leg asks more than the vessel's speed; none is shorter than the shortest cell side allows.
        assert np.all(legs[moved] <= step_km * (1 + 1e-6))
        assert np.all(legs[moved] >= 5 * shortest * 0.99)
    # The forecast is the only field: the planned sample value is the forecast there.
    np.testing.assert_array_equal(plan.samples["value"], plan.samples["background"])


def test_legs_match_the_speed_within_one_percent_on_square_cells() -> None:
    # 1/10-degree cells on the equator are square in km to 0.1 %: every leg is speed x 6 h.
    grid = Grid.from_box(-2.5, 2.5, -2.5, 2.5, 0.1)
    lon2, lat2 = np.meshgrid(grid.lon, grid.lat)
    background = np.stack([27.0 + 0.3 * np.sin(lon2 + 0.05 * t) * np.cos(2 * lat2) for t in range(11)])
    forecast = Scenario(
        grid=grid,
        truth=np.repeat(background[:1], 21, axis=0),
        background=background,
        sea=np.ones(grid.shape, bool),
        barrier=np.zeros(grid.shape, bool),
    )
    plan = make_plan(
        forecast, [VesselStart(0.0, 0.0, 45.0)], planner="greedy_variance", speed_kmh=parse_speed("5kn")
    )
    rows = plan.vessel(0)
    legs = haversine_km(rows["lon"][:-1], rows["lat"][:-1], rows["lon"][1:], rows["lat"][1:])
    moved = legs > 1e-6
    assert moved.sum() >= 15
    np.testing.assert_allclose(legs[moved], 5 * 1.852 * 6.0, rtol=0.01)


def test_gpx_and_csv_parse_back_to_the_same_waypoints(forecast_file: Path, tmp_path: Path) -> None:
    scenario, start = load_forecast(forecast_file, box=(124, 129, 16, 21), resolution=0.1)
    plan = make_plan(
        scenario, [VesselStart(125.0, 17.0), VesselStart(128.0, 17.0)], planner="lawnmower", start_time=start
    )
    gpx = gpxpy.parse(write_plan(plan, tmp_path / "plan.gpx").read_text(encoding="utf-8"))
    assert gpx.version == "1.1" and len(gpx.routes) == 2
    with write_plan(plan, tmp_path / "plan.csv").open(newline="", encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 42
    for v, route in enumerate(gpx.routes):
        mine = [r for r in rows if int(r["vessel"]) == v]
        assert len(route.points) == 21
        assert [p.latitude for p in route.points] == [float(r["lat"]) for r in mine]
        assert [p.longitude for p in route.points] == [float(r["lon"]) for r in mine]
        times = [p.time for p in route.points]
        assert times[0].isoformat() == "2021-01-01T12:00:00+00:00"
        assert {(b - a).total_seconds() for a, b in itertools.pairwise(times)} == {6 * 3600.0}
        np.testing.assert_allclose([float(r["lon"]) for r in mine], plan.vessel(v)["lon"], atol=1e-6)


def test_the_plan_is_deterministic_and_seeded(forecast_file: Path) -> None:
    scenario, _ = load_forecast(forecast_file, box=(124, 129, 16, 21), resolution=0.1)
    starts = [VesselStart(125.0, 17.0)]
    a = make_plan(scenario, starts, planner="random", seed=3)
    b = make_plan(scenario, starts, planner="random", seed=3)
    c = make_plan(scenario, starts, planner="random", seed=4)
    np.testing.assert_array_equal(a.samples, b.samples)
    assert not np.array_equal(a.samples["lon"], c.samples["lon"])


def test_the_plan_uses_no_truth(forecast_file: Path) -> None:
    scenario, _ = load_forecast(forecast_file, box=(124, 129, 16, 21), resolution=0.1)
    poisoned = Scenario(
        grid=scenario.grid,
        truth=scenario.truth + 5.0,
        background=scenario.background,
        sea=scenario.sea,
        barrier=scenario.barrier,
        season=scenario.season,
    )
    starts = [VesselStart(125.0, 17.0), VesselStart(128.0, 17.0)]
    a, b = make_plan(scenario, starts), make_plan(poisoned, starts)
    np.testing.assert_array_equal(a.samples, b.samples)
    np.testing.assert_array_equal(a.posterior_std, b.posterior_std)
    np.testing.assert_allclose(planning_scenario(poisoned).truth, planning_scenario(scenario).truth)


# -- speeds, starts and errors -------------------------------------------------------------------------


def test_speeds_and_their_units() -> None:
    assert parse_speed("10kn") == pytest.approx(18.52)
    assert parse_speed("18km/h") == pytest.approx(18.0)
    assert parse_speed("2.5 m/s") == pytest.approx(9.0)
    from sb3_ocean.envs.config import paper_grid

    assert speed_cells(paper_speed_kmh(), paper_grid()) == pytest.approx(5.0)
    assert paper_speed_kmh() / 1.852 == pytest.approx(5.0, abs=0.05)  # about 5 knots
    coarse = Grid.from_box(124, 129, 16, 21, 0.25)
    assert speed_cells(paper_speed_kmh(), coarse) == pytest.approx(2.0)
    assert cell_size_km(coarse) == pytest.approx(0.25 * math.pi * EARTH_RADIUS_KM / 180)
    for bad in ("10", "fast", "10mph", "-3kn", "0kn"):
        with pytest.raises(ValueError, match="speed"):
            parse_speed(bad)
    with pytest.raises(ValueError, match="cells per 6 h"):
        speed_cells(parse_speed("0.5kn"), paper_grid())


def test_vessel_starts_parse_and_validate() -> None:
    assert VesselStart.parse("125.5,17.25") == VesselStart(125.5, 17.25, None)
    assert VesselStart.parse("125.5, 17.25, 270") == VesselStart(125.5, 17.25, 270.0)
    for bad in ("125.5", "a,b", "1,2,3,4"):
        with pytest.raises(ValueError, match="LON,LAT"):
            VesselStart.parse(bad)
    with pytest.raises(ValueError, match=r"VesselStart\.lat"):
        VesselStart(0.0, 95.0)


def test_compass_heading_is_the_first_move(forecast_file: Path) -> None:
    scenario, _ = load_forecast(forecast_file, box=(124, 129, 16, 21), resolution=0.1)
    plan = make_plan(scenario, [VesselStart(125.0, 17.0, 0.0)], planner="lawnmower")
    # Heading north (compass 0): within the first move's +-45 degrees of the start heading.
    rows = plan.vessel(0)
    bearing = math.degrees(math.atan2(rows["lon"][1] - rows["lon"][0], rows["lat"][1] - rows["lat"][0]))
    assert abs(bearing) <= 45.0 + 1e-9


def boxed_in_forecast() -> Scenario:
    grid = Grid.from_box(124, 129, 16, 21, 0.1)
    sea = np.ones(grid.shape, bool)
    sea[20:31, 20:31] = False
    sea[23:28, 23:28] = True  # a 5 x 5 pond inside an island: no 5-cell move leaves it
    background = np.where(sea, 25.0, np.nan) + np.zeros((11, 1, 1))
    return Scenario(
        grid=grid, truth=np.repeat(background[:1], 21, axis=0), background=background, sea=sea, barrier=~sea
    )


def test_starts_on_land_outside_or_boxed_in_are_refused(forecast_file: Path) -> None:
    scenario, _ = load_forecast(forecast_file, box=(124, 129, 16, 21), resolution=0.1)
    with pytest.raises(ValueError, match=r"vessel 1 \(126.5, 19.5\) lies on land"):
        make_plan(scenario, [VesselStart(125.0, 17.0), VesselStart(126.5, 19.5)])
    with pytest.raises(ValueError, match=r"vessel 0 .* lies outside the box"):
        make_plan(scenario, [VesselStart(130.0, 17.0)])
    pond = boxed_in_forecast()
    lon, lat = pond.grid.lon[25], pond.grid.lat[25]
    with pytest.raises(ValueError, match="vessel 0 is boxed in"):
        make_plan(pond, [VesselStart(float(lon), float(lat))])
    with pytest.raises(ValueError, match="reads the truth"):
        make_plan(scenario, [VesselStart(125.0, 17.0)], planner="oracle")
    with pytest.raises(ValueError, match="planner must be one of"):
        make_plan(scenario, [VesselStart(125.0, 17.0)], planner="astar")


@pytest.mark.parametrize(
    ("extra", "expected"),
    [
        (["--start", "126.5,19.5"], "vessel 0 (126.5, 19.5) lies on land"),
        (["--start", "131,19.5"], "lies outside the box"),
        (["--start", "125,17", "--planner", "oracle"], "planner 'oracle' reads the truth"),
        (["--start", "125,17", "--speed", "12mph"], "speed must be a number with a unit"),
        (["--start", "125,17", "--replan-every", "24h"], "--observations and --replan-every go together"),
        (["--start", "125,17", "--model", "ppo:x.zip"], "--model must be ALGO:PATH"),
        (["--start", "125,17", "--model", "d3qn:missing.zip"], "--model: file missing.zip does not exist"),
        (["--start", "125"], "LON,LAT"),
        (["--start", "125,17,400"], "heading_deg must lie in [0, 360] degrees"),
        (["--start", "125,17", "--start", "125.1,17"],
         "vessels 0 (125, 17) and 1 (125.1, 17) are 1 cells apart"),
    ],
)
def test_cli_errors_are_one_line_with_status_2(
    forecast_file: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], extra: list[str], expected: str
) -> None:
    argv = plan_args(forecast_file, "--out", str(tmp_path / "p.csv"), *extra)
    status, _, err = run_cli(argv, capsys)
    assert status == cli.USAGE_ERROR
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err
    assert expected in lines[0]
    assert not (tmp_path / "p.csv").exists()


def test_output_formats_by_suffix(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert output_format("a.geojson") == output_format("b.JSON") == "geojson"
    assert output_format("a.gpx") == "gpx" and output_format("a.csv") == "csv"
    with pytest.raises(ValueError, match="suffix must be one of"):
        output_format("plan.kml")
    status, _, err = run_cli(
        ["plan", "--forecast", str(tmp_path / "none.nc"), "--start", "1,1", "--out", str(tmp_path / "p.kml")],
        capsys,
    )
    assert status == 2 and "suffix must be one of .geojson, .json, .gpx, .csv" in err


# -- re-planning ---------------------------------------------------------------------------------------


def test_replan_frame_is_the_next_interval_after_the_samples() -> None:
    rows = np.zeros(3, dtype=[("time_h", float)])
    rows["time_h"] = [0.0, 6.0, 18.0]
    assert replan_frame(rows, 24.0) == 4
    rows["time_h"] = [0.0, 24.0, 30.0]
    assert replan_frame(rows, 24.0) == 8
    assert replan_frame(rows, 12.0) == 6
    with pytest.raises(ValueError, match="multiple of 6 h"):
        replan_frame(rows, 10.0)
    rows["time_h"] = [0.0, 96.0, 114.0]
    with pytest.raises(ValueError, match="leaves no step"):
        replan_frame(rows, 24.0)


def test_replanning_assimilates_the_samples_and_plans_the_rest() -> None:
    twin = generate_scenario("winter", 11)
    forecast = Scenario(
        grid=twin.grid,
        truth=twin.background[:1].repeat(21, axis=0),
        background=twin.background,
        sea=twin.sea,
        barrier=twin.barrier,
        season=twin.season,
    )
    starts = [VesselStart(125.0, 17.0), VesselStart(128.0, 20.0)]
    first = make_plan(forecast, starts, planner="greedy_eta")
    day1 = first.samples[first.samples["frame"] < 4].copy()
    day1["value"] = [twin.truth[r["frame"]][round(r["y"]), round(r["x"])] for r in day1]  # what was measured
    at = first.samples[first.samples["frame"] == 4]
    positions = [VesselStart(float(r["lon"]), float(r["lat"])) for r in at]
    again = replan(forecast, day1, positions, frame=4, planner="greedy_eta")
    assert again.samples.size == 2 * 17
    assert set(again.samples["frame"]) == set(range(4, 21))
    np.testing.assert_array_equal(again.samples["time_h"], 6.0 * again.samples["frame"])
    for v in range(2):
        rows = again.vessel(v)
        assert (rows["lon"][0], rows["lat"][0]) == pytest.approx((positions[v].lon, positions[v].lat))
    # The plan is made over the analysis: the values it expects (``value``) differ from the forecast
    # near the samples, while ``background`` (the waypoints' forecast_sst_c) is the forecast's.
    reference = planning_scenario(forecast)
    forecast_there = np.array([
        bilinear(reference.truth[r["frame"]], reference.grid, np.array([r["x"]]), np.array([r["y"]]))[0]
        for r in again.samples
    ])
    np.testing.assert_allclose(again.samples["background"], forecast_there, rtol=0, atol=1e-12)
    assert np.max(np.abs(again.samples["value"] - forecast_there)) > 0.01
    # The expected posterior std counts the day-1 samples: never above the open-loop plan's there.
    assert np.all(again.posterior_std > 0) and np.all(again.posterior_std < 0.22)
    with pytest.raises(ValueError, match="before the re-plan frame"):
        replan(forecast, first.samples, positions, frame=4)


def test_observations_csv_with_iso_times(forecast_file: Path, tmp_path: Path) -> None:
    scenario, start = load_forecast(forecast_file, box=(124, 129, 16, 21), resolution=0.1)
    path = tmp_path / "obs.csv"
    path.write_text(
        "time,lon,lat,value\n2021-01-01T12:00:00Z,125.0,17.0,22.4\n"
        "2021-01-01T19:30,125.0,17.5,22.3\n12,125.1,18.0,22.1\n",
        encoding="utf-8",
    )
    rows = read_observations(path, scenario, start)
    np.testing.assert_array_equal(rows["frame"], [0, 1, 2])  # 7.5 h snaps to the 6 h frame
    np.testing.assert_array_equal(rows["time_h"], [0.0, 6.0, 12.0])
    np.testing.assert_allclose(rows["value"], [22.4, 22.3, 22.1])
    path.write_text("time,lon,value\n0,125,22\n", encoding="utf-8")
    with pytest.raises(ValueError, match=r"missing column\(s\) \['lat'\]"):
        read_observations(path, scenario, start)
    path.write_text("time,lon,lat,value\n2021-02-01T00:00,125,17,22\n", encoding="utf-8")
    with pytest.raises(ValueError, match=r"obs.csv' line 2: time .* outside the window"):
        read_observations(path, scenario, start)
    with pytest.raises(ValueError, match="lies on or next to land"):
        observation_samples(scenario, [0.0], [126.5], [19.5], [22.0])
    # in a file, the error names the line (the header is line 1)
    path.write_text("time,lon,lat,value\n0,125,17,22\n6,126.5,19.5,22\n", encoding="utf-8")
    on_land = r"^observations file .*obs.csv' line 3 at \(126.5, 19.5\) lies on or next to land"
    with pytest.raises(ValueError, match=on_land):
        read_observations(path, scenario, start)


def test_cli_replan_from_an_observations_file(
    forecast_file: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    obs = tmp_path / "day1.csv"
    obs.write_text(
        "time,lon,lat,value\n"
        + "".join(f"{6 * k},125.0,{17.0 + 0.5 * k},{22.5 - 0.1 * k}\n" for k in range(4)),
        encoding="utf-8",
    )
    out, png = tmp_path / "day2.geojson", tmp_path / "day2.png"
    argv = plan_args(
        forecast_file,
        "--start",
        "125.0,19.0,0",
        "--observations",
        str(obs),
        "--replan-every",
        "24h",
        "--out",
        str(out),
        "--plot",
        str(png),
    )
    status, stdout, err = run_cli(argv, capsys)
    assert status == 0, err
    assert "1 vessel(s) x 17 samples" in stdout and "2021-01-02T12:00" in stdout
    collection = geojson.loads(out.read_text(encoding="utf-8"))
    assert collection.is_valid
    points = [f for f in collection["features"] if f["geometry"]["type"] == "Point"]
    assert [p["properties"]["frame"] for p in points] == list(range(4, 21))
    assert points[0]["properties"]["time"] == "2021-01-02T12:00:00Z"
    assert png.stat().st_size > 10_000


# -- real files ----------------------------------------------------------------------------------------


def test_the_nemo_sample_file_planned_end_to_end(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Real NEMO output (eORCA1, monthly means of 2015, 360-day calendar) east of Luzon, planned as a
    forecast on a half-degree grid. Needs the optional ``iris-sample-data`` package."""
    sample = pytest.importorskip("iris_sample_data")
    files = sorted((Path(sample.__file__).parent / "sample_data" / "NEMO").glob("*grid-T.nc"))
    parts = [xr.open_dataset(f) for f in files]
    try:
        ds = xr.concat(parts, dim="time_counter", data_vars="minimal", coords="different", compat="equals")
        path = tmp_path / "nemo_forecast.nc"
        ds[["tos"]].to_netcdf(path)
    finally:
        for part in parts:
            part.close()
    out = tmp_path / "nemo.csv"
    argv = [
        "plan",
        "--forecast",
        str(path),
        "--box",
        "122",
        "140",
        "8",
        "24",
        "--resolution",
        "0.5",
        "--window-start",
        "2015-02-01",
        "--start",
        "130.5,15.5",
        "--start",
        "135.25,20.25",
        "--speed",
        "20kn",
        "--planner",
        "greedy_variance",
        "--out",
        str(out),
    ]
    status, _, err = run_cli(argv, capsys)
    assert status == 0, err
    with out.open(newline="", encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 42 and rows[0]["time"] == "2015-02-01T00:00:00Z"
    scenario, _ = load_forecast(path, box=(122, 140, 8, 24), resolution=0.5, window_start="2015-02-01")
    lon = np.array([float(r["lon"]) for r in rows])
    lat = np.array([float(r["lat"]) for r in rows])
    x, y = scenario.grid.lonlat_to_xy(lon, lat)
    assert scenario.grid.contains_xy(x, y).all()
    assert scenario.sea[np.rint(y).astype(int), np.rint(x).astype(int)].all()
    sst = np.array([float(r["forecast_sst_c"]) for r in rows])
    assert 20.0 < sst.min() and sst.max() < 31.0


def test_geojson_text_is_rfc7946(forecast_file: Path) -> None:
    scenario, start = load_forecast(forecast_file, box=(124, 129, 16, 21), resolution=0.1)
    plan = make_plan(scenario, [VesselStart(125.0, 17.0)], planner="lawnmower", start_time=start)
    doc = json.loads(plan_text(plan, "geojson"))
    assert doc["type"] == "FeatureCollection" and "crs" not in doc  # RFC 7946: WGS 84 only, no crs member
    first = doc["features"][0]
    assert first["geometry"]["type"] == "LineString" and len(first["geometry"]["coordinates"]) == 21
    point = doc["features"][1]
    assert set(point["properties"]) >= {"time", "sample", "vessel", "posterior_std_k"}


def test_a_forecast_file_with_a_member_dimension_is_not_a_forecast(tmp_path: Path) -> None:
    # The plan reads one forecast; an ensemble file given as --forecast is refused, naming the dims.
    lon, lat = np.arange(124.05, 129.0, 0.1), np.arange(16.05, 21.0, 0.1)
    times = daily(8)
    lon2, lat2 = np.meshgrid(lon, lat)
    values = np.stack([field3(times, lon2, lat2, offset) for offset in (0.0, 0.2)])
    ds = xr.Dataset(
        {"sst": (("member", "time", "lat", "lon"), values, {"units": "degC"})},
        coords={"time": times, "lat": lat, "lon": lon, "member": [0, 1]},
    )
    path = write(ds, tmp_path / "ensemble.nc")
    with pytest.raises(ValueError, match="dimensions"):
        load_forecast(path)


def ensemble_file(path: Path, offsets: tuple[float, ...] = (-0.2, 0.0, 0.2)) -> Path:
    """An OISST-shaped ensemble: sst(member, time, lat, lon), each member the analytic field plus a
    constant offset (so the members' spread is the offsets' everywhere)."""
    lon, lat = np.arange(120.125, 132.0, 0.25), np.arange(12.125, 24.0, 0.25)
    times = daily(8) + np.timedelta64(12, "h")
    lon2, lat2 = np.meshgrid(lon, lat)
    values = np.stack([field3(times, lon2, lat2, 0.3 + offset) for offset in offsets])
    ds = xr.Dataset(
        {"sst": (("member", "time", "lat", "lon"), values, {"units": "degC"})},
        coords={"member": np.arange(len(offsets)), "time": times, "lat": lat, "lon": lon},
    )
    return write(ds, path)


def test_ensemble_members_are_read_onto_the_forecast_frames(forecast_file: Path, tmp_path: Path) -> None:
    scenario, start = load_forecast(forecast_file, box=(124, 129, 16, 21), resolution=0.1)
    members = load_members(ensemble_file(tmp_path / "ens.nc"), scenario, start)
    assert members.shape == (3, 11, 50, 50)
    sea = scenario.sea
    for k, offset in enumerate((-0.2, 0.0, 0.2)):
        # Linear field, linear regridding: each member is the forecast plus its offset, exactly.
        np.testing.assert_allclose(members[k][:, sea], scenario.background[:, sea] + offset, atol=1e-9)
    with pytest.raises(ValueError, match="no member dimension"):
        load_members(forecast_file, scenario, start)


def test_cli_plan_with_an_ensemble_b(
    forecast_file: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    ens = ensemble_file(tmp_path / "ens.nc")
    base = plan_args(forecast_file, "--start", "125.0,17.0", "--planner", "lawnmower")
    stds = []
    for extra, name in (([], "static.csv"), (["--ensemble", str(ens)], "ensemble.csv")):
        status, _, err = run_cli([*base, *extra, "--out", str(tmp_path / name)], capsys)
        assert status == 0, err
        with (tmp_path / name).open(newline="", encoding="utf-8") as f:
            rows = list(csv.DictReader(f))
        stds.append(np.array([float(r["posterior_std_k"]) for r in rows]))
    static, ensemble = stds
    # The members spread by 0.2 K (std of -0.2, 0, 0.2), less than the static prior's 0.22 K.
    assert np.all(ensemble < 0.2) and np.all(ensemble > 0)
    assert np.all(ensemble < static)


@pytest.mark.slow  # imports torch and builds a D3QN: about 30 s on a loaded 2-core machine
def test_a_saved_model_plans_and_a_wrong_vessel_count_is_refused(
    forecast_file: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from sb3_ocean import D3QN
    from sb3_ocean.envs import USVSamplingEnv

    model = D3QN(
        "MlpPolicy", USVSamplingEnv(scenario_pool_size=1), buffer_size=100, learning_starts=10, seed=0
    )
    path = tmp_path / "d3qn.zip"
    model.save(path)
    out = tmp_path / "model.csv"
    status, stdout, err = run_cli(
        plan_args(forecast_file, "--start", "125,17", "--model", f"d3qn:{path}", "--out", str(out)), capsys
    )
    assert status == 0, err
    assert "(D3QN)" in stdout
    with out.open(newline="", encoding="utf-8") as f:
        assert len(list(csv.DictReader(f))) == 21
    status, _, err = run_cli(
        plan_args(
            forecast_file,
            "--start",
            "125,17",
            "--start",
            "128,17",
            "--model",
            f"d3qn:{path}",
            "--out",
            str(out),
        ),
        capsys,
    )
    assert status == 2 and "model observes shape (48,) but this plan's env gives (50,)" in err


def test_the_variance_planner_plans_under_the_users_ensemble(forecast_file: Path) -> None:
    # Members that spread only east (or only west) of 126.5 E: planning under them, the greedy planner
    # must go where they disagree, so the same start gives plans on opposite sides.
    from sb3_ocean.planning import ensemble_assimilation

    scenario, start = load_forecast(forecast_file, box=(124, 129, 16, 21), resolution=0.1)
    x = np.arange(scenario.grid.shape[1], dtype=float)
    lon, _ = scenario.grid.xy_to_lonlat(x, np.zeros_like(x))
    east = (np.asarray(lon) > 126.5)[None, None, None, :]
    offsets = np.array([-0.4, -0.2, 0.0, 0.2, 0.4])[:, None, None, None]
    mean_lon = {}
    for side, mask in (("east", east), ("west", ~east)):
        members = scenario.background[None] + offsets * mask
        plan = make_plan(
            scenario,
            [VesselStart(126.5, 17.0)],
            planner="greedy_variance",
            start_time=start,
            ensemble=members,
            assimilation=ensemble_assimilation(scenario),
        )
        lons, _ = scenario.grid.xy_to_lonlat(plan.samples["x"], plan.samples["y"])
        mean_lon[side] = float(np.mean(lons[1:]))
    assert mean_lon["east"] > 126.5 > mean_lon["west"], mean_lon


def test_prior_std_is_the_root_mean_square_of_b() -> None:
    """A static B's prior std is sigma_b exactly; the default hybrid B's adds the members' spread."""
    from sb3_ocean.assimilation import AssimilationConfig, analysis
    from sb3_ocean.assimilation.ensemble import scenario_ensemble
    from sb3_ocean.ocean.preprocessing import interpolate_frames
    from sb3_ocean.planning import default_assimilation

    scenario = generate_scenario("winter", 7)
    starts = [VesselStart(125.0, 17.0)]
    plan = make_plan(scenario, starts, planner="lawnmower", assimilation=AssimilationConfig(sigma_b=0.3))
    assert plan.prior_std == pytest.approx(0.3, rel=1e-12)
    hybrid = make_plan(scenario, starts, planner="lawnmower")
    config = default_assimilation(scenario)
    assert config.covariance == "hybrid"
    planned = planning_scenario(scenario, 0)  # what the plan draws its members from (seed 0)
    xb = interpolate_frames(planned.background, planned.background_times_h, planned.truth_times_h)
    full = analysis(xb, planned.grid, planned.truth_times_h, hybrid.samples, config, sea=planned.sea,
                    compute_variance=False, ensemble=scenario_ensemble(planned, config))
    state_size = scenario.truth.shape[0] * np.count_nonzero(scenario.sea)
    assert hybrid.prior_std == pytest.approx(math.sqrt(full.prior_trace / state_size), rel=1e-12)
    assert hybrid.prior_std > config.sigma_b  # the static part alone would understate it


# -- progress ------------------------------------------------------------------------------------------


def test_progress_on_stderr_past_the_delay_and_the_same_plan(
    forecast_file: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    from sb3_ocean.evaluation import scenarios as scenario_module

    def plan(name: str, *extra: str) -> tuple[str, str, str]:
        out = tmp_path / name
        argv = plan_args(forecast_file, "--start", "125.0,17.0", "--planner", "greedy_eta", "--out", str(out))
        status, stdout, err = run_cli([*argv, *extra], capsys)
        assert status == 0, err
        return out.read_text(encoding="utf-8"), stdout.replace(str(out), "OUT"), err

    monkeypatch.setattr(scenario_module, "PROGRESS_DELAY_S", 1e9)
    quiet, quiet_stdout, err = plan("quiet.csv")
    assert err == ""  # shorter than the delay: nothing
    monkeypatch.setattr(scenario_module, "PROGRESS_DELAY_S", 0.0)
    shown, shown_stdout, err = plan("shown.csv")
    assert "plan: reading" in err and "/1" in err, err  # the forecast file
    assert "plan:" in err and "/21" in err and "step" in err, err  # tqdm may skip drawing 21/21
    assert shown == quiet and shown_stdout == quiet_stdout  # the same plan and summary line
    off, _, err = plan("off.csv", "--no-progress")
    assert err == "" and off == quiet

    # The library: make_plan and replan take progress=, and plan the same with it.
    scenario, _ = load_forecast(forecast_file, box=(124, 129, 16, 21), resolution=0.1)
    starts = [VesselStart(125.0, 17.0)]
    day1 = observation_samples(scenario, [0.0, 6.0], [125.0, 125.0], [17.0, 17.5], [22.5, 22.4])
    expected = replan(scenario, day1, [VesselStart(125.0, 18.0)], frame=4, planner="greedy_eta")
    assert capsys.readouterr().err == ""  # off by default
    again = replan(scenario, day1, [VesselStart(125.0, 18.0)], frame=4, planner="greedy_eta", progress=True)
    err = capsys.readouterr().err
    assert "plan" in err and "/22" in err, err  # the analysis, 20 survey steps, the posterior std
    np.testing.assert_array_equal(again.samples, expected.samples)
    np.testing.assert_array_equal(again.posterior_std, expected.posterior_std)
    with pytest.raises(ValueError, match="progress must be True or False"):
        make_plan(scenario, starts, planner="greedy_eta", progress="yes")
