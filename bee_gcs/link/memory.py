"""In-memory transports: a network of named endpoints that pass chunks to each other.

The test double of `link/transport.py` (httpx's MockTransport, for MAVLink): a
router and in-process vehicles talk over it without sockets, with the same
semantics as UDP. A chunk is delivered on a later turn of the event loop,
never inside `send`; an endpoint's address is its name. Each endpoint holds at
most `max_pending` undelivered chunks and drops (and counts) the rest, as a
full socket buffer would.
"""

from __future__ import annotations

import asyncio
from collections.abc import Hashable

from bee_gcs.errors import LinkError
from bee_gcs.link.transport import Address, OnReceive, discard

_MAX_PENDING = 4096


class MemoryNetwork:
    """Endpoints by name; `send` to a name that is not (or no longer) there is lost."""

    def __init__(self) -> None:
        self._endpoints: dict[Hashable, MemoryTransport] = {}

    def endpoint(
        self,
        name: str,
        *,
        initial: tuple[Address, ...] = (),
        max_pending: int = _MAX_PENDING,
    ) -> MemoryTransport:
        """A new endpoint called `name`; `initial`: where it talks before it hears anyone."""
        if name in self._endpoints:
            raise LinkError(f"endpoint {name!r} exists")
        transport = MemoryTransport(self, name, initial=initial, max_pending=max_pending)
        self._endpoints[name] = transport
        return transport

    def deliver(self, source: MemoryTransport, data: bytes, address: Address) -> bool:
        target = self._endpoints.get(address)
        return target is not None and target.enqueue(source.url, data)

    def remove(self, name: str) -> None:
        self._endpoints.pop(name, None)


class MemoryTransport:
    """One endpoint of a `MemoryNetwork` (a `Transport`)."""

    def __init__(
        self, network: MemoryNetwork, name: str, *, initial: tuple[Address, ...], max_pending: int
    ) -> None:
        self.url = name
        self.frames_dropped = 0
        self.frames_lost = 0  # inbound chunks dropped because too many were pending
        self._network = network
        self._initial = initial
        self._max_pending = max_pending
        self._pending = 0
        self._on_receive: OnReceive = discard
        self._closed = False

    @property
    def initial_addresses(self) -> tuple[Address, ...]:
        return self._initial

    @property
    def local_address(self) -> tuple[str, int] | None:
        return None

    def attach(self, on_receive: OnReceive) -> None:
        self._on_receive = on_receive

    def send(self, data: bytes, address: Address) -> None:
        if self._closed or not self._network.deliver(self, bytes(data), address):
            self.frames_dropped += 1

    def enqueue(self, source: Address, data: bytes) -> bool:
        if self._closed:
            return False
        if self._pending >= self._max_pending:
            self.frames_lost += 1
            return True  # it left the sender; it is lost here, as in a full socket buffer
        self._pending += 1
        asyncio.get_running_loop().call_soon(self._deliver, source, data)
        return True

    def _deliver(self, source: Address, data: bytes) -> None:
        self._pending -= 1
        if not self._closed:
            self._on_receive(self, source, data)

    async def run(self) -> None:
        await asyncio.Event().wait()

    def close(self) -> None:
        self._closed = True
        self._network.remove(self.url)


def memory_pair(
    a: str = "memory:gcs", b: str = "memory:vehicle"
) -> tuple[MemoryTransport, MemoryTransport]:
    """Two endpoints that know each other, like udpin and udpout on loopback."""
    network = MemoryNetwork()
    return network.endpoint(a, initial=(b,)), network.endpoint(b, initial=(a,))
