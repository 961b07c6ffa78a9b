"""The asyncio protocols that hand a vehicle's bytes to the fleet, and address parsing."""

from __future__ import annotations

import asyncio
import logging
from typing import Protocol

from sitl_stub.link import Link

log = logging.getLogger(__name__)


class Receiver(Protocol):
    """What the protocols need of the fleet."""

    def on_datagram(self, i: int, data: bytes, addr: tuple[str, int]) -> None: ...

    def open_tcp_link(self, i: int, transport: asyncio.Transport) -> Link: ...

    def on_data(self, i: int, link: Link, data: bytes) -> None: ...

    def close_link(self, i: int, link: Link) -> None: ...


def split_url(url: str) -> tuple[str, str, int]:
    scheme, host, port = url.split(":")
    return scheme, host, int(port)


class UdpProtocol(asyncio.DatagramProtocol):
    def __init__(self, fleet: Receiver, i: int) -> None:
        self.fleet = fleet
        self.i = i

    def datagram_received(self, data: bytes, addr: tuple[str, int]) -> None:
        self.fleet.on_datagram(self.i, data, addr)

    def error_received(self, exc: Exception) -> None:
        # ICMP port unreachable while no GCS listens yet: expected, keep sending.
        log.debug("vehicle index %d: %s", self.i, exc)


class TcpProtocol(asyncio.Protocol):
    def __init__(self, fleet: Receiver, i: int) -> None:
        self.fleet = fleet
        self.i = i
        self.link: Link | None = None

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        assert isinstance(transport, asyncio.Transport)
        self.link = self.fleet.open_tcp_link(self.i, transport)

    def data_received(self, data: bytes) -> None:
        if self.link is not None:
            self.fleet.on_data(self.i, self.link, data)

    def connection_lost(self, exc: Exception | None) -> None:
        if self.link is not None:
            self.fleet.close_link(self.i, self.link)


def socket_host(host: str) -> str:
    return "127.0.0.1" if host == "localhost" else host
