"""Replay of a hand-computable two-vehicle log, and its report folder."""

from __future__ import annotations

import html
import json
import math
import re
from pathlib import Path

import matplotlib.image
import pytest

from bee_gcs.mission import Mission
from bee_gcs.replay import ReplayOptions, replay
from bee_gcs.report import TRACKS_CAPTION

from .logs import two_vehicle_flight


async def test_metrics_equal_the_hand_computed_ones(tmp_path: Path, hand_mission: Mission) -> None:
    # Vehicle 1 flies y=5 from x=0 to 19, vehicle 2 y=15 from x=19 to 0, one cell a second,
    # samples at t = k + 0.5, at 30 m. Ticks every second (telemetry_hz 1): the tick at T
    # accounts the segment to the sample at T - 0.5. Hotspot 0 (5,5) is within 1.5 cells
    # once vehicle 1 reaches x=4 (sample 4.5, tick 5); hotspot 1 (10,5) at x=9 (tick 10);
    # hotspot 2 (15,15) once vehicle 2 reaches x=16 (sample 3.5, tick 4).
    log = two_vehicle_flight(hand_mission)
    log.add(
        15.0,
        1,
        "SYS_STATUS",
        onboard_control_sensors_present=0,
        onboard_control_sensors_enabled=0,
        onboard_control_sensors_health=0,
        load=0,
        voltage_battery=12000,
        current_battery=-1,
        battery_remaining=73,
        drop_rate_comm=0,
        errors_comm=0,
        errors_count1=0,
        errors_count2=0,
        errors_count3=0,
        errors_count4=0,
    )
    log.add(
        15.0,
        2,
        "BATTERY_STATUS",
        id=0,
        battery_function=0,
        type=0,
        temperature=0,
        voltages=[0] * 10,
        current_battery=0,
        current_consumed=0,
        energy_consumed=0,
        battery_remaining=42,
    )
    log.add(16.0, 2, "EXTENDED_SYS_STATE", vtol_state=0, landed_state=2)
    log.add(17.0, 2, "COMMAND_ACK", command=400, result=4)  # ARM refused: FAILED
    tlog = log.write(tmp_path / "hand.tlog")
    out = tmp_path / "metrics.json"
    summary = await replay(tlog, hand_mission, ReplayOptions(json_path=out))
    doc = json.loads(out.read_text())
    run = doc["runs"][0]
    assert run["covered"] == 3 and run["n_hotspots"] == 3
    assert run["time_to_cover_all_s"] == pytest.approx(10.0)
    # The survey began at the first tick with a vehicle at survey altitude (1 s).
    assert run["mission_time_to_cover_all_s"] == pytest.approx(10.0)
    assert run["survey_time_to_cover_all_s"] == pytest.approx(9.0)
    assert [(h["t_s"], h["vehicle"]) for h in run["hotspots"]] == [(5.0, 1), (10.0, 1), (4.0, 2)]
    # Accounted from the first tick (x=0 and x=19) until all are covered (tick 10: x=9, 10).
    assert run["path_length_m"] == pytest.approx([90.0, 90.0], abs=0.05)
    assert run["min_separation_m"] == pytest.approx(10 * math.sqrt(101), abs=0.05)
    assert [v["sysid"] for v in run["vehicles"]] == [1, 2]
    v1 = run["vehicles"][0]
    assert v1["flight_time_s"] == pytest.approx(21.0)
    assert [m["mode"] for m in v1["mode_changes"]] == ["GUIDED", "RTL"]
    assert v1["failsafes"] == ["12.2s Battery Failsafe"]
    assert v1["position_samples"] == 20
    v2 = run["vehicles"][1]
    assert (v1["battery_pct"], v2["battery_pct"]) == (73.0, 42.0)
    assert v2["landed_state"] == "in_air"
    assert v2["rejected_commands"] == ["17.0s COMPONENT_ARM_DISARM FAILED"]
    assert run["source"]["bad_records"] == 0
    assert run["source"]["clock"] == "log start"
    assert run["source"]["ignored_components"] == 1  # the gimbal's HEARTBEAT
    assert run["ignored_sysids"] == {}  # the GCS's own sysid is not "ignored"
    assert doc["summary"]["completed"] == 1
    assert summary.vehicles == (1, 2)
    assert summary.covered == 3
    assert "covered 3/3" in str(summary) and "0 bad" in str(summary)


