"""The router and vehicle links over real loopback sockets against tiny pymavlink vehicles."""

from __future__ import annotations

import asyncio
import contextlib
import os
import tty
from collections.abc import AsyncIterator

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from bee_gcs.errors import CommandRejectedError, CommandTimeoutError, ConnectionUrlError
from bee_gcs.link.router import Router, RouterParams
from bee_gcs.link.transport import parse_url
from bee_gcs.link.vehicle import CommandParams
from bee_gcs.model import Autopilot, GlobalSetpoint, MissionClock
from tests.link.fakes import FakeVehicle, open_fake

FAST = CommandParams(timeout_s=0.2, retries=2)


@pytest.fixture
async def router() -> AsyncIterator[Router]:
    r = Router(
        RouterParams(sysids=(1, 2), command=FAST, setpoint_hz=50.0, heartbeat_hz=20.0),
        clock=MissionClock(),
    )
    async with r.open(["udpin:127.0.0.1:0"]):
        task = asyncio.create_task(r.run(), name="test.router")
        yield r
        task.cancel()
        with pytest.raises(asyncio.CancelledError):
            await task


@pytest.fixture
async def fakes() -> AsyncIterator[list[FakeVehicle]]:
    made: list[FakeVehicle] = []
    yield made
    for fake in made:
        assert fake.transport is not None
        fake.transport.close()


async def _fake(made: list[FakeVehicle], router: Router, sysid: int, **kw: object) -> FakeVehicle:
    fake = await open_fake(sysid, _gcs_address(router), **kw)
    made.append(fake)
    return fake


def _gcs_address(router: Router) -> tuple[str, int]:
    address = router.ports[0].local_address
    assert address is not None
    return address


async def _joined(router: Router, fake: FakeVehicle) -> None:
    fake.heartbeat()
    async with asyncio.timeout(2):
        while fake.sysid not in router.vehicles:
            router.new_vehicle.clear()
            await router.new_vehicle.wait()


async def test_vehicles_routed_answered_unicast_and_strangers_ignored(
    router: Router, fakes: list[FakeVehicle]
) -> None:
    one, two, stranger = [await _fake(fakes, router, s) for s in (1, 2, 9)]
    await _joined(router, one)
    await _joined(router, two)
    stranger.heartbeat()
    router.vehicles[1].setpoint = GlobalSetpoint(-3.0, -62.0, 30.0)
    async with asyncio.timeout(2):
        await one.until(lambda r: any(m.get_type() == "SET_POSITION_TARGET_GLOBAL_INT" for m in r))
        await two.until(lambda r: any(m.get_type() == "HEARTBEAT" for m in r))
    # GCS heartbeats reach every vehicle; setpoints only the one they are for.
    assert not [m for m in two.received if m.get_type() == "SET_POSITION_TARGET_GLOBAL_INT"]
    assert not stranger.received
    assert router.ignored_sysids[9] == 1 and 9 not in router.vehicles
    assert router.vehicles[1].state.autopilot is Autopilot.ARDUPILOT


async def test_command_retries_with_confirmation_then_accepted(
    router: Router, fakes: list[FakeVehicle]
) -> None:
    fake = await _fake(fakes, router, 1)
    await _joined(router, fake)
    answers = iter([[], [mavlink.MAV_RESULT_IN_PROGRESS], [mavlink.MAV_RESULT_ACCEPTED]])
    fake.on_command = lambda m: next(answers)
    link = router.vehicles[1]
    # the first try is ignored, the second says IN_PROGRESS and never finishes, the third is ACKed
    await link.command(mavlink.MAV_CMD_NAV_TAKEOFF, param7=30.0)
    sent = fake.commands(mavlink.MAV_CMD_NAV_TAKEOFF)
    assert [m.confirmation for m in sent] == [0, 1, 2]


async def test_in_progress_extends_the_wait(router: Router, fakes: list[FakeVehicle]) -> None:
    fake = await _fake(fakes, router, 1)
    await _joined(router, fake)
    link = router.vehicles[1]

    def slow(m: object) -> list[int]:
        async def later() -> None:
            for _ in range(3):  # 3 x 0.15 s of IN_PROGRESS: longer than one 0.2 s timeout
                await asyncio.sleep(0.15)
                fake.send(mavlink.MAVLink_command_ack_message(22, 5, 0, 0, 255, 190))
            fake.send(mavlink.MAVLink_command_ack_message(22, 0, 0, 0, 255, 190))

        tasks.append(asyncio.create_task(later(), name="test.ack-later"))
        return [mavlink.MAV_RESULT_IN_PROGRESS]

    tasks: list[asyncio.Task[None]] = []
    fake.on_command = slow
    await link.command(mavlink.MAV_CMD_NAV_TAKEOFF, param7=30.0)
    assert len(fake.commands(mavlink.MAV_CMD_NAV_TAKEOFF)) == 1
    await asyncio.gather(*tasks)


