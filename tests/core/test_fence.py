"""What each vehicle keeps to without us: the geofence, landing spots, return bands."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from bee_gcs.fence import geofence, landing_spots, return_bands
from bee_gcs.geo import wgs84_to_cell
from bee_gcs.mission_file import load_mission

ROOT = Path(__file__).resolve().parents[2]
SMALL = load_mission(ROOT / "missions" / "small-sitl.yaml")  # 40 x 40 cells of 10 m


def test_without_a_search_area_the_fence_is_the_grid_widened_by_the_margin() -> None:
    fence = geofence(SMALL)
    lat, lon = np.asarray(fence.inclusion).T
    cells = wgs84_to_cell(SMALL, lat, lon)
    m = SMALL.safety.geofence_margin_m / SMALL.grid.cell_m
    assert cells == pytest.approx(
        np.array([[-m, -m], [39 + m, -m], [39 + m, 39 + m], [-m, 39 + m]])
    )
    assert fence.exclusions == ()


def test_with_a_search_area_the_fence_is_its_exterior_widened_and_its_holes_excluded() -> None:
    mission = load_mission(ROOT / "missions" / "search-uncertain.yaml")
    area = mission.search_area
    assert area is not None and len(area.fence) == len(area.exterior)
    fence = geofence(mission)
    assert len(fence.inclusion) == len(area.fence) and len(fence.exclusions) == len(area.holes)
    lat, lon = np.asarray(fence.exclusions[0]).T
    assert wgs84_to_cell(mission, lat, lon) == pytest.approx(np.asarray(area.holes[0]), abs=1e-6)


def test_crowded_launch_points_get_landing_spots_the_separation_apart() -> None:
    launch = np.array([[20.0, 5.0], [20.1, 5.0], [20.2, 5.0], [25.0, 5.0], [np.nan, np.nan]])
    spots = landing_spots(SMALL, launch)
    assert spots[0] == pytest.approx(launch[0]) and spots[3] == pytest.approx(launch[3])
    assert np.isnan(spots[4]).all()
    xy = spots[:4] * SMALL.grid.cell_m
    d = np.linalg.norm(xy[:, None] - xy[None, :], axis=2)
    np.fill_diagonal(d, np.inf)
    assert d.min() >= SMALL.safety.min_separation_m - 1e-6
    assert landing_spots(SMALL, launch)[:4] == pytest.approx(spots[:4])  # the same each time


def test_return_bands_go_up_from_the_survey_altitude_and_cycle_under_the_ceiling() -> None:
    assert return_bands(SMALL, 3) == (30.0, 35.0, 40.0)
    low = replace(SMALL, safety=replace(SMALL.safety, ceiling_m=45.0))
    assert return_bands(low, 5) == (30.0, 35.0, 40.0, 30.0, 35.0)
