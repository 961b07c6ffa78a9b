"""Two networks in one flight: sysid 1 on each is two vehicles, in fly and in its replay."""

from __future__ import annotations

import asyncio
import json
from contextlib import AsyncExitStack
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from bee_gcs.flight import FlyOptions, fly
from bee_gcs.geo import cell_to_wgs84
from bee_gcs.mission import Hotspot, Mission
from bee_gcs.mission_file import load_mission
from bee_gcs.replay import ReplayOptions, replay
from sitl_stub.process import free_udp_port, open_stub

# Whole flights whose own deadlines pass the suite's 120 s default on a loaded machine.
pytestmark = [pytest.mark.slow, pytest.mark.timeout(480)]

SPEEDUP = 5.0
ROOT = Path(__file__).resolve().parents[2]


def _mission() -> Mission:
    m = load_mission(ROOT / "missions" / "small-sitl.yaml")
    return replace(
        m,
        vehicles=replace(m.vehicles, count=4),
        hotspots=tuple(Hotspot(x, y) for x, y in [(8, 12), (30, 10), (20, 25), (10, 30)]),
        timeouts=replace(m.timeouts, connect_s=60.0, preflight_s=120.0, takeoff_s=120.0),
    )


def _run(path: Path) -> dict:
    return json.loads(path.read_text())["runs"][0]


async def test_two_networks_with_the_same_sysids_replay_as_four_vehicles(tmp_path: Path) -> None:
    mission = _mission()
    lat, lon = cell_to_wgs84(mission, np.asarray(mission.start, dtype=np.float64))
    ports = [free_udp_port(), free_udp_port()]
    out = tmp_path / "flight"
    async with AsyncExitStack() as stubs:
        for k, port in enumerate(ports):  # both networks: sysids 1 and 2, 20 m apart
            await stubs.enter_async_context(
                open_stub(
                    vehicles=2, gcs=f"udpout:127.0.0.1:{port}", speedup=SPEEDUP, fast_boot=True,
                    home=(float(lat), float(lon) + k * 0.0002, mission.origin.alt_m),
                )
            )  # fmt: skip
        options = FlyOptions(
            connect=tuple(f"udpin:127.0.0.1:{p}" for p in ports),
            speedup=SPEEDUP,
            out_dir=out,
            quiet=True,
        )
        outcome = await asyncio.wait_for(fly(mission, options), timeout=240.0)
    assert outcome.status == "completed", outcome
    assert (out / "flight.conn1.tlog").is_file()  # the second network's own tlog
    flown = _run(out / "metrics.json")

    await replay(out / "flight.tlog", mission, ReplayOptions(json_path=tmp_path / "r.json"))
    replayed = _run(tmp_path / "r.json")

    ids = [v["sysid"] for v in replayed["vehicles"]]
    assert len(ids) == 4
    assert ids == [v["sysid"] for v in flown["vehicles"]]
    assert replayed["source"]["mission_mismatches"] == []
    assert replayed["covered"] == flown["covered"] == flown["n_hotspots"]
    assert replayed["survey_time_to_cover_all_s"] == pytest.approx(
        flown["survey_time_to_cover_all_s"], abs=2.0 / mission.rates.telemetry_hz + 1e-6
    )
