"""The return: each vehicle home in its own altitude band onto its own landing spot, the
separation kept all the way down and measured (return_min_separation_m)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from bee_gcs.geo import wgs84_to_cell
from sitl_stub.process import Stub
from tests.flight.helpers import read_metrics, small_mission
from tests.flight.test_fly import assert_all_down, fly_with_stub
from tests.flight.test_geofence import read_back
from tests.stub.test_mission_protocol import RALLY

pytestmark = pytest.mark.slow


@pytest.mark.parametrize("autopilot", ["ardupilot", "px4"])
async def test_vehicles_come_home_apart_in_their_bands_onto_their_own_spots(
    autopilot: str, tmp_path: Path
) -> None:
    mission = small_mission(vehicles=4)
    sep_m = mission.safety.min_separation_m
    rally: dict[int, Any] = {}

    async def check(stub: Stub) -> None:
        rally.update({sysid: plan[RALLY][0] for sysid, plan in (await read_back(stub)).items()})

    # Launch points the separation apart (the stub's 5 m); crowded ones get spots of
    # their own (tests/core/test_fence.py), but the survey holds them (issue 18's guard).
    extra: tuple[str, ...] = ("--param", "COM_OF_LOSS_T=3") if autopilot == "px4" else ()
    outcome, truth = await fly_with_stub(
        mission, tmp_path, autopilot=autopilot, tcp=True, extra_args=extra, after=check
    )
    assert outcome.covered == outcome.n_hotspots
    assert_all_down(truth)
    (run,) = read_metrics(tmp_path)["runs"]
    # Bands by vehicle order, one separation apart from the survey altitude up.
    assert run["return_bands_m"] == [30.0, 35.0, 40.0, 45.0]
    assert [rally[s].z for s in sorted(rally)] == run["return_bands_m"]
    # Measured on every tick from the survey's end until the last is down: the survey
    # planner keeps its pairs 0.9 of the separation apart, the return no closer.
    assert run["return_min_separation_m"] >= 0.9 * sep_m
    # Each on its own spot (its rally point), the separation apart.
    cell_m = mission.grid.cell_m
    landed = np.asarray(
        [wgs84_to_cell(mission, t["lat_deg"], t["lon_deg"]) * cell_m for t in truth]
    )
    spots = np.asarray(
        [wgs84_to_cell(mission, r.x * 1e-7, r.y * 1e-7) * cell_m for _, r in sorted(rally.items())]
    )
    assert np.linalg.norm(landed - spots, axis=1).max() < 1.5
    d = np.linalg.norm(landed[:, None] - landed[None, :], axis=2)
    np.fill_diagonal(d, math.inf)
    assert d.min() >= sep_m - 0.5
