"""Before arming, every vehicle is given the mission's geofence and its own rally point,
read back from it; a vehicle that does not hold them as sent is not armed.

`fly` against the stub as a subprocess; the fences are then read back by a second,
plain pymavlink ground station over the stub's TCP ports, as a field team would check.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from shapely.geometry import Point, Polygon

from bee_gcs.geo import cell_to_wgs84, wgs84_to_cell
from bee_gcs.mission import Mission
from bee_gcs.mission_file import load_mission
from sitl_stub.process import Stub
from tests.flight.helpers import read_metrics, small_mission
from tests.flight.test_fly import fly_with_stub
from tests.stub.conftest import open_tcp_gcs
from tests.stub.test_mission_protocol import FENCE, INCL, RALLY, download

pytestmark = pytest.mark.slow

AREA = [(2, 1), (38, 1), (38, 38), (2, 38)]  # cells; the start (20, 2) inside
NO_FLY = [(14, 14), (18, 14), (18, 18), (14, 18)]


def area_mission(tmp_path: Path, *, vehicles: int = 3) -> Mission:
    """The small mission with a search area and a no-fly zone, from a mission file."""
    base = small_mission(vehicles=vehicles)

    def ring(cells: list[tuple[int, int]]) -> str:
        lat, lon = cell_to_wgs84(base, np.asarray(cells, dtype=np.float64))
        return "[" + ", ".join(f"[{a:.9f}, {b:.9f}]" for a, b in zip(lat, lon, strict=True)) + "]"

    text = (Path(__file__).parents[2] / "missions" / "small-sitl.yaml").read_text()
    text = text.replace("start: [20, 0]", "start: [20, 2]")
    path = tmp_path / "area.yaml"
    path.write_text(
        text + f"search_area:\n  polygon: {ring(AREA)}\n  no_fly:\n    - {ring(NO_FLY)}\n"
        "safety: {geofence_margin_m: 15}\n"
    )
    m = load_mission(path)
    return replace(
        m, vehicles=replace(m.vehicles, count=vehicles), hotspots=base.hotspots,
        timeouts=base.timeouts,
    )  # fmt: skip


def metres(mission: Mission, items: list[Any]) -> list[tuple[float, float]]:
    lat = np.asarray([i.x * 1e-7 for i in items])
    lon = np.asarray([i.y * 1e-7 for i in items])
    xy = wgs84_to_cell(mission, lat, lon) * mission.grid.cell_m
    return [(float(x), float(y)) for x, y in xy]


async def read_back(stub: Stub) -> dict[int, dict[int, list[Any]]]:
    """Every vehicle's fence and rally plans, downloaded by a ground station of our own."""
    endpoints = [endpoint for _, endpoint in stub.vehicles]
    plans: dict[int, dict[int, list[Any]]] = {}
    async with open_tcp_gcs(endpoints, sysid=250) as gcs:
        for sysid in stub.sysids:
            await gcs.wait_msg(sysid, "HEARTBEAT")
            plans[sysid] = {t: await download(gcs, sysid, t) for t in (FENCE, RALLY)}
    return plans


@pytest.mark.parametrize("autopilot", ["ardupilot", "px4"])
async def test_every_vehicle_holds_the_area_widened_and_the_no_fly_zone_excluded(
    autopilot: str, tmp_path: Path
) -> None:
    mission = area_mission(tmp_path)
    plans: dict[int, dict[int, list[Any]]] = {}

    async def check(stub: Stub) -> None:
        plans.update(await read_back(stub))

    # Vehicle 2 loses the first copy of every item: the upload asks again and gets there.
    extra = ("--mission-drop", "2")
    if autopilot == "px4":
        extra += ("--param", "COM_OF_LOSS_T=3")
    outcome, _ = await fly_with_stub(
        mission, tmp_path, autopilot=autopilot, tcp=True, extra_args=extra, after=check
    )
    assert outcome.covered == outcome.n_hotspots
    cell_m = mission.grid.cell_m
    area = Polygon([(x * cell_m, y * cell_m) for x, y in AREA])
    no_fly = Polygon([(x * cell_m, y * cell_m) for x, y in NO_FLY])
    spots = []
    for sysid, plan in plans.items():
        fence = plan[FENCE]
        inclusion = [i for i in fence if i.command == INCL]
        exclusion = [i for i in fence if i.command != INCL]
        assert [i.param1 for i in fence] == [4.0] * 8, sysid  # two polygons of four vertices
        widened = Polygon(metres(mission, inclusion))
        assert widened.contains(area)
        for corner in widened.exterior.coords:  # a square widened by 15 m: 15 m away, mitred
            assert area.exterior.distance(Point(corner)) == pytest.approx(15 * 2**0.5, abs=0.05)
        got = Polygon(metres(mission, exclusion))
        assert got.hausdorff_distance(no_fly) < 0.05  # the zone as given (to 1e-7 degrees)
        (rally,) = plan[RALLY]
        spots.append((metres(mission, [rally])[0], rally.z))
    # Each its own landing spot, the separation apart, each its own return band.
    xy = np.asarray([s for s, _ in spots])
    d = np.linalg.norm(xy[:, None] - xy[None, :], axis=2) + np.eye(len(xy)) * 1e9
    assert d.min() >= mission.safety.min_separation_m - 0.01
    assert [z for _, z in spots] == [30.0, 35.0, 40.0]


async def test_a_vehicle_that_stores_its_fence_wrong_is_not_armed_and_the_others_fly(
    tmp_path: Path,
) -> None:
    mission = area_mission(tmp_path)
    outcome, truth = await fly_with_stub(
        mission, tmp_path, tcp=True, extra_args=("--mission-corrupt", "2")
    )
    assert outcome.covered == outcome.n_hotspots
    refused = next(v for v in outcome.vehicles if v.sysid == 2)
    (line,) = refused.failsafes
    assert "not armed: vehicle 2: FENCE: read back differs: item 1 is" in line
    by_sysid = {t["sysid"]: t for t in truth}
    assert by_sysid[2]["landed"] and by_sysid[2]["alt_m"] < 0.1 and not by_sysid[2]["armed"]
    assert all(v.flight_time_s > 0 for v in outcome.vehicles if v.sysid != 2)
    (run,) = read_metrics(tmp_path)["runs"]
    assert [v["role"] for v in run["vehicles"]][1] == "refused"
