"""Replaying against the wrong mission is said out loud: warnings, and errors with --strict."""

from __future__ import annotations

import json
import logging
from pathlib import Path

import pytest

from bee_gcs.cli import main
from bee_gcs.errors import MissionMismatchError
from bee_gcs.mission import Mission
from bee_gcs.mission_file import load_mission
from bee_gcs.replay import ReplayOptions, replay

from .conftest import HAND_MISSION
from .logs import LogBuilder, two_vehicle_flight


def _mission(tmp_path: Path, text: str, name: str = "other.yaml") -> Mission:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return load_mission(path)


def _mismatches(out: Path) -> list[str]:
    found: list[str] = json.loads(out.read_text())["runs"][0]["source"]["mission_mismatches"]
    return found


async def test_the_right_mission_fits_silently(
    tmp_path: Path, hand_mission: Mission, caplog: pytest.LogCaptureFixture
) -> None:
    tlog = two_vehicle_flight(hand_mission).write(tmp_path / "hand.tlog")
    out = tmp_path / "m.json"
    with caplog.at_level(logging.WARNING):
        summary = await replay(tlog, hand_mission, ReplayOptions(json_path=out, strict=True))
    assert _mismatches(out) == []
    assert not [r for r in caplog.records if "does not fit" in r.getMessage()]
    assert "NOT fit" not in str(summary)


async def test_another_vehicle_count_is_a_warning_at_the_mission_field(
    tmp_path: Path, hand_mission: Mission, caplog: pytest.LogCaptureFixture
) -> None:
    tlog = two_vehicle_flight(hand_mission).write(tmp_path / "hand.tlog")
    three = _mission(tmp_path, HAND_MISSION.replace("vehicles: {count: 2}", "vehicles: {count: 3}"))
    out = tmp_path / "m.json"
    with caplog.at_level(logging.WARNING):
        summary = await replay(tlog, three, ReplayOptions(json_path=out))
    expected = (
        f"{three.path}:10:19: vehicles.count: the mission has 3 vehicles, the log 2 (sysids 1, 2)"
    )
    assert _mismatches(out) == [expected]
    assert any(expected in r.getMessage() for r in caplog.records)
    assert str(summary).endswith("does NOT fit the mission (1 problems, see the warnings)")
    assert summary.covered == 3  # the numbers are still computed


async def test_tracks_outside_the_grid_are_counted(tmp_path: Path, hand_mission: Mission) -> None:
    tlog = two_vehicle_flight(hand_mission).write(tmp_path / "hand.tlog")
    text = HAND_MISSION.replace("size: [20, 20]", "size: [12, 20]")
    small = _mission(tmp_path, text.replace("{x: 15, y: 15}", "{x: 11, y: 15}"))
    out = tmp_path / "m.json"
    await replay(tlog, small, ReplayOptions(json_path=out))
    (problem,) = _mismatches(out)
    # Airborne samples at x = 0..19 (two vehicles): x 13..19 lie beyond x 11 + 1 cell.
    assert problem == (
        f"{small.path}:2:7: grid: 14 of 40 airborne position samples (35 %) lie outside the "
        "mission's 12 x 20 cells; the tracks span x 0..19, y 5..15"
    )


async def test_a_home_far_from_the_mission_is_named_in_km(
    tmp_path: Path, hand_mission: Mission
) -> None:
    tlog = two_vehicle_flight(hand_mission).write(tmp_path / "hand.tlog")
    # Another field ~11 km north (0.1 degree of latitude).
    lat = hand_mission.origin.lat_deg + 0.1
    text = HAND_MISSION + f"origin: {{lat: {lat}, lon: {hand_mission.origin.lon_deg}}}\n"
    elsewhere = _mission(tmp_path, text)
    out = tmp_path / "m.json"
    await replay(tlog, elsewhere, ReplayOptions(json_path=out))
    origin, grid = _mismatches(out)
    assert origin.endswith(
        "origin: the log's vehicles start far from the mission's grid: vehicle 1 11.0 km, "
        f"vehicle 2 10.9 km (origin {lat:.6f}, {hand_mission.origin.lon_deg:.6f})"
    )
    assert "grid: 40 of 40 airborne position samples (100 %) lie outside" in grid


