"""Byte transports for MAVLink: the `Transport` seam and udpin, udpout, tcp, serial.

URLs follow pymavlink/MAVProxy: `udpin:0.0.0.0:14550`, `udpout:127.0.0.1:14550`,
`tcp:127.0.0.1:5760`, `serial:/dev/ttyUSB0:57600`. A transport hands every chunk
it receives to the receiver attached to it, `on_receive(transport, address,
data)`, with the address it came from, and sends to an address: one socket can
carry many vehicles, each answered where its packets came from. Whoever builds
a router opens its transports (`open_transport`) and gives them to it; tests
give it in-memory ones (`link/memory.py`).
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import socket
from collections.abc import AsyncIterator, Callable, Hashable, Iterable
from dataclasses import dataclass
from typing import Protocol

import serial_asyncio_fast

from bee_gcs.errors import ConnectionUrlError, LinkError

log = logging.getLogger(__name__)

Address = Hashable
OnReceive = Callable[["Transport", Address, bytes], None]

_RETRY_S = 1.0
_READ_CHUNK = 65536
_UDP_BUFFER_BYTES = 4 << 20


@dataclass(frozen=True)
class Endpoint:
    """A parsed connection URL."""

    scheme: str  # udpin | udpout | tcp | serial
    host: str = ""
    port: int = 0
    device: str = ""
    baud: int = 57600


def parse_url(url: str) -> Endpoint:
    """`udpin:HOST:PORT`, `udpout:HOST:PORT`, `tcp:HOST:PORT` or `serial:DEVICE[:BAUD]`."""
    scheme, sep, rest = url.partition(":")
    if not sep or not rest:
        raise ConnectionUrlError(
            url, "expected udpin:HOST:PORT, udpout:HOST:PORT, tcp:HOST:PORT or serial:DEVICE[:BAUD]"
        )
    if scheme == "serial":
        device, _, baud = (
            rest.rpartition(":") if rest.rpartition(":")[2].isdigit() else (rest, "", "")
        )
        return Endpoint("serial", device=device, baud=int(baud) if baud else 57600)
    if scheme not in ("udpin", "udpout", "tcp", "udp"):
        raise ConnectionUrlError(url, f"unknown scheme {scheme!r} (udpin, udpout, tcp, serial)")
    host, _, port = rest.rpartition(":")
    if not host or not port.isdigit() or not 0 <= int(port) <= 65535:
        raise ConnectionUrlError(url, "expected HOST:PORT with a port 0..65535")
    return Endpoint("udpin" if scheme == "udp" else scheme, host=host, port=int(port))


class Transport(Protocol):
    """One open connection. `send` never blocks: a frame that cannot go now is dropped."""

    url: str
    frames_dropped: int  # outbound frames that could not be sent

    @property
    def initial_addresses(self) -> tuple[Address, ...]:
        """Where to send before anything was heard (udpout's remote, a stream's far end)."""

    @property
    def local_address(self) -> tuple[str, int] | None:
        """The bound (host, port) of a socket; None for others."""

    def attach(self, on_receive: OnReceive) -> None:
        """Deliver every chunk received from now on to `on_receive` (before: discarded)."""

    def send(self, data: bytes, address: Address) -> None:
        """Send one chunk to `address`, or drop it (and count it) if it cannot go now."""

    async def run(self) -> None:
        """Keep the connection alive (reconnect a stream) until cancelled."""


def discard(transport: Transport, address: Address, data: bytes) -> None:
    """The receiver of a transport nobody has attached to yet."""


class Port:
    """The shared part of the OS transports below (a `Transport`)."""

    def __init__(self, url: str) -> None:
        self.url = url
        self._on_receive: OnReceive = discard
        self.frames_dropped = 0

    def attach(self, on_receive: OnReceive) -> None:
        self._on_receive = on_receive

    @property
    def initial_addresses(self) -> tuple[Address, ...]:
        """Where to send before anything was heard (udpout's remote, a stream's far end)."""
        return ()

    @property
    def local_address(self) -> tuple[str, int] | None:
        return None

    def send(self, data: bytes, address: Address) -> None:
        raise NotImplementedError

    async def run(self) -> None:
        await asyncio.Event().wait()

    def close(self) -> None:
        """Release the OS resources."""


class _Datagrams(asyncio.DatagramProtocol):
    def __init__(self, port: UdpPort) -> None:
        self._port = port

    def datagram_received(self, data: bytes, addr: tuple[str, int]) -> None:
        self._port.deliver(addr, data)

    def error_received(self, exc: Exception) -> None:
        # ICMP port unreachable from a peer that went away: not fatal to the port.
        log.debug("%s: %s", self._port.url, exc)


class UdpPort(Port):
    """udpin (bound, learns its peers) or udpout (an ephemeral socket that talks to one address)."""

    def __init__(self, url: str, remote: tuple[str, int] | None) -> None:
        super().__init__(url)
        self._remote = remote
        self._transport: asyncio.DatagramTransport | None = None

    async def open(self, local: tuple[str, int]) -> None:
        loop = asyncio.get_running_loop()
        try:
            transport, _ = await loop.create_datagram_endpoint(
                lambda: _Datagrams(self), local_addr=local
            )
        except OSError as exc:
            raise LinkError(f"{self.url}: cannot bind {local[0]}:{local[1]}: {exc}") from exc
        self._transport = transport
        sock = transport.get_extra_info("socket")
        if sock is not None:
            # A swarm's telemetry arrives in bursts: room for them while the loop is busy.
            with contextlib.suppress(OSError):
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, _UDP_BUFFER_BYTES)

    def deliver(self, addr: Address, data: bytes) -> None:
        self._on_receive(self, addr, data)

    @property
    def initial_addresses(self) -> tuple[Address, ...]:
        return () if self._remote is None else (self._remote,)

    @property
    def local_address(self) -> tuple[str, int] | None:
        if self._transport is None:
            return None
        host, port = self._transport.get_extra_info("sockname")[:2]
        return str(host), int(port)

    def send(self, data: bytes, address: Address) -> None:
        if self._transport is None or self._transport.is_closing():
            self.frames_dropped += 1
            return
        self._transport.sendto(data, address)  # type: ignore[arg-type]

    def close(self) -> None:
        if self._transport is not None:
            self._transport.close()


class StreamPort(Port):
    """A byte stream (TCP client, serial) with one peer; TCP reconnects when it drops."""

    def __init__(self, url: str, endpoint: Endpoint) -> None:
        super().__init__(url)
        self._endpoint = endpoint
        self._writer: asyncio.StreamWriter | None = None
        self.connected = asyncio.Event()

    @property
    def initial_addresses(self) -> tuple[Address, ...]:
        return (self.url,)

    def send(self, data: bytes, address: Address) -> None:
        writer = self._writer
        # A stalled peer must not grow our buffer without bound: drop instead.
        if (
            writer is None
            or writer.is_closing()
            or writer.transport.get_write_buffer_size() > 1 << 20
        ):
            self.frames_dropped += 1
            return
        writer.write(data)

    async def _open(self) -> tuple[asyncio.StreamReader, asyncio.StreamWriter]:
        ep = self._endpoint
        if ep.scheme == "tcp":
            return await asyncio.open_connection(ep.host, ep.port)
        return await serial_asyncio_fast.open_serial_connection(url=ep.device, baudrate=ep.baud)

    async def run(self) -> None:
        """Connect, read, and on loss reconnect every second (a radio's USB may come back).

        Only a serial device that cannot be opened at all is an error: a wrong path.
        """
        ever_connected = False
        while True:
            try:
                reader, writer = await self._open()
            except OSError as exc:  # serial.SerialException is an OSError too
                if self._endpoint.scheme != "tcp" and not ever_connected:
                    raise LinkError(f"{self.url}: {exc}") from exc
                log.debug("%s: connect failed (%s); retrying", self.url, exc)
                await asyncio.sleep(_RETRY_S)
                continue
            log.info("%s: connected", self.url)
            ever_connected = True
            self._writer = writer
            self.connected.set()
            try:
                while data := await reader.read(_READ_CHUNK):
                    self._on_receive(self, self.url, data)
            except OSError as exc:
                log.warning("%s: %s", self.url, exc)
            finally:
                self._writer = None
                self.connected.clear()
                writer.close()
            log.warning("%s: connection lost; reconnecting", self.url)
            await asyncio.sleep(_RETRY_S)

    def close(self) -> None:
        if self._writer is not None:
            self._writer.close()


@contextlib.asynccontextmanager
async def open_transport(url: str) -> AsyncIterator[Transport]:
    """Open the transport a URL names. UDP is bound on entry; streams connect in `run()`."""
    endpoint = parse_url(url)
    port: Port
    if endpoint.scheme == "udpin":
        udp = UdpPort(url, remote=None)
        await udp.open((endpoint.host, endpoint.port))
        port = udp
    elif endpoint.scheme == "udpout":
        udp = UdpPort(url, remote=(endpoint.host, endpoint.port))
        await udp.open(("0.0.0.0", 0))
        port = udp
    else:
        port = StreamPort(url, endpoint)
    try:
        yield port
    finally:
        port.close()


@contextlib.asynccontextmanager
async def open_transports(urls: Iterable[str]) -> AsyncIterator[list[Transport]]:
    """Open every URL's transport (all or none); close them on exit."""
    async with contextlib.AsyncExitStack() as stack:
        yield [await stack.enter_async_context(open_transport(url)) for url in urls]
