"""A second ground station through the router (`fly --forward`), signing on, real UDP.

What the vehicles send reaches the station byte for byte; what the station sends
reaches the vehicle it targets byte for byte, but only signed with the mission's
key and only in its own name; the GCS's own frames never go out as a vehicle's.
"""

from __future__ import annotations

import asyncio
import contextlib
from collections.abc import Callable

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from bee_gcs.link.codec import Codec
from bee_gcs.link.router import Router, RouterParams
from bee_gcs.link.transport import Address, Transport, open_transport
from bee_gcs.model import MissionClock
from tests.link.fakes import DEADLINE_S, heard, running

KEY = bytes(range(32))
_COPTER = {"mav_type": mavlink.MAV_TYPE_QUADROTOR, "autopilot": mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA}


class Ear:
    """Every chunk a transport receives, and where from."""

    def __init__(self, transport: Transport) -> None:
        self.chunks: list[tuple[Address, bytes]] = []
        self._arrived = asyncio.Event()
        transport.attach(self._receive)

    def _receive(self, transport: Transport, address: Address, data: bytes) -> None:
        self.chunks.append((address, data))
        self._arrived.set()

    async def until(self, done: Callable[[list[bytes]], bool]) -> None:
        async with asyncio.timeout(DEADLINE_S):
            while not done([data for _, data in self.chunks]):
                self._arrived.clear()
                await self._arrived.wait()


def _set_mode(codec: Codec, sysid: int) -> bytes:
    return codec.command_long(
        target_system=sysid,
        target_component=1,
        command=mavlink.MAV_CMD_DO_SET_MODE,
        param1=1,
        param2=5,
    )


async def test_forward_copies_frames_both_ways_and_drops_what_is_not_the_stations() -> None:
    async with contextlib.AsyncExitStack() as stack:
        gcs = await stack.enter_async_context(open_transport("udpin:127.0.0.1:0"))
        station = await stack.enter_async_context(open_transport("udpin:127.0.0.1:0"))
        host, port = station.local_address or ("", 0)
        gcs_host, gcs_port = gcs.local_address or ("", 0)
        vehicles = [
            await stack.enter_async_context(open_transport(f"udpout:{gcs_host}:{gcs_port}"))
            for _ in (1, 2)
        ]
        router = Router(
            RouterParams(max_vehicles=2, heartbeat_hz=20.0, signing_key=KEY),
            [gcs],
            clock=MissionClock(),
        )
        router.add_forward(await stack.enter_async_context(open_transport(f"udpout:{host}:{port}")))
        ears = [Ear(v) for v in vehicles]
        heard_by_station = Ear(station)
        signers = [Codec(sysid=s, compid=1, signing_key=KEY) for s in (1, 2)]
        await stack.enter_async_context(running(router))
        # A frame in our name heard on the vehicles' side (an echo): never sent on as theirs.
        vehicles[0].send(
            Codec(sysid=255, signing_key=KEY).heartbeat(), vehicles[0].initial_addresses[0]
        )
        firsts = []
        for vehicle, signer in zip(vehicles, signers, strict=True):
            firsts.append(signer.heartbeat(**_COPTER))
            vehicle.send(firsts[-1], vehicle.initial_addresses[0])
        await heard(router, 1, 2)
        # Each vehicle's own frame, unchanged (its signature too), and none of ours.
        await heard_by_station.until(lambda got: set(firsts) <= set(got))
        assert {data[5] for _, data in heard_by_station.chunks} <= {1, 2}  # v2 header: sysid
        (bee_gcs_address,) = {address for address, _ in heard_by_station.chunks}

        qgc = Codec(sysid=200, compid=190, signing_key=KEY)
        unsigned = _set_mode(Codec(sysid=200, compid=190), 2)
        in_our_name = _set_mode(Codec(sysid=255, compid=190, signing_key=KEY), 2)
        signed = _set_mode(qgc, 2)
        for frame in (unsigned, in_our_name, signed):
            station.send(frame, bee_gcs_address)
        await ears[1].until(lambda got: signed in got)
        assert unsigned not in [d for _, d in ears[1].chunks]
        assert in_our_name not in [d for _, d in ears[1].chunks]
        # Targeted at vehicle 2: vehicle 1 never sees it. A broadcast goes to both.
        broadcast = qgc.command_long(target_system=0, target_component=0, command=512)
        station.send(broadcast, bee_gcs_address)
        await ears[0].until(lambda got: broadcast in got)
        await ears[1].until(lambda got: broadcast in got)
        assert signed not in [d for _, d in ears[0].chunks]
        (forward,) = router.forwards
        counts = forward.counts()
        assert (counts.frames_in, counts.rejected_in, counts.dropped_out) == (2, 2, 0), counts
        assert counts.frames_out >= 2


async def test_a_station_that_cannot_keep_up_loses_frames_counted() -> None:
    async with contextlib.AsyncExitStack() as stack:
        gcs = await stack.enter_async_context(open_transport("udpin:127.0.0.1:0"))
        router = Router(RouterParams(max_vehicles=1), [gcs], clock=MissionClock())
        router.add_forward(await stack.enter_async_context(open_transport("udpout:127.0.0.1:9")))
        (forward,) = router.forwards
        # Its task not running yet: the queue fills and the rest are counted, not kept.
        for _ in range(5000):
            forward.offer(b"x")
        assert forward.dropped_out == 5000 - 4096
