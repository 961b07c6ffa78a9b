"""A tiny in-test MAVLink vehicle (pymavlink as the third-party peer) over any transport.

Over `link/memory.py` for the router's logic, over a real UDP socket where the
wire matters. Waits are on conditions with deadlines, never fixed sleeps.
"""

from __future__ import annotations

import asyncio
import contextlib
import itertools
from collections.abc import AsyncIterator, Callable
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from bee_gcs.link.memory import MemoryNetwork
from bee_gcs.link.router import Router
from bee_gcs.link.transport import Address, Transport, open_transport

DEADLINE_S = 5.0


class _Out:
    def __init__(self) -> None:
        self.frame = b""

    def write(self, b: bytes) -> None:
        self.frame = bytes(b)


class FakeVehicle:
    """Answers COMMAND_LONG through `on_command(msg) -> list of results` (empty: stay silent).

    A mode or arming change it accepts shows in a HEARTBEAT sent at once (a real
    autopilot shows it in its next one), so tests need no heartbeat loop.
    """

    def __init__(
        self,
        sysid: int,
        transport: Transport,
        *,
        autopilot: int = mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
        mavlink1: bool = False,
    ) -> None:
        self.sysid = sysid
        self.autopilot = autopilot
        self.transport = transport
        self.mavlink1 = mavlink1
        self._out = _Out()
        self.mav = mavlink.MAVLink(self._out, srcSystem=sysid, srcComponent=1)
        self.mav.robust_parsing = True
        self.custom_mode = 0
        self.armed = False
        self.received: list[Any] = []
        self.on_command: Callable[[Any], list[int]] = lambda m: [mavlink.MAV_RESULT_ACCEPTED]
        self.show_mode: Callable[[Any], bool] = lambda m: True
        self._arrived = asyncio.Event()
        transport.attach(self._receive)

    def _receive(self, transport: Transport, address: Address, data: bytes) -> None:
        self._arrived.set()
        for m in self.mav.parse_buffer(data) or []:
            self.received.append(m)
            if m.get_type() != "COMMAND_LONG":
                continue
            results = self.on_command(m)
            if results[-1:] == [mavlink.MAV_RESULT_ACCEPTED] and self.show_mode(m):
                if m.command == mavlink.MAV_CMD_DO_SET_MODE:
                    self.custom_mode = int(m.param2)
                if m.command == mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
                    self.armed = m.param1 == 1
            for result in results:
                self.send(mavlink.MAVLink_command_ack_message(m.command, result, 0, 0, 255, 190))
            if results[-1:] == [mavlink.MAV_RESULT_ACCEPTED]:
                self.heartbeat()

    def frame(self, msg: Any) -> bytes:
        self.mav.send(msg, force_mavlink1=self.mavlink1)
        return self._out.frame

    def send(self, msg: Any) -> None:
        (address,) = self.transport.initial_addresses
        self.transport.send(self.frame(msg), address)

    def heartbeat(self) -> None:
        base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (
            mavlink.MAV_MODE_FLAG_SAFETY_ARMED if self.armed else 0
        )
        self.send(
            mavlink.MAVLink_heartbeat_message(
                mavlink.MAV_TYPE_QUADROTOR, self.autopilot, base, self.custom_mode, 4, 3
            )
        )

    async def until(self, predicate: Callable[[list[Any]], bool]) -> None:
        """Wait until `predicate(received)` holds (checked on every chunk), within the deadline."""
        async with asyncio.timeout(DEADLINE_S):
            while not predicate(self.received):
                self._arrived.clear()
                await self._arrived.wait()

    def of_type(self, name: str) -> list[Any]:
        return [m for m in self.received if m.get_type() == name]

    def commands(self, command: int) -> list[Any]:
        return [m for m in self.of_type("COMMAND_LONG") if m.command == command]


def heartbeat_bytes(sysid: int, *, custom_mode: int = 4) -> bytes:
    """One ArduCopter HEARTBEAT frame (GUIDED by default) from `sysid`."""
    out = _Out()
    mavlink.MAVLink(out, srcSystem=sysid, srcComponent=1).send(
        mavlink.MAVLink_heartbeat_message(2, 3, 0, custom_mode, 4, 3)
    )
    return out.frame


class Wire:
    """A GCS transport and the vehicles talking to it, in memory or over loopback UDP."""

    def __init__(self, kind: str, stack: contextlib.AsyncExitStack) -> None:
        self.kind = kind
        self._stack = stack
        self._network = MemoryNetwork()
        self.gcs: Transport

    async def open_gcs(self) -> Transport:
        """A GCS-side transport (the first one is `gcs`): one more connection each call."""
        if self.kind == "memory":
            gcs: Transport = self._network.endpoint(f"memory:gcs{next(_names)}")
        else:
            gcs = await self._stack.enter_async_context(open_transport("udpin:127.0.0.1:0"))
        if not hasattr(self, "gcs"):
            self.gcs = gcs
        return gcs

    async def source(self, gcs: Transport | None = None) -> Transport:
        """A new vehicle-side transport that talks to `gcs` (a new address each time)."""
        gcs = gcs or self.gcs
        if self.kind == "memory":
            return self._network.endpoint(f"memory:vehicle{next(_names)}", initial=(gcs.url,))
        local = gcs.local_address
        assert local is not None
        return await self._stack.enter_async_context(
            open_transport(f"udpout:{local[0]}:{local[1]}")
        )

    async def vehicle(self, sysid: int, *, gcs: Transport | None = None, **kw: Any) -> FakeVehicle:
        return FakeVehicle(sysid, await self.source(gcs), **kw)


_names = itertools.count(1)


@contextlib.asynccontextmanager
async def open_wire(kind: str) -> AsyncIterator[Wire]:
    """`memory` (link/memory.py) or `udp` (real loopback sockets)."""
    async with contextlib.AsyncExitStack() as stack:
        wire = Wire(kind, stack)
        await wire.open_gcs()
        yield wire


@contextlib.asynccontextmanager
async def running(router: Router) -> AsyncIterator[Router]:
    """`router.run()` as a task for the block, cancelled after it."""
    task = asyncio.create_task(router.run(), name="test.router")
    try:
        yield router
    finally:
        task.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            await task


async def heard(router: Router, *vehicle_ids: int) -> None:
    """Until every one of `vehicle_ids` has joined the router, within the deadline."""
    async with asyncio.timeout(DEADLINE_S):
        while not set(vehicle_ids) <= set(router.vehicles):
            router.new_vehicle.clear()
            await router.new_vehicle.wait()


async def joined(router: Router, fake: FakeVehicle) -> None:
    fake.heartbeat()
    await heard(router, fake.sysid)
