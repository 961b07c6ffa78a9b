"""A tiny in-test MAVLink vehicle over a real UDP socket (pymavlink as the third-party peer)."""

from __future__ import annotations

import asyncio
from collections.abc import Callable
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink


class _Out:
    def __init__(self) -> None:
        self.frame = b""

    def write(self, b: bytes) -> None:
        self.frame = bytes(b)


class FakeVehicle(asyncio.DatagramProtocol):
    """Answers COMMAND_LONG through `on_command(msg) -> list of results` (empty: stay silent)."""

    def __init__(self, sysid: int, *, autopilot: int = mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA) -> None:
        self.sysid = sysid
        self.autopilot = autopilot
        self._out = _Out()
        self.mav = mavlink.MAVLink(self._out, srcSystem=sysid, srcComponent=1)
        self.custom_mode = 0
        self.armed = False
        self.received: list[Any] = []
        self.on_command: Callable[[Any], list[int]] = lambda m: [mavlink.MAV_RESULT_ACCEPTED]
        self.transport: asyncio.DatagramTransport | None = None
        self.gcs: tuple[str, int] | None = None
        self._arrived = asyncio.Event()

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self.transport = transport  # type: ignore[assignment]

    def datagram_received(self, data: bytes, addr: tuple[str, int]) -> None:
        self._arrived.set()
        for m in self.mav.parse_buffer(data) or []:
            self.received.append(m)
            if m.get_type() == "COMMAND_LONG":
                if m.command == mavlink.MAV_CMD_DO_SET_MODE:
                    self.custom_mode = int(m.param2)
                if m.command == mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
                    self.armed = m.param1 == 1
                for result in self.on_command(m):
                    self.send(
                        mavlink.MAVLink_command_ack_message(m.command, result, 0, 0, 255, 190), addr
                    )

    def send(self, msg: Any, addr: tuple[str, int] | None = None) -> None:
        self.mav.send(msg)
        assert self.transport is not None
        self.transport.sendto(self._out.frame, addr or self.gcs)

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
        """Wait until `predicate(received)` holds (checked on every datagram)."""
        while not predicate(self.received):
            self._arrived.clear()
            await self._arrived.wait()

    def commands(self, command: int) -> list[Any]:
        return [m for m in self.received if m.get_type() == "COMMAND_LONG" and m.command == command]


async def open_fake(sysid: int, gcs: tuple[str, int], **kw: Any) -> FakeVehicle:
    loop = asyncio.get_running_loop()
    _, fake = await loop.create_datagram_endpoint(
        lambda: FakeVehicle(sysid, **kw), local_addr=("127.0.0.1", 0)
    )
    fake.gcs = gcs
    return fake
