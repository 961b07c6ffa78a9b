"""The vehicles' cameras in a real `fly --sitl`: the stub's detections arrive over MAVLink
from each vehicle's camera component and become one detection per hotspot."""

from __future__ import annotations

import asyncio
import json
from pathlib import Path

import numpy as np
import pytest

from bee_gcs.flight import FlyOptions, fly
from bee_gcs.geo import cell_to_wgs84
from bee_gcs.mission import Mission
from tests.flight.helpers import read_metrics, small_mission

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
