"""The vehicles' cameras in a real `fly --sitl`: the stub's detections arrive over MAVLink
from each vehicle's camera component and become one detection per hotspot."""

from __future__ import annotations

import asyncio
import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from bee_gcs.flight import FlyOptions, fly
from bee_gcs.geo import cell_to_wgs84
from bee_gcs.mission import Mission
from bee_gcs.replay import ReplayOptions, replay
from bee_gcs.truth import draw_truth, truth_rng
from tests.flight.helpers import mission_for_tests, read_metrics, small_mission

pytestmark = pytest.mark.slow


def write_truth(mission: Mission, path: Path, cells: list[tuple[float, float]]) -> None:
    lat, lon = cell_to_wgs84(mission, np.asarray(cells, dtype=np.float64))
    path.write_text(json.dumps({
        "type": "FeatureCollection",
        "features": [
            {"type": "Feature", "properties": {"weight": 1.0},
             "geometry": {"type": "Point", "coordinates": [float(b), float(a)]}}
            for a, b in zip(lat, lon, strict=True)
        ],
    }))  # fmt: skip


async def test_stub_camera_detections_arrive_and_count_once_per_hotspot(tmp_path: Path) -> None:
    mission = small_mission()
    spots = [(float(h.x), float(h.y)) for h in mission.hotspots]  # the truth: as listed
    truth = tmp_path / "truth.geojson"
    write_truth(mission, truth, spots)
    out = tmp_path / "out"
    options = FlyOptions(
        sitl=True,
        speedup=8.0,
        out_dir=out,
        quiet=True,
        sitl_args=("--truth", str(truth), "--detect-radius-m", "45"),
    )
    outcome = await asyncio.wait_for(fly(mission, options), timeout=240.0)
    assert outcome.status == "completed", outcome
    (run,) = read_metrics(out)["runs"]
    camera = run["camera"]
    assert camera["vehicles"] == [1, 2, 3]  # every camera's HEARTBEAT heard, none a vehicle
    assert [v["sysid"] for v in run["vehicles"]] == [1, 2, 3]
    # Every hotspot detected exactly once, however many passes and copies.
    assert camera["hotspots"] == len(spots) == 4, camera
    assert camera["copies"] == 2 * (camera["reports"] - camera["copies"]) > 0  # 3 copies each
    assert camera["reports"] - camera["copies"] == 4 + camera["seen_again"]
    assert camera["dropped"] == camera["invalid"] == 0
    # Each became one more hotspot to place a sensor at, where the camera put it.
    assert run["n_hotspots"] == run["covered"] == 8


async def test_the_paper_mission_with_sigma_30_m_by_the_stubs_cameras(tmp_path: Path) -> None:
    """Issue 10's flight: `fly --sitl --truth`, the finds from the vehicles' cameras over
    MAVLink; every true hotspot placed, and `replay --truth` of the log agrees."""
    base = mission_for_tests(vehicles=5)
    mission = replace(
        base,
        hotspots=tuple(replace(h, sigma_m=30.0) for h in base.hotspots),
        algorithm=replace(base.algorithm, name="abc-search"),
        limits=replace(base.limits, max_flight_time_s=1500.0),
    )
    truth = draw_truth(mission, truth_rng(3))
    assert truth.count == 20
    out = tmp_path / "out"
    options = FlyOptions(sitl=True, speedup=8.0, out_dir=out, quiet=True, truth=truth)
    outcome = await asyncio.wait_for(fly(mission, options), timeout=300.0)
    assert outcome.status == "completed", outcome
    (run,) = read_metrics(out)["runs"]
    assert run["stop_reason"] in ("all_found", "confident") and run["true_abandoned"] == 0
    assert run["n_true"] == run["found"] == run["placed"] == 20
    # Found by the cameras (every vehicle's HEARTBEAT heard), not by the ground's model.
    assert run["camera"]["vehicles"] == [1, 2, 3, 4, 5]
    assert run["camera"]["hotspots"] == 20 and run["camera"]["copies"] > 0
    summary = await replay(
        out / "flight.tlog",
        mission,
        ReplayOptions(json_path=tmp_path / "replay.json", truth=out / "truth.geojson"),
    )
    assert summary.truth == (20, 20, 20)
    (again,) = json.loads((tmp_path / "replay.json").read_text())["runs"]
    assert (again["found"], again["placed"], again["n_true"]) == (20, 20, 20)
