"""Logs written by others: MAVProxy (recorded here, against the SITL stub) and pymavlink."""

from __future__ import annotations

import asyncio
import json
import math
import signal
import socket
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mav2

from bee_gcs.geo import cell_to_wgs84, wgs84_to_cell
from bee_gcs.mission import Mission
from bee_gcs.replay import ReplayOptions, replay
from sitl_stub.process import free_tcp_port, free_udp_port, open_stub

from .logs import ARMED, GUIDED, _Capture

pytestmark = pytest.mark.slow

MAVPROXY = Path(sys.executable).parent / "mavproxy.py"


def _size(path: Path) -> int:
    return path.stat().st_size if path.exists() else 0


async def test_a_tlog_recorded_by_mavproxy_against_the_stub(
    tmp_path: Path, hand_mission: Mission
) -> None:
    port = free_udp_port()
    tlog = tmp_path / "mavproxy.tlog"
    lat, lon = cell_to_wgs84(hand_mission, np.array([3.0, 4.0]))
    home = (float(lat), float(lon), hand_mission.origin.alt_m)
    proxy = await asyncio.create_subprocess_exec(
        sys.executable, str(MAVPROXY), f"--master=udpin:127.0.0.1:{port}",
        f"--logfile={tlog}", "--daemon", "--non-interactive", "--streamrate=10",
        cwd=tmp_path, stdin=asyncio.subprocess.DEVNULL, stdout=asyncio.subprocess.DEVNULL,
        stderr=asyncio.subprocess.DEVNULL, start_new_session=True,
    )  # fmt: skip
    try:
        async with open_stub(
            vehicles=2, autopilot="ardupilot", gcs=f"udpout:127.0.0.1:{port}", speedup=5.0,
            fast_boot=True, home=home,
        ):  # fmt: skip
            async with asyncio.timeout(60):
                while _size(tlog) < 20_000:  # noqa: ASYNC110 (another process writes it)
                    await asyncio.sleep(0.2)
    finally:
        proxy.send_signal(signal.SIGTERM)
        try:
            async with asyncio.timeout(10):
                await proxy.wait()
        except TimeoutError:
            proxy.kill()
            await proxy.wait()
    out = tmp_path / "m.json"
    summary = await replay(
        tlog, hand_mission, ReplayOptions(json_path=out, report_dir=tmp_path / "r")
    )
    run = json.loads(out.read_text())["runs"][0]
    assert set(summary.vehicles) == {1, 2}
    assert run["source"]["records"] > 100
    assert run["source"]["bad_records"] <= 1  # at most the record MAVProxy was writing
    samples = {v["sysid"]: v["position_samples"] for v in run["vehicles"]}
    assert max(samples.values()) > 0
    # The vehicles stand on the ground where the stub put them (a few metres apart).
    rows = (tmp_path / "r" / "tracks.csv").read_text().splitlines()[1:]
    xy = np.array([[float(r.split(",")[5]), float(r.split(",")[6])] for r in rows])
    assert np.all(np.linalg.norm(xy - [3.0, 4.0], axis=1) < 2.0)
    assert run["covered"] == 0  # nobody flew


async def test_a_tlog_written_by_pymavlink_logging(tmp_path: Path, hand_mission: Mission) -> None:
    """A mavutil connection with a logfile records what a pymavlink vehicle sends.

    (Over TCP: pymavlink's UDP classes do not write their logfile.)
    """
    port = free_tcp_port()
    tlog = tmp_path / "pymavlink.tlog"
    conn = mavutil.mavlink_connection(f"tcpin:127.0.0.1:{port}")
    conn.setup_logfile(str(tlog))
    vehicle = socket.create_connection(("127.0.0.1", port))
    out = _Capture()
    mav = mav2.MAVLink(out, srcSystem=7, srcComponent=1)
    received = 0
    try:
        for k in range(12):  # vehicle 7 flies y=5 eastwards at 30 m, one cell per message
            mav.heartbeat_send(mav2.MAV_TYPE_QUADROTOR, mav2.MAV_AUTOPILOT_ARDUPILOTMEGA,
                               ARMED, GUIDED, 4, 3)  # fmt: skip
            vehicle.sendall(out.frame)
            lat, lon = cell_to_wgs84(hand_mission, np.array([float(k), 5.0]))
            mav.global_position_int_send(k * 200, round(float(lat) * 1e7), round(float(lon) * 1e7),
                                         90000, 30000, 0, 0, 0, 0)  # fmt: skip
            vehicle.sendall(out.frame)
            for _ in range(2):
                if conn.recv_match(blocking=True, timeout=5) is not None:
                    received += 1
            await asyncio.sleep(0.2)  # fly the next cell
    finally:
        vehicle.close()
        conn.logfile.close()
        conn.close()
    assert received == 24
    # Ticks (50 Hz) far shorter than the 0.2 s between samples: every sample is accounted.
    fast = replace(hand_mission, rates=replace(hand_mission.rates, telemetry_hz=50.0))
    run_out = tmp_path / "m.json"
    summary = await replay(tlog, fast, ReplayOptions(json_path=run_out))
    run = json.loads(run_out.read_text())["runs"][0]
    assert summary.vehicles == (7,)
    assert run["source"]["records"] == 24 and run["source"]["bad_records"] == 0
    assert run["hotspots"][0]["covered"] and run["hotspots"][1]["covered"]
    assert not run["hotspots"][2]["covered"]
    assert run["path_length_m"][0] == pytest.approx(110.0, abs=1.0)
    track = wgs84_to_cell(hand_mission, lat, lon)
    assert math.isclose(float(track[0]), 11.0, abs_tol=0.01)
