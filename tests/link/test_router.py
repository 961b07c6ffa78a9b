"""The router and vehicle links against tiny pymavlink vehicles, in memory and on real UDP.

Every router test runs over both wires: `memory` checks the routing logic without
sockets, `udp` that the same holds on loopback sockets.
"""

from __future__ import annotations

import asyncio
import contextlib
import os
import tty
from collections.abc import AsyncIterator

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from bee_gcs.errors import (
    CommandRejectedError,
    CommandTimeoutError,
    ConnectionUrlError,
    LinkError,
    LinkTimeoutError,
)
from bee_gcs.link.router import Router, RouterParams
from bee_gcs.link.transport import open_transport, parse_url
from bee_gcs.link.vehicle import CommandParams
from bee_gcs.model import Autopilot, GlobalSetpoint, MissionClock
from tests.link.fakes import DEADLINE_S, Wire, heartbeat_bytes, joined, running

FAST = CommandParams(timeout_s=0.2, retries=2)


@pytest.fixture
async def router(wire: Wire) -> AsyncIterator[Router]:
    params = RouterParams(sysids=(1, 2), command=FAST, setpoint_hz=50.0, heartbeat_hz=20.0)
    async with running(Router(params, [wire.gcs], clock=MissionClock())) as r:
        yield r


async def test_vehicles_routed_answered_unicast_and_strangers_ignored(
    router: Router, wire: Wire
) -> None:
    one, two, stranger = [await wire.vehicle(s) for s in (1, 2, 9)]
    stranger.heartbeat()  # arrives before vehicle 1's: one socket queues in order
    await joined(router, one)
    await joined(router, two)
    router.vehicles[1].setpoint = GlobalSetpoint(-3.0, -62.0, 30.0)
    await one.until(lambda r: any(m.get_type() == "SET_POSITION_TARGET_GLOBAL_INT" for m in r))
    await two.until(lambda r: any(m.get_type() == "HEARTBEAT" for m in r))
    # GCS heartbeats reach every vehicle; setpoints only the one they are for.
    assert not two.of_type("SET_POSITION_TARGET_GLOBAL_INT")
    assert not stranger.received
    assert router.ignored_sysids[9] == 1 and 9 not in router.vehicles
    assert router.vehicles[1].state.autopilot is Autopilot.ARDUPILOT


async def test_command_retries_with_confirmation_then_accepted(router: Router, wire: Wire) -> None:
    fake = await wire.vehicle(1)
    await joined(router, fake)
    answers = iter([[], [mavlink.MAV_RESULT_IN_PROGRESS], [mavlink.MAV_RESULT_ACCEPTED]])
    fake.on_command = lambda m: next(answers)
    link = router.vehicles[1]
    # the first try is ignored, the second says IN_PROGRESS and never finishes, the third is ACKed
    await link.command(mavlink.MAV_CMD_NAV_TAKEOFF, param7=30.0)
    sent = fake.commands(mavlink.MAV_CMD_NAV_TAKEOFF)
    assert [m.confirmation for m in sent] == [0, 1, 2]


async def test_in_progress_extends_the_wait(router: Router, wire: Wire) -> None:
    fake = await wire.vehicle(1)
    await joined(router, fake)
    link = router.vehicles[1]
    loop = asyncio.get_running_loop()

    def slow(m: object) -> list[int]:
        # 3 x 0.15 s of IN_PROGRESS (longer than one 0.2 s timeout), then ACCEPTED.
        for k in (1, 2, 3):
            loop.call_later(
                0.15 * k, fake.send, mavlink.MAVLink_command_ack_message(22, 5, 0, 0, 255, 190)
            )
        loop.call_later(0.5, fake.send, mavlink.MAVLink_command_ack_message(22, 0, 0, 0, 255, 190))
        return [mavlink.MAV_RESULT_IN_PROGRESS]

    fake.on_command = slow
    await link.command(mavlink.MAV_CMD_NAV_TAKEOFF, param7=30.0)
    assert len(fake.commands(mavlink.MAV_CMD_NAV_TAKEOFF)) == 1


async def test_rejection_and_timeout_are_specific_errors(router: Router, wire: Wire) -> None:
    fake = await wire.vehicle(1)
    await joined(router, fake)
    link = router.vehicles[1]
    fake.on_command = lambda m: [mavlink.MAV_RESULT_TEMPORARILY_REJECTED]
    with pytest.raises(CommandRejectedError) as rejected:
        await link.arm()
    assert rejected.value.result == "TEMPORARILY_REJECTED" and rejected.value.vehicle_id == 1
    fake.on_command = lambda m: []
    with pytest.raises(CommandTimeoutError):
        await link.command(mavlink.MAV_CMD_NAV_LAND)
    assert len(fake.commands(mavlink.MAV_CMD_NAV_LAND)) == FAST.retries + 1


async def test_a_wait_that_times_out_is_a_link_error(router: Router, wire: Wire) -> None:
    fake = await wire.vehicle(1)
    await joined(router, fake)
    with pytest.raises(LinkTimeoutError) as caught:
        await router.vehicles[1].wait_for(lambda s: s.armed, timeout_s=0.05)
    assert isinstance(caught.value, LinkError) and isinstance(caught.value, TimeoutError)
    assert caught.value.vehicle_id == 1


