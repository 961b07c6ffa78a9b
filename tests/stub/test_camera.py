"""The simulated downward camera (`--truth`): detections arrive over MAVLink from the
camera component, each hotspot once per pass (plus its identical copies)."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from sitl_stub.camera import COPIES
from sitl_stub.process import open_stub
from tests.stub.conftest import HOME, open_udp_gcs, sim_wait, wait_state

M = mavlink2
DEG_PER_M = 1 / 111_319.49
ROOT = Path(__file__).resolve().parents[2]


def truth_file(path: Path, points_ne_m: list[tuple[float, float]]) -> list[tuple[int, int]]:
    """GeoJSON hotspots at (north, east) metres from HOME; returns their degE7 lat, lon."""
    cos_lat = math.cos(math.radians(HOME[0]))
    coords = [(HOME[0] + n * DEG_PER_M, HOME[1] + e * DEG_PER_M / cos_lat) for n, e in points_ne_m]
    path.write_text(json.dumps({
        "type": "FeatureCollection",
        "features": [
            {"type": "Feature", "properties": {"weight": 1.0},
             "geometry": {"type": "Point", "coordinates": [lon, lat]}}
            for lat, lon in coords
        ],
    }))  # fmt: skip
    return [(round(lat * 1e7), round(lon * 1e7)) for lat, lon in coords]


async def fly_north_and_back(
    p_detect: float, tmp_path: Path
) -> tuple[list[Any], dict[str, Any], list[tuple[int, int]]]:
    truth = tmp_path / "truth.geojson"
    spots = truth_file(truth, [(30.0, 0.0), (60.0, 0.0), (20.0, 40.0)])
    args = ("--truth", str(truth), "--detect-radius-m", "8", "--p-detect", str(p_detect))
    reports: list[Any] = []
    async with open_udp_gcs() as gcs, open_stub(
        gcs=f"udpout:127.0.0.1:{gcs.port}", speedup=10.0, fast_boot=True, home=HOME,
        extra_args=args,
    ) as stub:  # fmt: skip
        original = gcs.feed

        def feed(key: object, data: bytes) -> None:
            for msg in gcs.codec(("camera", key)).parse_buffer(data) or []:
                if msg.get_type() == "CAMERA_TRACKING_GEO_STATUS":
                    reports.append(msg)
            original(key, data)

        gcs.feed = feed  # type: ignore[method-assign]
        await gcs.wait_msg(1, "HEARTBEAT")
        await wait_state(stub, 1, lambda s: s["position_ok"])
        assert await gcs.command(1, M.MAV_CMD_DO_SET_MODE, 1, 4) == 0
        assert await gcs.command(1, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
        assert await gcs.command(1, M.MAV_CMD_NAV_TAKEOFF, *[0] * 6, 10.0) == 0
        await wait_state(stub, 1, lambda s: s["alt_m"] > 9.5, timeout_s=20)
        for north_m in (80.0, 0.0):
            gcs.position_global(1, HOME[0] + north_m * DEG_PER_M, HOME[1], 10.0)
            await wait_state(stub, 1, lambda s, n=north_m: abs(s["north_m"] - n) < 0.5)
        await sim_wait(stub, 2.0)  # the last copies are on their way
        state = await stub.query(1)
    return reports, state, spots


async def test_each_pass_over_a_true_hotspot_is_reported_from_the_camera(tmp_path: Path) -> None:
    reports, state, spots = await fly_north_and_back(1.0, tmp_path)
    assert {(r.get_srcSystem(), r.get_srcComponent()) for r in reports} == {(1, 100)}
    assert {(r.lat, r.lon) for r in reports} == set(spots[:2])  # not the one off the track
    assert state["camera_passes"] == 4 and state["detections"] == 4  # two hotspots, twice
    assert len(reports) == 4 * COPIES
    first = reports[0]
    assert first.tracking_status == M.CAMERA_TRACKING_STATUS_FLAGS_ACTIVE
    assert first.camera_device_id == 0 and first.alt == HOME[2]
    assert 10.0 <= first.dist <= math.hypot(8.0, 10.5)


async def test_a_detector_that_never_fires_reports_nothing(tmp_path: Path) -> None:
    reports, state, _ = await fly_north_and_back(0.0, tmp_path)
    assert reports == [] and state["camera_passes"] == 4 and state["detections"] == 0


def test_a_bad_truth_file_is_one_line_naming_the_feature(tmp_path: Path) -> None:
    bad = tmp_path / "bad.geojson"
    bad.write_text(json.dumps({"type": "FeatureCollection", "features": [
        {"type": "Feature", "geometry": {"type": "Point", "coordinates": [1.0, 2.0]}},
        {"type": "Feature", "geometry": {"type": "LineString", "coordinates": []}},
    ]}))  # fmt: skip
    done = subprocess.run(
        [sys.executable, "-m", "sitl_stub", "--truth", str(bad)],
        cwd=ROOT, capture_output=True, text=True, timeout=30, check=False,
    )  # fmt: skip
    assert done.returncode == 2
    assert done.stderr.count("\n") == 1
    assert "--truth" in done.stderr and "features[1].geometry" in done.stderr


async def test_same_seed_same_finds(tmp_path: Path) -> None:
    first = await fly_north_and_back(0.5, tmp_path)
    second = await fly_north_and_back(0.5, tmp_path)
    assert first[1]["detections"] == second[1]["detections"]
    assert [(r.lat, r.lon) for r in first[0]] == [(r.lat, r.lon) for r in second[0]]