async def test_rejection_and_timeout_are_specific_errors(
    router: Router, fakes: list[FakeVehicle]
) -> None:
    fake = await _fake(fakes, router, 1)
    await _joined(router, fake)
    link = router.vehicles[1]
    fake.on_command = lambda m: [mavlink.MAV_RESULT_TEMPORARILY_REJECTED]
    with pytest.raises(CommandRejectedError) as rejected:
        await link.arm()
    assert rejected.value.result == "TEMPORARILY_REJECTED" and rejected.value.vehicle_id == 1
    fake.on_command = lambda m: []
    with pytest.raises(CommandTimeoutError):
        await link.command(mavlink.MAV_CMD_NAV_LAND)
    assert len(fake.commands(mavlink.MAV_CMD_NAV_LAND)) == FAST.retries + 1


async def test_mode_and_arming_confirmed_from_heartbeat(
    router: Router, fakes: list[FakeVehicle]
) -> None:
    fake = await _fake(fakes, router, 1)
    await _joined(router, fake)
    link = router.vehicles[1]

    async def beat() -> None:
        while True:
            await asyncio.sleep(0.05)
            fake.heartbeat()

    task = asyncio.create_task(beat(), name="test.heartbeat")
    await link.set_mode("GUIDED")
    assert link.state.mode == "GUIDED"
    await link.arm()
    assert link.state.armed
    # A vehicle that ACKs a mode but never shows it: not confirmed.
    fake.on_command = lambda m: [mavlink.MAV_RESULT_ACCEPTED] if m.param2 != 6 else []
    with pytest.raises(CommandTimeoutError):
        await link.set_mode("RTL", params=CommandParams(timeout_s=0.1, retries=0))
    task.cancel()


async def test_px4_mode_numbers(router: Router, fakes: list[FakeVehicle]) -> None:
    fake = await _fake(fakes, router, 2, autopilot=mavlink.MAV_AUTOPILOT_PX4)
    await _joined(router, fake)
    link = router.vehicles[2]
    assert link.state.autopilot is Autopilot.PX4
    fake.on_command = lambda m: []
    with pytest.raises(CommandTimeoutError):
        await link.set_mode("OFFBOARD", params=CommandParams(timeout_s=0.05, retries=0))
    (sent,) = fake.commands(mavlink.MAV_CMD_DO_SET_MODE)
    assert (sent.param1, sent.param2, sent.param3) == (1.0, 6.0, 0.0)


async def test_tcp_client_reconnects() -> None:
    connections: list[asyncio.StreamWriter] = []
    heard = asyncio.Event()
    reconnected = asyncio.Event()

    async def serve(reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        connections.append(writer)
        if len(connections) == 2:
            reconnected.set()
        fake = FakeVehicle(1)
        fake.mav.send(mavlink.MAVLink_heartbeat_message(2, 3, 0, 4, 4, 3))
        writer.write(fake._out.frame)
        data = await reader.read(4096)
        if data:
            heard.set()
        if len(connections) == 1:
            writer.close()

    server = await asyncio.start_server(serve, "127.0.0.1", 0)
    port = server.sockets[0].getsockname()[1]
    r = Router(RouterParams(max_vehicles=1), clock=MissionClock(speedup=5.0))
    async with r.open([f"tcp:127.0.0.1:{port}"]):
        task = asyncio.create_task(r.run(), name="test.router")
        async with asyncio.timeout(5):
            await reconnected.wait()
            await heard.wait()
        task.cancel()
        with pytest.raises(asyncio.CancelledError):
            await task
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
    master, slave = os.openpty()
    tty.setraw(master)
    tty.setraw(slave)
    os.set_blocking(master, False)
    r = Router(RouterParams(max_vehicles=1, heartbeat_hz=20.0), clock=MissionClock())
    fake = FakeVehicle(1)
    try:
        async with r.open([f"serial:{os.ttyname(slave)}:115200"]):
            task = asyncio.create_task(r.run(), name="test.router")
            heard = bytearray()
            async with asyncio.timeout(5):
                while 1 not in r.vehicles or not heard:
                    fake.mav.send(mavlink.MAVLink_heartbeat_message(2, 3, 0, 4, 4, 3))
                    os.write(master, fake._out.frame)
                    await asyncio.sleep(0.05)
                    with contextlib.suppress(BlockingIOError):
                        heard += os.read(master, 4096)
            task.cancel()
            with pytest.raises(asyncio.CancelledError):
                await task
    finally:
        os.close(master)
        os.close(slave)
    assert r.vehicles[1].state.mode == "GUIDED"
    gcs = [m.get_type() for m in fake.mav.parse_buffer(bytes(heard)) or []]
    assert "HEARTBEAT" in gcs  # the GCS heartbeat went out on the serial line
