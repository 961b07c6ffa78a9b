"""QGroundControl alongside (issue 21): `fly --forward URL` against the stub process.

A second ground station, a real UDP socket speaking MAVLink through pymavlink,
sees every vehicle through bee-gcs; the mode it sets on one vehicle is the
pilot's, so the flight releases that vehicle and the others finish the plan.
"""

from __future__ import annotations

import asyncio
from collections import Counter
from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from bee_gcs.flight import FlyOptions, fly
from sitl_stub.process import free_udp_port, open_stub
from tests.flight.helpers import read_metrics, small_mission, until
from tests.flight.test_fly import home_of, wait_surveying

pytestmark = pytest.mark.slow

_LOITER = 5  # ArduCopter custom_mode
_SPEEDUP = 10.0


class Station(asyncio.DatagramProtocol):
    """The other ground station (sysid 200): what it hears, and where from."""

    def __init__(self) -> None:
        self.mav = mavlink.MAVLink(None, srcSystem=200, srcComponent=190)
        self.mav.robust_parsing = True
        self.heartbeats: Counter[int] = Counter()
        self.modes: dict[int, int] = {}
        self.bee_gcs: tuple[str, int] | None = None
        self.transport: asyncio.DatagramTransport | None = None

    def datagram_received(self, data: bytes, addr: tuple[str, int]) -> None:
        self.bee_gcs = addr
        for msg in self.mav.parse_buffer(data) or []:
            if msg.get_type() == "HEARTBEAT" and msg.get_srcComponent() == 1:
                self.heartbeats[msg.get_srcSystem()] += 1
                self.modes[msg.get_srcSystem()] = msg.custom_mode

    def set_mode(self, sysid: int, custom_mode: int) -> None:
        """COMMAND_LONG MAV_CMD_DO_SET_MODE, as QGroundControl's mode menu sends it."""
        msg = mavlink.MAVLink_command_long_message(
            sysid, 1, mavlink.MAV_CMD_DO_SET_MODE, 0, 1, custom_mode, 0, 0, 0, 0, 0
        )
        assert self.transport is not None and self.bee_gcs is not None
        self.transport.sendto(msg.pack(self.mav), self.bee_gcs)


async def test_a_second_station_sees_every_vehicle_and_its_mode_change_is_the_pilots(
    tmp_path: Path,
) -> None:
    mission = small_mission(vehicles=3)
    # Their own GCS failsafes left off, so that vehicle 2's mode at the end is the pilot's.
    mission = replace(mission, safety=replace(mission.safety, vehicle_params="ignore"))
    port, station_port = free_udp_port(), free_udp_port()
    loop = asyncio.get_running_loop()
    transport, station = await loop.create_datagram_endpoint(
        Station, local_addr=("127.0.0.1", station_port)
    )
    station.transport = transport
    try:
        async with open_stub(
            vehicles=3,
            speedup=_SPEEDUP,
            fast_boot=True,
            home=home_of(mission),
            gcs=f"udpout:127.0.0.1:{port}",
        ) as stub:
            options = FlyOptions(
                connect=(f"udpin:127.0.0.1:{port}",),
                forward=(f"udpout:127.0.0.1:{station_port}",),
                speedup=_SPEEDUP,
                out_dir=tmp_path,
                quiet=True,
            )

            async def pilot() -> None:
                await wait_surveying(stub, 2)
                station.set_mode(2, _LOITER)
                await until(lambda: stub.query(2), lambda t: t["mode"] == "LOITER", timeout_s=30)

            async with asyncio.TaskGroup() as tg:
                flight = tg.create_task(fly(mission, options))
                tg.create_task(pilot())
            truth: list[dict[str, Any]] = [await stub.query(s) for s in stub.sysids]
    finally:
        transport.close()
    outcome = flight.result()
    # Every vehicle's HEARTBEAT reached the second station, and vehicle 2's new mode too.
    assert set(station.heartbeats) == {1, 2, 3}, station.heartbeats
    assert station.modes[2] == _LOITER
    assert outcome.status == "completed" and outcome.covered == outcome.n_hotspots
    v2 = next(v for v in outcome.vehicles if v.sysid == 2)
    assert v2.role == "pilot", v2
    assert any("LOITER, not commanded by the GCS" in f for f in v2.failsafes), v2.failsafes
    assert truth[1]["mode"] == "LOITER" and truth[1]["armed"], truth[1]
    others = [v for v in outcome.vehicles if v.sysid != 2]
    assert all(v.role == "down" and v.landed == "on_ground" for v in others), others
    (run,) = read_metrics(tmp_path)["runs"]
    (counts,) = run["forward"]
    assert counts["url"] == f"udpout:127.0.0.1:{station_port}"
    assert counts["frames_in"] >= 1 and counts["frames_out"] > 0, counts
    assert counts["rejected_in"] == 0 and counts["dropped_out"] == 0, counts
