"""A UDP relay between `fly` and the stub that records every frame either side sends.

The stub sends to the relay; the relay sends each stub address's frames on to
`fly` from a socket of its own (so `fly` sees the vehicles' addresses apart, as
without it) and relays `fly`'s answers back. Every frame is decoded here by
pymavlink, independent of the ground station's own tlog: what `fly` sent is
what went on the wire.
"""

from __future__ import annotations

import asyncio
import contextlib
import socket
import time
from collections.abc import AsyncIterator
from dataclasses import dataclass
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sitl_stub.process import free_udp_port

Address = tuple[str, int]


@dataclass(frozen=True)
class Seen:
    """One frame on the wire: when (monotonic s), from which sysid, its message."""

    at_s: float
    to_vehicle: bool  # sent by fly
    msg: Any

    @property
    def kind(self) -> str:
        return str(self.msg.get_type())

    @property
    def target(self) -> int | None:
        return getattr(self.msg, "target_system", None)


def _socket(port: int = 0) -> socket.socket:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", port))
    sock.setblocking(False)
    return sock


class Recorder:
    """Relay between the stub (sending to `stub_port`) and fly (listening on `fly_port`)."""

    def __init__(self) -> None:
        self.fly_port = free_udp_port()
        self._stub_side = _socket()
        self.stub_port = self._stub_side.getsockname()[1]
        self._fly_sides: dict[Address, socket.socket] = {}
        self._parsers: dict[tuple[Address, bool], mavlink.MAVLink] = {}
        self.seen: list[Seen] = []

    def _parse(self, address: Address, to_vehicle: bool, data: bytes) -> None:
        parser = self._parsers.get((address, to_vehicle))
        if parser is None:
            parser = mavlink.MAVLink(None)
            parser.robust_parsing = True
            self._parsers[address, to_vehicle] = parser
        for msg in parser.parse_buffer(data) or ():
            if msg.get_type() != "BAD_DATA":
                self.seen.append(Seen(time.monotonic(), to_vehicle, msg))

    def _from_stub(self) -> None:
        loop = asyncio.get_running_loop()
        while True:
            try:
                data, address = self._stub_side.recvfrom(65536)
            except BlockingIOError:
                return
            self._parse(address, False, data)
            side = self._fly_sides.get(address)
            if side is None:
                side = self._fly_sides[address] = _socket()
                loop.add_reader(side.fileno(), self._from_fly, side, address)
            side.sendto(data, ("127.0.0.1", self.fly_port))

    def _from_fly(self, side: socket.socket, address: Address) -> None:
        while True:
            try:
                data = side.recv(65536)
            except BlockingIOError:
                return
            self._parse(address, True, data)
            self._stub_side.sendto(data, address)

    @contextlib.asynccontextmanager
    async def running(self) -> AsyncIterator[Recorder]:
        loop = asyncio.get_running_loop()
        loop.add_reader(self._stub_side.fileno(), self._from_stub)
        try:
            yield self
        finally:
            for sock in (self._stub_side, *self._fly_sides.values()):
                loop.remove_reader(sock.fileno())
                sock.close()

    def heartbeats_from(self, sysid: int, custom_mode: int) -> list[float]:
        """When the vehicle's autopilot said it was in `custom_mode` (monotonic s)."""
        return [
            s.at_s
            for s in self.seen
            if not s.to_vehicle
            and s.kind == "HEARTBEAT"
            and s.msg.get_srcSystem() == sysid
            and s.msg.get_srcComponent() == 1
            and s.msg.custom_mode == custom_mode
        ]

    def sent_to(self, sysid: int, *, after_s: float) -> list[str]:
        """What fly sent addressed to `sysid` after `after_s`, HEARTBEATs (to all) included."""
        return [
            s.kind
            for s in self.seen
            if s.to_vehicle and s.at_s > after_s and s.target in (None, 0, sysid)
        ]
