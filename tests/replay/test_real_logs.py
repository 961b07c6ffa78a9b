"""Replay of logs the real autopilots wrote (tests/fixtures/real/README.md says how).

One short flight each, by `bee-gcs fly` against the real ArduCopter and PX4 SITL at
speedup 3: what replay reads from their own logs is that flight, the vehicle where it
flew, its modes and its armed span, and (ArduCopter) what the same flight's tlog says.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from bee_gcs.mission_file import load_mission
from bee_gcs.replay import ReplayOptions, replay

FIXTURES = Path(__file__).resolve().parents[1] / "fixtures" / "real"
MISSION = load_mission(FIXTURES / "mission.yaml")
SPEEDUP = 3.0  # the SITLs': their own clocks ran three times the tlog's


async def _replayed(path: Path, tmp_path: Path) -> dict[str, Any]:
    out = tmp_path / f"{path.stem}.json"
    await replay([path], MISSION, ReplayOptions(json_path=out))
    (run,) = json.loads(out.read_text())["runs"]
    return dict(run)


def _modes(run: dict[str, Any]) -> list[str]:
    (vehicle,) = run["vehicles"]
    return [c["mode"] for c in vehicle["mode_changes"]]


def _covered_at_s(run: dict[str, Any]) -> list[float]:
    """When each hotspot was covered, in the order they were (positions in the right
    place: each is covered only by passing within the cover radius of its cell)."""
    return sorted(h["t_s"] for h in run["hotspots"] if h["covered"])


def _order(run: dict[str, Any]) -> list[int]:
    return [h["hotspot"] for h in sorted(run["hotspots"], key=lambda h: h["t_s"])]


def _every_hotspot_covered_along_the_flown_path(run: dict[str, Any]) -> None:
    assert run["covered"] == run["n_hotspots"] == 3, run
    assert _order(run) == [0, 2, 1], run["hotspots"]  # the plan fly flew
    # Take-off, the three hotspots of the 200 m grid and home: fly measured 234 m.
    (path_m,) = run["path_length_m"]
    assert path_m == pytest.approx(234.0, rel=0.03), path_m
    (vehicle,) = run["vehicles"]
    assert vehicle["sysid"] == 1 and not vehicle["armed"], vehicle  # down at the end
    assert run["source"]["bad_records"] == 0, run["source"]


async def test_a_real_arducopter_log_replays_as_its_tlog(tmp_path: Path) -> None:
    onboard = await _replayed(FIXTURES / "arducopter-4.7-dev.bin", tmp_path)
    tlog = await _replayed(FIXTURES / "arducopter-4.7-dev.tlog", tmp_path)
    _every_hotspot_covered_along_the_flown_path(onboard)
    _every_hotspot_covered_along_the_flown_path(tlog)
    assert onboard["source"]["track_sources"] == {"1": "bin 1301"}
    # Its sysid from MAV_SYSID (4.7's name for SYSID_THISMAV).
    assert onboard["vehicles"][0]["autopilot"] == "ardupilot"
    assert _modes(onboard)[-2:] == ["GUIDED", "LAND"]
    # The log opens on arming, so it holds no arming record: armed from its first.
    (vehicle,) = onboard["vehicles"]
    assert vehicle["first_armed_s"] == 0.0
    assert vehicle["flight_time_s"] == pytest.approx(SPEEDUP * 38.3, abs=2.0), vehicle
    # The same survey on both clocks.
    survey_s = onboard["survey_time_to_cover_all_s"]
    assert survey_s == pytest.approx(SPEEDUP * tlog["survey_time_to_cover_all_s"], abs=1.0)
    assert onboard["path_length_m"][0] == pytest.approx(tlog["path_length_m"][0], rel=0.01)
    onboard_at, tlog_at = _covered_at_s(onboard), _covered_at_s(tlog)
    for i in (1, 2):
        between_s = onboard_at[i] - onboard_at[i - 1]
        assert between_s == pytest.approx(SPEEDUP * (tlog_at[i] - tlog_at[i - 1]), abs=1.0)


async def test_a_real_px4_log_replays_as_its_flight(tmp_path: Path) -> None:
    run = await _replayed(FIXTURES / "px4-1.16-dev.ulg", tmp_path)
    _every_hotspot_covered_along_the_flown_path(run)
    assert run["source"]["track_sources"] == {"1": "ulg 2003"}
    # Hold on the ground, our OFFBOARD, our AUTO.LAND; disarmed, its HEARTBEAT's mode
    # goes back to the one before (OFFBOARD).
    assert _modes(run)[-4:] == ["AUTO.LOITER", "OFFBOARD", "AUTO.LAND", "OFFBOARD"]
    (vehicle,) = run["vehicles"]
    # Armed at about 100 s of its log (30 s of boot on the ground at 3x), for the
    # flight's 34 s of wall time.
    assert vehicle["first_armed_s"] == pytest.approx(99.7, abs=0.5), vehicle
    assert vehicle["flight_time_s"] == pytest.approx(SPEEDUP * 34.0, abs=3.0), vehicle
    assert run["survey_time_to_cover_all_s"] == pytest.approx(SPEEDUP * 9.8, abs=1.0)


@pytest.mark.parametrize("name", ["arducopter-4.7-dev.bin", "px4-1.16-dev.ulg"])
async def test_a_damaged_real_log_is_read_up_to_the_damage(tmp_path: Path, name: str) -> None:
    # An SD card pulled mid-write cuts the log inside a record; a bad sector overwrites
    # a run of bytes in the middle. What lies before the damage still counts.
    whole = FIXTURES / name
    data = whole.read_bytes()
    half = len(data) // 2
    cut = tmp_path / f"cut{whole.suffix}"
    cut.write_bytes(data[: half + 7])
    broken = tmp_path / f"broken{whole.suffix}"
    broken.write_bytes(data[:half] + bytes(range(256)) * 3 + data[half + 768 :])
    intact = await _replayed(whole, tmp_path)
    for damaged_path in (cut, broken):
        damaged = await _replayed(damaged_path, tmp_path)
        source = damaged["source"]
        assert source["bad_records"] >= 1 and source["bad_bytes"] > 0, source
        # About half of the records were read, not none: the flight up to the damage.
        assert 0.3 * intact["source"]["records"] < source["records"] < intact["source"]["records"]
        (vehicle,) = damaged["vehicles"]
        assert vehicle["sysid"] == 1
        assert damaged["path_length_m"][0] <= intact["path_length_m"][0] + 1.0
