"""fly -> replay: replaying a flight's own tlog reproduces that flight's metrics JSON."""

from __future__ import annotations

import json
import struct
from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav2

from bee_gcs.flight import FlyOptions, fly
from bee_gcs.geo import cell_to_wgs84
from bee_gcs.link.tlog import TlogReader, clock_marker, parse_clock_marker
from bee_gcs.mission import Mission
from bee_gcs.replay import ReplayOptions, replay
from sitl_stub.process import open_stub
from tests.flight.helpers import free_udp_port, small_mission

from .logs import _Capture

pytestmark = pytest.mark.slow

SPEEDUP = 10.0


def _ensure_clock_marker(tlog: Path, speedup: float) -> bool:
    """Prepend the mission-clock marker at the first record if fly did not write one.

    Returns whether fly wrote it. (Until fly writes it, the test supplies it, at the
    first record: fly's clock starts within milliseconds of its first record here,
    because the stub is already sending when fly opens its port.)
    """
    first = next(iter(TlogReader(tlog)))
    text = first.payload[1:51].split(b"\0")[0].decode(errors="replace")
    if first.sysid == 255 and first.msgid == 253 and parse_clock_marker(text) is not None:
        return True
    out = _Capture()
    mav = mav2.MAVLink(out, srcSystem=255, srcComponent=190)
    mav.statustext_send(mav2.MAV_SEVERITY_INFO, clock_marker(speedup).encode())
    marker = struct.pack(">Q", int(first.t_unix_s * 1e6)) + out.frame
    tlog.write_bytes(marker + tlog.read_bytes())
    return False


async def test_replay_reproduces_the_flight_metrics(tmp_path: Path) -> None:
    mission: Mission = small_mission(vehicles=2)
    lat, lon = cell_to_wgs84(mission, np.asarray(mission.start, dtype=np.float64))
    port = free_udp_port()
    out_dir = tmp_path / "flight"
    async with open_stub(
        vehicles=2, autopilot="ardupilot", gcs=f"udpout:127.0.0.1:{port}", speedup=SPEEDUP,
        fast_boot=True, home=(float(lat), float(lon), mission.origin.alt_m),
    ):  # fmt: skip
        options = FlyOptions(
            connect=(f"udpin:127.0.0.1:{port}",), speedup=SPEEDUP, out_dir=out_dir, quiet=True
        )
        await fly(mission, options)
    flown = json.loads((out_dir / "metrics.json").read_text())["runs"][0]
    _ensure_clock_marker(out_dir / "flight.tlog", SPEEDUP)
    replayed_path = tmp_path / "replayed.json"
    await replay(out_dir / "flight.tlog", mission, ReplayOptions(json_path=replayed_path))
    replayed = json.loads(replayed_path.read_text())["runs"][0]
    period_s = 1.0 / mission.rates.telemetry_hz

    assert replayed["source"]["bad_records"] == 0
    assert replayed["covered"] == flown["covered"] == flown["n_hotspots"]
    assert replayed["time_to_cover_all_s"] == pytest.approx(
        flown["time_to_cover_all_s"], abs=period_s + 1e-6
    )
    assert [v["sysid"] for v in replayed["vehicles"]] == [v["sysid"] for v in flown["vehicles"]]
    for got, want in zip(replayed["path_length_m"], flown["path_length_m"], strict=True):
        # One telemetry period of flight at cruise speed at each end of the survey.
        assert got == pytest.approx(want, abs=2 * period_s * mission.cruise_speed_mps + 1.0)
    assert replayed["min_separation_m"] == pytest.approx(flown["min_separation_m"], abs=2.0)
    for got, want in zip(replayed["vehicles"], flown["vehicles"], strict=True):
        assert got["flight_time_s"] == pytest.approx(want["flight_time_s"], abs=2.0)
