"""fly -> replay: replaying a flight's own tlog reproduces that flight's metrics JSON."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from bee_gcs.flight import FlyOptions, fly
from bee_gcs.geo import cell_to_wgs84
from bee_gcs.link.tlog import TlogReader, parse_clock_marker
from bee_gcs.mission import Hotspot, Mission
from bee_gcs.mission_file import load_mission
from bee_gcs.replay import ReplayOptions, replay
from sitl_stub.process import free_udp_port, open_stub

pytestmark = pytest.mark.slow

SPEEDUP = 5.0  # a loaded machine holds 5x; at 10x a 20 ms stall is a whole telemetry period
ROOT = Path(__file__).resolve().parents[2]


def _small_mission() -> Mission:
    """Two vehicles, four hotspots in a 40 x 40 grid: a survey of about a minute."""
    m = load_mission(ROOT / "missions" / "small-sitl.yaml")
    return replace(
        m,
        vehicles=replace(m.vehicles, count=2),
        hotspots=tuple(Hotspot(x, y) for x, y in [(8, 12), (30, 10), (20, 25), (10, 30)]),
        timeouts=replace(m.timeouts, connect_s=60.0, preflight_s=120.0, takeoff_s=120.0),
    )


def _first_record_is_the_clock_marker(tlog: Path) -> bool:
    first = next(iter(TlogReader(tlog)))
    text = first.payload[1:51].split(b"\0")[0].decode(errors="replace")
    return first.sysid == 255 and first.msgid == 253 and parse_clock_marker(text) == SPEEDUP


@pytest.mark.parametrize("autopilot", ["ardupilot", "px4"])
async def test_replay_reproduces_the_flight_metrics(tmp_path: Path, autopilot: str) -> None:
    mission = _small_mission()
    lat, lon = cell_to_wgs84(mission, np.asarray(mission.start, dtype=np.float64))
    port = free_udp_port()
    out_dir = tmp_path / "flight"
    async with open_stub(
        vehicles=2, autopilot=autopilot, gcs=f"udpout:127.0.0.1:{port}", speedup=SPEEDUP,
        fast_boot=True, home=(float(lat), float(lon), mission.origin.alt_m),
    ):  # fmt: skip
        options = FlyOptions(
            connect=(f"udpin:127.0.0.1:{port}",), speedup=SPEEDUP, out_dir=out_dir, quiet=True
        )
        await fly(mission, options)
    flown = json.loads((out_dir / "metrics.json").read_text())["runs"][0]
    assert _first_record_is_the_clock_marker(out_dir / "flight.tlog")
    replayed_path = tmp_path / "replayed.json"
    await replay(out_dir / "flight.tlog", mission, ReplayOptions(json_path=replayed_path))
    replayed = json.loads(replayed_path.read_text())["runs"][0]
    period_s = 1.0 / mission.rates.telemetry_hz

    assert replayed["source"]["bad_records"] == 0
    assert replayed["covered"] == flown["covered"] == flown["n_hotspots"]
    # Each side accounts a sample at its next tick, a period later at most; a loaded
    # machine can delay fly's tick by about as much again, hence two periods.
    assert replayed["time_to_cover_all_s"] == pytest.approx(
        flown["time_to_cover_all_s"], abs=2 * period_s + 1e-6
    )
    for clock in ("survey_time_to_cover_all_s", "mission_time_to_cover_all_s"):
        assert replayed[clock] == pytest.approx(flown[clock], abs=2 * period_s + 1e-6), clock
    # Both count nominal step periods since the first survey sample.
    assert abs(replayed["steps_to_cover_all"] - flown["steps_to_cover_all"]) <= 1
    # Every hotspot by the same vehicle at the same time: each is accounted within one
    # telemetry period after its sample, by fly's ticks and by replay's (two, under load).
    placements = json.loads((out_dir / "placements.geojson").read_text())["features"]
    flown_at = {f["properties"]["hotspot"]: f["properties"] for f in placements}
    for h in replayed["hotspots"]:
        assert h["vehicle"] == flown_at[h["hotspot"]]["vehicle"]
        assert h["t_s"] == pytest.approx(flown_at[h["hotspot"]]["t_s"], abs=2 * period_s + 0.01)
    assert [v["sysid"] for v in replayed["vehicles"]] == [v["sysid"] for v in flown["vehicles"]]
    for got, want in zip(replayed["path_length_m"], flown["path_length_m"], strict=True):
        # The same segments but at either end of the survey (ticks a period apart at most).
        assert got == pytest.approx(want, abs=2 * period_s * mission.cruise_speed_mps + 0.5)
    assert replayed["min_separation_m"] == pytest.approx(flown["min_separation_m"], abs=2.0)
    for got, want in zip(replayed["vehicles"], flown["vehicles"], strict=True):
        assert got["flight_time_s"] == pytest.approx(want["flight_time_s"], abs=2.0)
