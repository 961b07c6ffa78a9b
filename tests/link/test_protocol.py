"""MAVLink versions, signing hygiene, one retry loop per command, spaced resends, long texts."""

from __future__ import annotations

import asyncio
import contextlib
import itertools
import logging
from collections.abc import AsyncIterator
from typing import Any

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from bee_gcs.errors import CommandTimeoutError
from bee_gcs.link.codec import Codec, FrameKind
from bee_gcs.link.router import Router, RouterParams
from bee_gcs.link.statustext import StatustextChunks
from bee_gcs.link.vehicle import CommandParams
from bee_gcs.model import MissionClock
from tests.link.fakes import DEADLINE_S, Wire, heard, joined, open_wire, running

KEY = bytes(range(32))
_COPTER = {"mav_type": mavlink.MAV_TYPE_QUADROTOR, "autopilot": mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA}


@contextlib.asynccontextmanager
async def _router(wire: Wire, **kw: Any) -> AsyncIterator[Router]:
    params = RouterParams(max_vehicles=4, setpoint_hz=50.0, heartbeat_hz=20.0, **kw)
    async with running(Router(params, [wire.gcs], clock=MissionClock())) as router:
        yield router


def _magic(msgs: list[object]) -> set[int]:
    return {m.get_msgbuf()[0] for m in msgs}  # type: ignore[attr-defined]


async def test_mavlink1_spoken_until_the_vehicle_is_heard_speaking_mavlink2() -> None:
    async with open_wire("udp") as wire, _router(wire) as router:
        fake = await wire.vehicle(1, mavlink1=True)
        await joined(router, fake)
        await router.vehicles[1].set_mode("GUIDED")
        await fake.until(lambda r: len([m for m in r if m.get_type() == "HEARTBEAT"]) >= 2)
        assert _magic(fake.received) == {0xFE}  # heartbeats, the command: all MAVLink 1
        fake.mavlink1 = False
        fake.heartbeat()
        count = len(fake.received)
        await fake.until(lambda r: any(m.get_msgbuf()[0] == 0xFD for m in r[count:]))
        await router.vehicles[1].set_mode("LAND")
        assert _magic(fake.commands(mavlink.MAV_CMD_DO_SET_MODE)[-1:]) == {0xFD}


async def test_with_signing_an_unsigned_mavlink1_sender_is_dropped_and_counted() -> None:
    async with open_wire("udp") as wire, _router(wire, signing_key=KEY) as router:
        fake = await wire.vehicle(1, mavlink1=True)
        fake.heartbeat()
        # A signed vehicle on the same socket, heard after it: the socket keeps the order.
        source = await wire.source()
        (address,) = source.initial_addresses
        source.send(Codec(sysid=2, compid=1, signing_key=KEY).heartbeat(**_COPTER), address)
        async with asyncio.timeout(DEADLINE_S):
            while 2 not in router.vehicles:
                router.new_vehicle.clear()
                await router.new_vehicle.wait()
        assert 1 not in router.vehicles
        assert not router.conflicts and not router.refused_types  # it decided nothing
        (entry,) = router.signing_rejected.sources.values()
        assert entry.frames >= 1 and entry.sysids == {1} and entry.mavlink1
        assert "MAVLink 1 only? signing needs MAVLink 2" in router.signing_rejected.describe()


async def test_a_signed_frame_replayed_from_another_address_is_rejected() -> None:
    async with open_wire("memory") as wire, _router(wire, signing_key=KEY) as router:
        vehicle, stranger = await wire.source(), await wire.source()
        (address,) = vehicle.initial_addresses
        signer = Codec(sysid=1, compid=1, signing_key=KEY)
        captured = signer.heartbeat(**_COPTER)
        vehicle.send(captured, address)
        vehicle.send(signer.heartbeat(**_COPTER), address)
        await heard(router, 1)
        link = router.vehicles[1]
        await link.wait_for(lambda s: s.link.received >= 2, timeout_s=DEADLINE_S)
        stranger.send(captured, address)  # as if caught on the air and sent again
        vehicle.send(signer.heartbeat(**_COPTER), address)  # delivered after it (memory: FIFO)
        await link.wait_for(lambda s: s.link.received >= 3, timeout_s=DEADLINE_S)
        assert not router.conflicts and link.conflict is None
        assert list(router.signing_rejected.counts().values()) == [1]


def test_replayed_signed_frames_are_rejected_and_counted_apart() -> None:
    receiver = Codec(sysid=255, signing_key=KEY)
    sender = Codec(sysid=1, compid=1, signing_key=KEY)
    first, second = sender.heartbeat(), sender.heartbeat()
    assert [f.kind for f in receiver.decode(first + second)] == [FrameKind.MESSAGE] * 2
    assert [f.kind for f in receiver.decode(first)] == [FrameKind.REPLAYED]
    # A forged frame (bad signature) with a future timestamp must not poison the stream.
    forged = bytearray(sender.heartbeat())
    forged[-8] = 0xFF  # timestamp's high bytes
    forged[-1] ^= 0xFF
    assert [f.kind for f in receiver.decode(bytes(forged))] == [FrameKind.BAD_SIGNATURE]
    assert [f.kind for f in receiver.decode(sender.heartbeat())] == [FrameKind.MESSAGE]