async def test_a_survey_altitude_nobody_reached_is_a_warning(
    tmp_path: Path, hand_mission: Mission
) -> None:
    tlog = two_vehicle_flight(hand_mission).write(tmp_path / "hand.tlog")
    high = _mission(
        tmp_path, HAND_MISSION.replace("survey_altitude_m: 30", "survey_altitude_m: 60")
    )
    out = tmp_path / "m.json"
    summary = await replay(tlog, high, ReplayOptions(json_path=out))
    assert summary.covered == 0
    assert _mismatches(out) == [
        f"{high.path}:4:20: survey_altitude_m: the vehicles flew, but none reached 48 m (the "
        "survey floor of the mission's 60 m; the highest 30.0 m): no sample counted for coverage"
    ]


def _five_vehicle_paper_flight(mission: Mission) -> LogBuilder:
    """Five vehicles over a 100 x 100 grid: each flies north along its own column."""
    log = LogBuilder(mission)
    for second in range(30):
        for sysid in range(1, 6):
            log.heartbeat(second + 0.01 * sysid, sysid)
            log.position(second + 0.5, sysid, (20.0 * sysid - 10, 3.0 * second))
    return log


PAPER_LIKE = """\
name: paper-like
grid: {size: [100, 100], cell_m: 10.0}
start: [50, 0]
hotspots: [{x: 10, y: 80}, {x: 90, y: 80}]
vehicles: {count: 5}
"""

SMALL = """\
name: small
grid: {size: [40, 40], cell_m: 10.0}
start: [20, 0]
hotspots:
  - {x: 5, y: 5}
  - {x: 10, y: 30}
  - {x: 20, y: 20}
  - {x: 30, y: 10}
  - {x: 35, y: 35}
  - {x: 2, y: 38}
vehicles: {count: 3}
"""


def test_the_issue_case_five_vehicles_against_a_three_vehicle_40x40_mission(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], caplog: pytest.LogCaptureFixture
) -> None:
    paper = _mission(tmp_path, PAPER_LIKE, "paper.yaml")
    small_path = tmp_path / "small.yaml"
    small_path.write_text(SMALL, encoding="utf-8")
    tlog = _five_vehicle_paper_flight(paper).write(tmp_path / "five.tlog")
    args = ["replay", str(tlog), "--mission", str(small_path)]
    assert main(args) == 0  # still replayed, but said out loud
    captured = capsys.readouterr()
    assert "does NOT fit the mission (3 problems, see the warnings)" in captured.out
    warned = [r for r in caplog.records if "does not fit the mission" in r.getMessage()]
    assert len(warned) == 3 and all(r.levelno == logging.WARNING for r in warned)
    # --strict: exit 2, every problem on its own line, nothing written.
    out = tmp_path / "m.json"
    assert main([*args, "--json", str(out), "--strict"]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert lines == [
        f"{small_path}:11:19: vehicles.count: the mission has 3 vehicles, the log 5 "
        "(sysids 1, 2, 3, 4, 5)",
        f"{small_path}:1:1: origin: the log's vehicles start far from the mission's grid: "
        "vehicle 5 0.5 km (origin -3.465300, -62.215900)",
        f"{small_path}:2:7: grid: 122 of 150 airborne position samples (81 %) lie outside the "
        "mission's 40 x 40 cells; the tracks span x 10..90, y 0..87",
    ]
    assert not out.exists()


async def test_strict_raises_with_every_problem(tmp_path: Path, hand_mission: Mission) -> None:
    tlog = two_vehicle_flight(hand_mission).write(tmp_path / "hand.tlog")
    wrong = _mission(
        tmp_path,
        "name: wrong\ngrid: {size: [10, 10]}\nstart: [0, 0]\nhotspots: [{x: 5, y: 5}]\n"
        "vehicles: {count: 4}\nrates: {telemetry_hz: 1}\n",
    )
    report = tmp_path / "report"
    with pytest.raises(MissionMismatchError) as caught:
        await replay(tlog, wrong, ReplayOptions(report_dir=report, strict=True))
    assert [p.field for p in caught.value.problems] == ["vehicles.count", "origin", "grid"]
    assert not report.exists()
