"""The in-memory transports behave as UDP does: later delivery, addresses, bounded buffers."""

from __future__ import annotations

import asyncio

from bee_gcs.link.memory import MemoryNetwork, memory_pair
from bee_gcs.link.transport import Address, Transport


async def test_chunks_arrive_later_with_the_senders_address() -> None:
    gcs, vehicle = memory_pair()
    got: list[tuple[Address, bytes]] = []
    arrived = asyncio.Event()

    def receive(transport: Transport, address: Address, data: bytes) -> None:
        got.append((address, data))
        arrived.set()

    gcs.attach(receive)
    vehicle.send(b"abc", vehicle.initial_addresses[0])
    assert got == []  # never delivered inside send
    async with asyncio.timeout(1):
        await arrived.wait()
    assert got == [("memory:vehicle", b"abc")]


async def test_full_buffer_and_unknown_address_drop_and_count() -> None:
    network = MemoryNetwork()
    gcs = network.endpoint("gcs", max_pending=2)
    vehicle = network.endpoint("v", initial=("gcs",))
    for _ in range(3):
        vehicle.send(b"x", "gcs")
    vehicle.send(b"x", "nobody")
    assert gcs.frames_lost == 1 and vehicle.frames_dropped == 1
    gcs.close()
    vehicle.send(b"x", "gcs")
    assert vehicle.frames_dropped == 2