async def test_replays_are_counted_on_the_vehicle() -> None:
    async with open_wire("memory") as wire, _router(wire, signing_key=KEY) as router:
        source = await wire.source()
        signer = Codec(sysid=1, compid=1, signing_key=KEY)
        beat = signer.heartbeat(**_COPTER)
        (address,) = source.initial_addresses
        source.send(beat, address)
        async with asyncio.timeout(DEADLINE_S):
            while 1 not in router.vehicles:
                router.new_vehicle.clear()
                await router.new_vehicle.wait()
        link = router.vehicles[1]
        source.send(beat, address)
        source.send(signer.heartbeat(**_COPTER), address)
        async with asyncio.timeout(DEADLINE_S):
            while link.state.link.received < 2:
                await link.wait_for(lambda s: s.link.received >= 2, timeout_s=DEADLINE_S)
        assert link.state.link.replayed == 1


def test_the_key_is_never_shown() -> None:
    params = RouterParams(signing_key=KEY)
    codec = Codec(sysid=255, signing_key=KEY)
    for text in (repr(params), str(params), repr(codec)):
        assert KEY.hex() not in text and repr(KEY) not in text and "secret" not in text


async def test_link_ids_differ_per_connection() -> None:
    async with open_wire("memory") as wire:
        other = await wire.open_gcs()
        router = Router(RouterParams(signing_key=KEY), [wire.gcs, other], clock=MissionClock())
        frames = []
        for transport in router.transports:
            (peer,) = [p for p in [router._peer(transport, "memory:x")]]
            frames.append(peer.codec.heartbeat())
        assert frames[0][-13] == 0 and frames[1][-13] == 1  # the signature's link id


async def test_set_mode_is_one_retry_loop_and_says_how_long_it_tried() -> None:
    async with open_wire("memory") as wire, _router(wire) as router:
        fake = await wire.vehicle(1)
        await joined(router, fake)
        fake.show_mode = lambda m: False  # ACCEPTED, never shown
        params = CommandParams(timeout_s=0.1, retries=2)
        with pytest.raises(CommandTimeoutError) as timeout:
            await router.vehicles[1].set_mode("RTL", params=params)
        assert len(fake.commands(mavlink.MAV_CMD_DO_SET_MODE)) == 3
        assert [m.confirmation for m in fake.commands(mavlink.MAV_CMD_DO_SET_MODE)] == [0, 1, 2]
        # Three tries of ACK and a confirming HEARTBEAT: each at least the 2 s HEARTBEAT allowance.
        assert timeout.value.tries == 3 and timeout.value.timeout_s >= 6.0
        assert "sent 3 times" in str(timeout.value)


async def test_unconfirmed_mode_resends_are_spaced_across_ticks() -> None:
    clock = MissionClock(speedup=10.0)
    sent_at: list[float] = []  # mission time of each DO_SET_MODE as the router sends it
    parser = mavlink.MAVLink(None)
    async with open_wire("memory") as wire:
        send = wire.gcs.send

        def timed_send(data: bytes, address: Any) -> None:
            for m in parser.parse_buffer(data) or []:
                if m.get_type() == "COMMAND_LONG" and m.command == mavlink.MAV_CMD_DO_SET_MODE:
                    sent_at.append(clock.now_s())
            send(data, address)

        # Timed where it leaves, not where the test notices: a loaded machine delays the latter.
        wire.gcs.send = timed_send  # type: ignore[method-assign]
        router = Router(RouterParams(setpoint_hz=50.0), [wire.gcs], clock=clock)
        async with running(router):
            fake = await wire.vehicle(1)
            await joined(router, fake)
            router.vehicles[1].send_mode_unconfirmed("RTL", times=3)
            await fake.until(lambda r: len(fake.commands(mavlink.MAV_CMD_DO_SET_MODE)) >= 3)
    assert len(sent_at) == 3
    gaps = [b - a for a, b in itertools.pairwise(sent_at)]
    assert all(g >= 0.49 for g in gaps), gaps  # 0.5 mission seconds apart, not one burst
    assert not router.vehicles[1].resends


def test_statustext_chunks_reassembled() -> None:
    chunks = StatustextChunks()
    long = "Preflight Fail: ekf2 missing data, check sensors, then reboot the vehicle)"
    parts = [long[:50], long[50:]]
    assert chunks.add(parts[0], severity=3, msg_id=7, chunk_seq=0, now_s=0.0) == []
    assert chunks.add(parts[1], severity=3, msg_id=7, chunk_seq=1, now_s=0.1) == [(3, long)]
    assert chunks.add("short", severity=6, msg_id=0, chunk_seq=0, now_s=0.2) == [(6, "short")]
    # A message whose last chunk never comes is shown with what came, marked, once stale.
    assert chunks.add("x" * 50, severity=4, msg_id=8, chunk_seq=0, now_s=1.0) == []
    assert chunks.add("y" * 20, severity=4, msg_id=9, chunk_seq=1, now_s=5.0) == [
        (4, "x" * 50),
        (4, "…" + "y" * 20),
    ]


async def test_px4_long_statustext_logged_whole(caplog: pytest.LogCaptureFixture) -> None:
    async with open_wire("udp") as wire, _router(wire) as router:
        fake = await wire.vehicle(1, autopilot=mavlink.MAV_AUTOPILOT_PX4)
        await joined(router, fake)
        long = "Arming denied: Resolve system health failures first, then arm again (ok)"
        with caplog.at_level(logging.INFO, logger="bee_gcs.link.vehicle"):
            for seq, start in enumerate(range(0, len(long), 50)):
                text = long[start : start + 50].encode()
                fake.send(mavlink.MAVLink_statustext_message(4, text, id=42, chunk_seq=seq))
            link = router.vehicles[1]
            async with asyncio.timeout(DEADLINE_S):
                while not link.statustexts:
                    await link.wait_for(lambda s: bool(link.statustexts), timeout_s=DEADLINE_S)
        assert list(link.statustexts) == [long]
        says = [r.getMessage() for r in caplog.records if "says" in r.getMessage()]
        assert says == [f"vehicle 1 says: {long}"]