async def test_every_report_file_exists_and_opens(tmp_path: Path, hand_mission: Mission) -> None:
    tlog = two_vehicle_flight(hand_mission).write(tmp_path / "hand.tlog")
    folder = tmp_path / "report"
    await replay(tlog, hand_mission, ReplayOptions(report_dir=folder))
    for name in ("heatmap.png", "tracks.png", "coverage.png"):
        image = matplotlib.image.imread(folder / name)
        assert image.shape[0] > 100 and image.shape[1] > 100
    geo = json.loads((folder / "placements.geojson").read_text())
    assert geo["type"] == "FeatureCollection" and len(geo["features"]) == 3
    assert {f["properties"]["vehicle"] for f in geo["features"]} == {1, 2}
    rows = (folder / "tracks.csv").read_text().splitlines()
    assert rows[0].startswith("vehicle,t_s,lat_deg") and len(rows) == 1 + 40
    json.loads((folder / "metrics.json").read_text())
    page = (folder / "index.html").read_text()
    refs = re.findall(r'(?:src|href)="([^"]+)"', page)
    assert set(refs) == {
        "heatmap.png",
        "tracks.png",
        "coverage.png",
        "placements.geojson",
        "tracks.csv",
        "metrics.json",
        "map.html",
    }
    for ref in refs:
        assert (folder / ref).is_file(), ref
    assert "replay-hand" in page and "Battery Failsafe" in page
    assert html.escape(TRACKS_CAPTION) in page  # the caption says what the styles mean
    assert "<th>survey time to cover all (s)</th><td>9.0</td>" in page
    assert "<th>mission time to cover all (s)</th><td>10.0</td>" in page


async def test_the_gcs_clock_marker_sets_mission_time(
    tmp_path: Path, hand_mission: Mission
) -> None:
    """A log that starts with fly's marker runs in mission time: here 2x the log's time."""
    from bee_gcs.link.tlog import clock_marker_frame

    log = two_vehicle_flight(hand_mission)
    log.records.append((-0.001, clock_marker_frame(gcs_sysid=255, speedup=2.0)))
    tlog = log.write(tmp_path / "marked.tlog")
    out = tmp_path / "m.json"
    await replay(tlog, hand_mission, ReplayOptions(json_path=out))
    run = json.loads(out.read_text())["runs"][0]
    assert run["source"]["clock"] == "bee-gcs mission clock"
    assert run["source"]["speedup"] == 2.0
    # Sample k is at mission time 2 (k + 0.501), accounted at the tick 2k + 2 after it:
    # x=4 (hotspot 0) at 10 s, x=9 (hotspot 1) at 20 s, vehicle 2 at x=16 (k=3) at 8 s.
    assert [(h["t_s"], h["vehicle"]) for h in run["hotspots"]] == [(10.0, 1), (20.0, 1), (8.0, 2)]


def test_index_never_references_a_missing_file(tmp_path: Path) -> None:
    from bee_gcs.report import write_index

    (tmp_path / "there.png").write_bytes(b"")
    missing = write_index(
        tmp_path / "index.html",
        title="t <&>",
        summary={"a": 1.5, "b": None, "c": [1, 2]},
        tables={"T": (("x",), [("<b>",)])},
        files=[("there.png", "here"), ("gone.png", "not here"), ("gone.csv", "neither")],
    )
    page = (tmp_path / "index.html").read_text()
    assert missing == ["gone.png", "gone.csv"]
    assert re.findall(r'(?:src|href)="([^"]+)"', page) == ["there.png"]
    assert "&lt;b&gt;" in page and "t &lt;&amp;&gt;" in page


async def test_the_report_says_where_each_track_came_from(
    tmp_path: Path, hand_mission: Mission
) -> None:
    tlog = two_vehicle_flight(hand_mission).write(tmp_path / "hand.tlog")
    folder = tmp_path / "report"
    await replay(tlog, hand_mission, ReplayOptions(report_dir=folder))
    source = json.loads((folder / "metrics.json").read_text())["runs"][0]["source"]
    assert source["track_sources"] == {"1": "tlog 20", "2": "tlog 20"}
    assert source["files"] == [
        {"path": str(tlog), "kind": "tlog", "records": source["records"], "bad_records": 0}
    ]
    page = (folder / "index.html").read_text()
    assert "track from" in page and page.count("tlog 20") == 2