async def test_mode_and_arming_confirmed_from_heartbeat(router: Router, wire: Wire) -> None:
    fake = await wire.vehicle(1)
    await joined(router, fake)
    link = router.vehicles[1]
    await link.set_mode("GUIDED")
    assert link.state.mode == "GUIDED"
    await link.arm()
    assert link.state.armed
    # A vehicle that ACKs a mode but never shows it: not confirmed.
    fake.show_mode = lambda m: m.param2 != 6
    with pytest.raises(CommandTimeoutError):
        await link.set_mode("RTL", params=CommandParams(timeout_s=0.1, retries=0))


async def test_the_vehicles_own_clock_is_recorded_with_its_position(
    router: Router, wire: Wire
) -> None:
    fake = await wire.vehicle(1)
    await joined(router, fake)
    link = router.vehicles[1]
    # Seconds since its boot, near the 32-bit wrap too; 0 is a sender that fills none in.
    for boot_ms, clock_s in ((0xFFFFFF00, 0xFFFFFF00 / 1000.0), (0, None), (5_250, 5.25)):
        fake.send(mavlink.MAVLink_global_position_int_message(boot_ms, 1, 2, 3, 4, 5, 6, 7, 8))
        state = await link.wait_for(
            lambda s, c=clock_s: s.lat_deg is not None and s.vehicle_clock_s == c,
            timeout_s=DEADLINE_S,
        )
        assert state.position_t_s is not None


async def test_px4_mode_numbers(router: Router, wire: Wire) -> None:
    fake = await wire.vehicle(2, autopilot=mavlink.MAV_AUTOPILOT_PX4)
    await joined(router, fake)
    link = router.vehicles[2]
    assert link.state.autopilot is Autopilot.PX4
    fake.on_command = lambda m: []
    with pytest.raises(CommandTimeoutError):
        await link.set_mode("OFFBOARD", params=CommandParams(timeout_s=0.05, retries=0))
    (sent,) = fake.commands(mavlink.MAV_CMD_DO_SET_MODE)
    assert (sent.param1, sent.param2, sent.param3) == (1.0, 6.0, 0.0)


@contextlib.asynccontextmanager
async def _running(url: str, params: RouterParams, clock: MissionClock) -> AsyncIterator[Router]:
    async with (
        open_transport(url) as transport,
        running(Router(params, [transport], clock=clock)) as r,
    ):
        yield r


async def test_tcp_client_reconnects() -> None:
    connections: list[asyncio.StreamWriter] = []
    heard = asyncio.Event()
    reconnected = asyncio.Event()

    async def serve(reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        connections.append(writer)
        if len(connections) == 2:
            reconnected.set()
        writer.write(heartbeat_bytes(1))
        data = await reader.read(4096)
        if data:
            heard.set()
        if len(connections) == 1:
            writer.close()

    server = await asyncio.start_server(serve, "127.0.0.1", 0)
    port = server.sockets[0].getsockname()[1]
    params = RouterParams(max_vehicles=1)
    async with _running(f"tcp:127.0.0.1:{port}", params, MissionClock(speedup=5.0)) as r:
        async with asyncio.timeout(DEADLINE_S):
            await reconnected.wait()
            await heard.wait()
    for writer in connections:
        writer.close()
    server.close()
    await server.wait_closed()
    assert 1 in r.vehicles and r.vehicles[1].state.mode == "GUIDED"


def test_urls() -> None:
    assert parse_url("serial:/dev/ttyUSB0:921600").baud == 921600
    assert parse_url("udpout:127.0.0.1:14550").port == 14550
    with pytest.raises(ConnectionUrlError, match="unknown scheme"):
        parse_url("http:x:1")


async def test_serial_port_over_a_pty() -> None:
    """The vehicle answers each chunk the GCS writes with a HEARTBEAT of its own."""
    master, slave = os.openpty()
    tty.setraw(master)
    tty.setraw(slave)
    os.set_blocking(master, False)
    heard = bytearray()
    wrote = asyncio.Event()

    def readable() -> None:
        with contextlib.suppress(BlockingIOError):
            heard.extend(os.read(master, 4096))
            os.write(master, heartbeat_bytes(1))
            wrote.set()

    loop = asyncio.get_running_loop()
    loop.add_reader(master, readable)
    params = RouterParams(max_vehicles=1, heartbeat_hz=20.0)
    try:
        async with _running(f"serial:{os.ttyname(slave)}:115200", params, MissionClock()) as r:
            async with asyncio.timeout(DEADLINE_S):
                while 1 not in r.vehicles:
                    wrote.clear()
                    await wrote.wait()
    finally:
        loop.remove_reader(master)
        os.close(master)
        os.close(slave)
    assert r.vehicles[1].state.mode == "GUIDED"
    gcs = [m.get_type() for m in mavlink.MAVLink(None).parse_buffer(bytes(heard)) or []]
    assert "HEARTBEAT" in gcs  # the GCS heartbeat went out on the serial line
