"""Replay from the vehicles' own logs: a flight's DataFlash .bin / PX4 .ulg agree with its tlog.

The logs are the stub's stand-ins (sitl_stub/onboard_log.py, docs/STUB.md), written
in the real formats during a real `fly --sitl` flight.
"""

from __future__ import annotations

import asyncio
import json
from dataclasses import replace
from pathlib import Path

import pytest

from bee_gcs.flight import FlyOptions, fly
from bee_gcs.mission import Hotspot, Mission
from bee_gcs.mission_file import load_mission
from bee_gcs.replay import ReplayOptions, replay

# Whole flights whose own deadlines pass the suite's 120 s default on a loaded machine.
pytestmark = [pytest.mark.slow, pytest.mark.timeout(480)]

SPEEDUP = 5.0
ROOT = Path(__file__).resolve().parents[2]


def _small_mission() -> Mission:
    m = load_mission(ROOT / "missions" / "small-sitl.yaml")
    return replace(
        m,
        vehicles=replace(m.vehicles, count=2),
        hotspots=tuple(Hotspot(x, y) for x, y in [(8, 12), (30, 10), (20, 25), (10, 30)]),
        timeouts=replace(m.timeouts, connect_s=60.0, preflight_s=120.0, takeoff_s=120.0),
    )


def _truth(mission: Mission, path: Path) -> Path:
    """The listed hotspots as the truth, so replay computes found and placed from tracks."""
    from bee_gcs.geo import cell_to_wgs84

    features = []
    for h in mission.hotspots:
        lat, lon = cell_to_wgs84(mission, [float(h.x), float(h.y)])
        features.append(
            {
                "type": "Feature",
                "properties": {},
                "geometry": {"type": "Point", "coordinates": [float(lon), float(lat)]},
            }
        )
    path.write_text(json.dumps({"type": "FeatureCollection", "features": features}))
    return path


async def _replayed(files: list[Path], mission: Mission, truth: Path, out: Path) -> dict:
    await replay(files, mission, ReplayOptions(json_path=out, truth=truth))
    return _run(out)["runs"][0]


def _run(path: Path) -> dict:
    return json.loads(path.read_text())


@pytest.mark.parametrize(("autopilot", "suffix"), [("ardupilot", ".bin"), ("px4", ".ulg")])
async def test_onboard_logs_agree_with_the_tlog(
    tmp_path: Path, autopilot: str, suffix: str
) -> None:
    mission = _small_mission()
    out, onboard = tmp_path / "flight", tmp_path / "onboard"
    options = FlyOptions(
        sitl=True,
        sitl_autopilot=autopilot,
        speedup=SPEEDUP,
        out_dir=out,
        quiet=True,
        sitl_args=("--onboard-log", str(onboard)),
    )
    outcome = await asyncio.wait_for(fly(mission, options), timeout=240.0)
    assert outcome.status == "completed", outcome
    logs = sorted(onboard.glob(f"*{suffix}"))
    assert [p.name for p in logs] == [f"sysid1{suffix}", f"sysid2{suffix}"]
    truth = _truth(mission, tmp_path / "truth.geojson")

    by_tlog = await _replayed([out / "flight.tlog"], mission, truth, tmp_path / "tlog.json")
    by_onboard = await _replayed(logs, mission, truth, tmp_path / "onboard.json")

    assert [v["sysid"] for v in by_onboard["vehicles"]] == [1, 2]  # from the logs themselves
    assert by_onboard["source"]["bad_records"] == 0
    assert by_onboard["source"]["track_sources"] == {
        "1": f"{suffix[1:]} {by_onboard['source']['track_sources']['1'].split()[-1]}",
        "2": f"{suffix[1:]} {by_onboard['source']['track_sources']['2'].split()[-1]}",
    }
    assert by_onboard["covered"] == by_tlog["covered"] == by_tlog["n_hotspots"]
    for count in ("found", "placed"):
        assert by_onboard[count] == by_tlog[count] == len(mission.hotspots), count
    # The onboard log's clock is sim time, the tlog's wall time x speedup: compare durations
    # from the first survey sample, which neither clock's origin moves.
    assert by_onboard["survey_time_to_cover_all_s"] == pytest.approx(
        by_tlog["survey_time_to_cover_all_s"], abs=1.0
    )
