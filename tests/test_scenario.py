"""Bad input to the shared Grid and Scenario, and what they guarantee about good input."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from sb3_ocean.ocean.grid import Grid
from sb3_ocean.ocean.scenario import SEASONS, Scenario, check_season

NY, NX = 4, 5


def _grid() -> Grid:
    return Grid.from_box(124.0, 124.5, 16.0, 16.4, 0.1)  # 4 x 5 cells


def _fields(**changes: Any) -> dict[str, Any]:
    """Valid Scenario arguments (3 truth frames at 0, 6, 12 h; 2 background frames at 0, 12 h)."""
    fields: dict[str, Any] = {
        "grid": _grid(),
        "truth": np.full((3, NY, NX), 26.0),
        "background": np.full((2, NY, NX), 26.2),
        "sea": np.ones((NY, NX), dtype=bool),
        "barrier": np.zeros((NY, NX), dtype=bool),
        "truth_times_h": np.array([0.0, 6.0, 12.0]),
        "background_times_h": np.array([0.0, 12.0]),
        "season": "winter",
    }
    fields.update(changes)
    return fields


# --- Grid -----------------------------------------------------------------------------------------


def test_grid_from_box_is_the_papers_grid() -> None:
    grid = Grid.from_box(124.0, 129.0, 16.0, 21.0, 0.1)
    assert grid.shape == (50, 50)
    np.testing.assert_allclose(grid.lon[[0, -1]], [124.05, 128.95])
    assert grid.dy_km == pytest.approx(11.119, abs=1e-3)
    assert grid.dx_km == pytest.approx(11.119 * np.cos(np.deg2rad(18.5)), abs=1e-3)
    x, y = grid.lonlat_to_xy(*grid.xy_to_lonlat(3.25, 7.5))
    assert (float(x), float(y)) == pytest.approx((3.25, 7.5))


@pytest.mark.parametrize(
    ("lon", "lat", "match"),
    [
        (np.zeros((2, 2)), np.arange(3.0), "Grid.lon must be 1-D"),
        (np.array([1.0]), np.arange(3.0), "at least 2"),
        (np.array([0.0, np.nan, 2.0]), np.arange(3.0), "NaN"),
        (np.array([2.0, 1.0, 0.0]), np.arange(3.0), "strictly increasing"),
        (np.array([0.0, 1.0, 1.0]), np.arange(3.0), "strictly increasing"),
        (np.array([0.0, 0.1, 0.3]), np.arange(3.0), "evenly spaced"),
        (np.arange(3.0), np.array([0.0, 0.1, 0.25]), "Grid.lat must be evenly spaced"),
        (np.arange(3.0), np.array([88.0, 90.0, 92.0]), r"\[-90, 90\]"),
    ],
)
def test_grid_rejects_bad_coordinates(lon: np.ndarray, lat: np.ndarray, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        Grid(lon=lon, lat=lat)


@pytest.mark.parametrize(
    ("args", "match"),
    [
        ((124.0, 129.0, 16.0, 21.0, 0.0), "resolution"),
        ((124.0, 129.0, 16.0, 21.0, -0.1), "resolution"),
        ((124.0, 129.0, 16.0, 21.0, float("nan")), "resolution must be finite"),
        ((float("nan"), 129.0, 16.0, 21.0, 0.1), "lon_min must be finite"),
        ((124.0, 129.0, 16.0, float("inf"), 0.1), "lat_max must be finite"),
        ((129.0, 124.0, 16.0, 21.0, 0.1), "lon_min < lon_max"),
        ((124.0, 129.0, 21.0, 21.0, 0.1), "lat_min < lat_max"),
        ((124.0, 124.1, 16.0, 21.0, 0.1), "at least 2"),
    ],
)
def test_grid_from_box_rejects_bad_boxes(args: tuple[float, ...], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        Grid.from_box(*args)


def test_grid_is_read_only() -> None:
    grid = _grid()
    with pytest.raises(ValueError, match="read-only"):
        grid.lon[0] = 0.0


# --- Scenario -------------------------------------------------------------------------------------


def test_valid_scenario_masks_land_and_freezes_arrays() -> None:
    sea = np.ones((NY, NX), dtype=bool)
    sea[0, 0] = False
    truth = np.full((3, NY, NX), 26.0)
    truth[:, 0, 0] = np.nan  # NaN on land is allowed
    background = np.full((2, NY, NX), 26.2)
    background[:, 0, 0] = 999.0  # whatever is on land is replaced by NaN
    scenario = Scenario(**_fields(truth=truth, background=background, sea=sea))
    assert np.all(np.isnan(scenario.background[:, 0, 0]))
    assert scenario.barrier[0, 0]  # land is always a barrier
    assert scenario.n_frames == 3 and scenario.shape == (NY, NX)
    for name in ("truth", "background", "sea", "barrier", "truth_times_h", "background_times_h"):
        assert not getattr(scenario, name).flags.writeable, name


@pytest.mark.parametrize(
    ("changes", "match"),
    [
        ({"truth": np.full((3, NY, NX + 1), 26.0)}, "Scenario.truth must have shape"),
        ({"truth": np.full((NY, NX), 26.0)}, "Scenario.truth must have shape"),
        ({"background": np.full((2, NY + 1, NX), 26.0)}, "Scenario.background must have shape"),
        ({"truth": np.full((1, NY, NX), 26.0), "truth_times_h": np.array([0.0])}, "at least 2 frames"),
        ({"sea": np.ones((NY, NX + 1), dtype=bool)}, "Scenario.sea must have the grid's shape"),
        ({"barrier": np.zeros((NX, NY), dtype=bool)}, "Scenario.barrier must have the grid's shape"),
        ({"sea": np.zeros((NY, NX), dtype=bool)}, "all-land"),
        ({"barrier": np.ones((NY, NX), dtype=bool)}, "every cell"),
        ({"truth": np.full((3, NY, NX), 299.15)}, "Kelvin"),
        ({"background": np.full((2, NY, NX), -80.0)}, "Scenario.background must be in degC"),
        ({"season": "monsoon"}, "season must be one of"),
        ({"season": "Winter"}, "season must be one of"),
        ({"truth_times_h": np.array([0.0, 12.0, 6.0])}, "truth_times_h must be finite and strictly"),
        ({"truth_times_h": np.array([0.0, 6.0, np.nan])}, "truth_times_h must be finite"),
        ({"truth_times_h": np.array([0.0, 12.0])}, r"truth_times_h must have shape \(3,\)"),
        ({"background_times_h": np.array([12.0, 0.0])}, "background_times_h must be finite and strictly"),
        ({"background_times_h": np.array([0.0, 18.0])}, "span the same window"),
        ({"background_times_h": np.array([6.0, 12.0])}, "span the same window"),
    ],
)
def test_scenario_rejects_bad_input(changes: dict[str, Any], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        Scenario(**_fields(**changes))


@pytest.mark.parametrize("name", ["truth", "background"])
@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_scenario_rejects_missing_values_over_sea(name: str, bad: float) -> None:
    fields = _fields()
    values = fields[name].copy()
    values[-1, 2, 3] = bad
    with pytest.raises(ValueError, match=f"Scenario.{name} has NaN or infinite values over sea"):
        Scenario(**_fields(**{name: values}))


def test_check_season() -> None:
    for season in SEASONS:
        assert check_season(season) == season
    with pytest.raises(ValueError, match="winter"):
        check_season("")
