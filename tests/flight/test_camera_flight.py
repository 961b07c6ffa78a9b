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
from bee_gcs.mission import Algorithm, Limits, Mission, SearchGoal, Sensing
from bee_gcs.replay import ReplayOptions, replay
from bee_gcs.truth import Truth, draw_truth, truth_rng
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


@pytest.mark.timeout(480)  # its own deadlines pass the suite's 120 s default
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


@pytest.mark.timeout(480)  # its own deadlines pass the suite's 120 s default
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


# Its search takes some 700 s of mission time: at 5x, over two minutes of a loaded
# machine, past pytest's default 120 s (where it failed, the flight still sweeping).
@pytest.mark.timeout(480)
async def test_a_pure_search_by_cameras_that_miss_places_both_unlisted_and_ends_confident(
    tmp_path: Path,
) -> None:
    """Issue 19's flight: nothing listed, two hotspots the experts expect somewhere, cameras
    that see one in a pass only 7 times in 10. The survey sweeps until the posterior says no
    hotspot is left (P < 0.1), whatever the truth, and `replay --truth` of the log agrees."""
    mission = small_mission(
        hotspots=[],
        algorithm=Algorithm(name="abc-search"),
        sensing=Sensing(p_detect=0.7),
        search=SearchGoal(unlisted_expected=2.0, confidence=0.9),
        limits=Limits(max_flight_time_s=1200.0),
    )
    truth = Truth(np.array([[9.0, 31.0], [33.0, 14.0]]), np.ones(2), np.full(2, -1))
    out = tmp_path / "out"
    # 5x: at 8x a loaded GCS fell behind its clock some 70 times a minute.
    options = FlyOptions(sitl=True, speedup=5.0, out_dir=out, quiet=True, truth=truth)
    outcome = await asyncio.wait_for(fly(mission, options), timeout=420.0)
    assert outcome.status == "completed", outcome
    (run,) = read_metrics(out)["runs"]
    assert run["stop_reason"] == "confident" and run["residual_p"] < 0.1
    assert run["n_true"] == run["found"] == run["placed"] == run["unlisted_found"] == 2
    assert run["true_abandoned"] == 0
    assert run["camera"]["vehicles"] == [1, 2, 3] and run["camera"]["hotspots"] == 2
    summary = await replay(
        out / "flight.tlog",
        mission,
        ReplayOptions(json_path=tmp_path / "replay.json", truth=out / "truth.geojson"),
    )
    assert summary.truth == (2, 2, 2)
    (again,) = json.loads((tmp_path / "replay.json").read_text())["runs"]
    # The finds are the cameras' (read from the log), the passes the same tracks: the same end.
    assert again["stop_reason"] == "confident" and again["true_abandoned"] == 0
    # The residual is recomputed from the log's samples, not fly's loop ticks: at the very end
    # a pass may fall a tick apart, so it is near fly's, not equal to it.
    assert again["residual_p"] < 2 * (1.0 - mission.search.confidence)
