"""Strangers on the network in a real flight: the stub as processes, real UDP, and a
stranger's own socket sending what anyone could (pymavlink packs its frames).

With signing on, only validly signed frames decide anything: a stranger's unsigned,
wrongly signed or replayed frames are dropped and counted per source, heard first or
mid-flight. Who may join: never sysid 0 (the broadcast), never a ground station, never
an autopilot of a type the mission does not fly; vehicle ids follow the connections'
order, not which was heard first.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import re
import socket
from collections.abc import AsyncIterator, Callable, Iterator
from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from bee_gcs.errors import MissionFailedError, ParamsError
from bee_gcs.flight import FlightOutcome, FlyOptions, fly
from bee_gcs.mission import LinkSettings, Mission
from sitl_stub.process import Stub, free_udp_port, free_udp_ports, open_stub
from tests.flight.helpers import read_metrics, small_mission
from tests.flight.test_fly import assert_all_down, home_of, wait_surveying

pytestmark = pytest.mark.slow

SPEEDUP = 5.0
_PASSPHRASE = "correct horse battery staple"
_NORTH_DEG_PER_M = 1.0 / 111_320.0
_HEARD_S = 30.0  # wall seconds for the flight to hear a stranger


class Stranger:
    """Someone else's socket on the network, sending to the ground station's port."""

    def __init__(self, port: int) -> None:
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._sock.bind(("127.0.0.1", 0))
        self._to = ("127.0.0.1", port)
        self.port = port  # the ground station's
        self.address = f"127.0.0.1:{self._sock.getsockname()[1]}"
        self._packers: dict[tuple[int, int, bytes | None], mavlink.MAVLink] = {}

    def close(self) -> None:
        self._sock.close()

    def send(self, frame: bytes) -> None:
        with contextlib.suppress(OSError):  # nobody listening yet: as on a real network
            self._sock.sendto(frame, self._to)

    def heartbeat(
        self,
        sysid: int,
        *,
        compid: int = 1,
        mav_type: int = mavlink.MAV_TYPE_QUADROTOR,
        autopilot: int = mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
        mavlink1: bool = False,
        key: bytes | None = None,
    ) -> bytes:
        mav = self._packers.get((sysid, compid, key))
        if mav is None:
            mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
            if key is not None:
                mav.signing.secret_key = key
                mav.signing.sign_outgoing = True
                mav.signing.timestamp = 2**40  # a signature, a timestamp: all but the key
            self._packers[(sysid, compid, key)] = mav
        msg = mavlink.MAVLink_heartbeat_message(
            mav_type, autopilot, 0, 0, mavlink.MAV_STATE_STANDBY, 3
        )
        frame = bytes(msg.pack(mav, force_mavlink1=mavlink1))
        mav.seq = (mav.seq + 1) % 256
        return frame


async def keep_sending(stranger: Stranger, frames: Callable[[], list[bytes]]) -> None:
    """Every 50 ms, until cancelled: a stranger does not stop."""
    while True:
        for frame in frames():
            stranger.send(frame)
        await asyncio.sleep(0.05)


@contextlib.asynccontextmanager
async def speaking(
    stranger: Stranger, frames: Callable[[], list[bytes]]
) -> AsyncIterator[asyncio.Task[None]]:
    task = asyncio.create_task(keep_sending(stranger, frames), name="test.stranger")
    try:
        yield task
    finally:
        task.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            await task
        stranger.close()


@contextlib.contextmanager
def log_mentions(pattern: str) -> Iterator[asyncio.Event]:
    """An event set when bee_gcs logs a line matching `pattern` (a flight run in-process)."""
    event = asyncio.Event()
    wanted = re.compile(pattern)

    class Watch(logging.Handler):
        def emit(self, record: logging.LogRecord) -> None:
            if wanted.search(record.getMessage()):
                event.set()

    logger = logging.getLogger("bee_gcs")
    handler, level = Watch(logging.INFO), logger.level
    logger.addHandler(handler)
    logger.setLevel(logging.INFO)
    try:
        yield event
    finally:
        logger.removeHandler(handler)
        logger.setLevel(level)


async def until_logged(event: asyncio.Event, flight: asyncio.Task[Any]) -> None:
    """Until `event`, or the flight ended first (then its result fails the test)."""
    waiter = asyncio.create_task(event.wait(), name="test.logged")
    done, _ = await asyncio.wait([waiter, flight], timeout=_HEARD_S, return_when="FIRST_COMPLETED")
    waiter.cancel()
    if flight in done:
        flight.result()  # raises what ended it
        pytest.fail("the flight ended before the stranger was heard")
    assert done, "the stranger was never heard"


def _signed(mission: Mission, monkeypatch: pytest.MonkeyPatch) -> Mission:
    monkeypatch.setenv("BEE_TEST_KEY", _PASSPHRASE)
    return replace(mission, link=LinkSettings(signing_key_env="BEE_TEST_KEY"))


def _stub(
    mission: Mission, port: int, *, north_m: float = 0.0, signed: bool = False, **kw: Any
) -> contextlib.AbstractAsyncContextManager[Stub]:
    lat, lon, alt = home_of(mission)
    return open_stub(
        gcs=f"udpout:127.0.0.1:{port}",
        speedup=SPEEDUP,
        fast_boot=True,
        home=(lat + north_m * _NORTH_DEG_PER_M, lon, alt),
        extra_args=("--signing-key", _PASSPHRASE) if signed else (),
        **kw,
    )


def _options(out_dir: Path, *ports: int) -> FlyOptions:
    connect = tuple(f"udpin:127.0.0.1:{port}" for port in ports)
    return FlyOptions(connect=connect, speedup=SPEEDUP, out_dir=out_dir, quiet=True)


async def _fly_after(
    stranger: Stranger,
    frames: Callable[[], list[bytes]],
    heard: str,
    mission: Mission,
    out_dir: Path,
) -> tuple[FlightOutcome, list[dict[str, Any]]]:
    """Fly with the stranger speaking throughout and heard (a log line matching `heard`)
    before a stub, signed as the mission is, starts the mission's vehicles."""
    port = stranger.port
    async with speaking(stranger, frames):
        with log_mentions(heard) as logged:
            flight = asyncio.create_task(fly(mission, _options(out_dir, port)), name="test.fly")
            try:
                await until_logged(logged, flight)
                signed = mission.link.signing_key_env is not None
                vehicles = mission.vehicles.count
                async with _stub(mission, port, signed=signed, vehicles=vehicles) as stub:
                    outcome = await flight
                    truth = [await stub.query(s) for s in stub.sysids]
            finally:
                flight.cancel()
    return outcome, truth


def _forgeries(stranger: Stranger, sysid: int) -> list[bytes]:
    """What a stranger without the key can send claiming `sysid`'s autopilot."""
    return [
        stranger.heartbeat(sysid, mavlink1=True),
        stranger.heartbeat(sysid),
        stranger.heartbeat(sysid, key=bytes(32)),  # signed, with the wrong key
    ]


def _rejected_from(out_dir: Path, stranger: Stranger) -> int:
    rejected = read_metrics(out_dir)["runs"][0]["signing_rejected"]
    return sum(n for source, n in rejected.items() if source.endswith(f" {stranger.address}"))


# -- signing --------------------------------------------------------------------------------


async def test_unsigned_stranger_heard_first_cannot_refuse_a_signed_swarm(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    mission = _signed(small_mission(vehicles=2), monkeypatch)
    port = free_udp_port()
    stranger = Stranger(port)
    outcome, truth = await _fly_after(
        stranger, lambda: _forgeries(stranger, 1), re.escape(stranger.address), mission, tmp_path
    )
    assert outcome.status == "completed" and outcome.covered == outcome.n_hotspots
    assert sorted(v.sysid for v in outcome.vehicles) == [1, 2]
    assert_all_down(truth)
    assert _rejected_from(tmp_path, stranger) > 0  # counted against the stranger


async def test_unsigned_stranger_cannot_quarantine_a_signed_vehicle(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Mid-survey, from its own address: forgeries, and the vehicle's own signed
    HEARTBEAT caught and sent again (read here from the flight's tlog)."""
    mission = _signed(small_mission(vehicles=2), monkeypatch)
    port = free_udp_port()
    stranger = Stranger(port)
    tlog = tmp_path / "flight.tlog"

    def frames() -> list[bytes]:
        caught = _latest_signed_heartbeat(tlog.read_bytes(), sysid=1)
        return _forgeries(stranger, 1) + ([caught] if caught else [])

    async with _stub(mission, port, signed=True, vehicles=2) as stub:

        async def intrude(flight: asyncio.Task[FlightOutcome]) -> None:
            await wait_surveying(stub, 1)
            async with speaking(stranger, frames):
                await asyncio.wait([flight])

        async with asyncio.TaskGroup() as tg:
            flight = tg.create_task(fly(mission, _options(tmp_path, port)), name="test.fly")
            tg.create_task(intrude(flight), name="test.intruder")
        outcome = flight.result()
        truth = [await stub.query(s) for s in stub.sysids]
    assert outcome.status == "completed" and outcome.covered == outcome.n_hotspots
    assert not any("quarantined" in f for v in outcome.vehicles for f in v.failsafes)
    assert_all_down(truth)
    assert _rejected_from(tmp_path, stranger) > 0


def _latest_signed_heartbeat(data: bytes, *, sysid: int) -> bytes | None:
    """The last signed MAVLink 2 HEARTBEAT of `sysid`'s autopilot in a tlog's bytes."""
    header = re.compile(rb"\xfd\x09\x01\x00.%s\x01\x00\x00\x00" % bytes([sysid]), re.DOTALL)
    starts = [m.start() for m in header.finditer(data)]
    length = 10 + 9 + 2 + 13  # header, payload, CRC, signature
    whole = [s for s in starts if s + length <= len(data)]
    return data[whole[-1] : whole[-1] + length] if whole else None


# -- who may join ---------------------------------------------------------------------------


async def test_sysid_zero_heartbeat_is_not_admitted(tmp_path: Path) -> None:
    """A copter claiming sysid 0 (setpoints to it would reach every vehicle), heard first,
    and a ground station (QGroundControl's HEARTBEAT) beside it: neither is a vehicle."""
    mission = small_mission(vehicles=2)
    port = free_udp_port()
    stranger = Stranger(port)

    def frames() -> list[bytes]:
        gcs = stranger.heartbeat(
            3, compid=190, mav_type=mavlink.MAV_TYPE_GCS, autopilot=mavlink.MAV_AUTOPILOT_INVALID
        )
        return [stranger.heartbeat(0), gcs]

    outcome, truth = await _fly_after(stranger, frames, r"sysid 0\b|vehicle 0\b", mission, tmp_path)
    assert outcome.status == "completed" and outcome.covered == outcome.n_hotspots
    assert sorted(v.sysid for v in outcome.vehicles) == [1, 2]
    assert_all_down(truth)
    assert read_metrics(tmp_path)["runs"][0]["ignored_sysids"]["0"] > 0


async def test_fixed_wing_is_refused_with_its_type(tmp_path: Path) -> None:
    mission = small_mission(vehicles=2)
    port = free_udp_port()
    stranger = Stranger(port)
    plane = lambda: [stranger.heartbeat(2, mav_type=mavlink.MAV_TYPE_FIXED_WING)]  # noqa: E731
    async with _stub(mission, port, vehicles=1) as stub, speaking(stranger, plane):
        with pytest.raises(MissionFailedError) as refused:
            await fly(mission, _options(tmp_path, port))
        truth = await stub.query(1)
    reason = str(refused.value)
    assert re.match(
        rf"(connect|preflight): sysid 2 on udpin:127\.0\.0\.1:{port} {stranger.address} "
        r"is a fixed_wing, which this mission does not fly: refused \(vehicles\.allowed_types",
        reason,
    ), reason
    assert not truth["armed"]  # nothing flew


async def test_vehicle_ids_follow_connection_order(tmp_path: Path) -> None:
    """Two networks with a sysid 1 each; the second in --connect order answers first."""
    mission = small_mission(vehicles=2)
    mission = replace(mission, safety=replace(mission.safety, min_separation_m=3.0))
    first, second = free_udp_ports(2)
    options = _options(tmp_path, first, second)
    with log_mentions(rf"vehicle 1 heard on udpin:127\.0\.0\.1:{second} ") as heard:
        flight = asyncio.create_task(fly(mission, options), name="test.fly")
        try:
            # PX4 on the second network, ArduPilot on the first: the autopilot tells them apart.
            async with _stub(mission, second, north_m=20.0, vehicles=1, autopilot="px4"):
                await until_logged(heard, flight)
                async with _stub(mission, first, vehicles=1):
                    outcome = await flight
        finally:
            flight.cancel()
    assert outcome.status == "completed"
    ids = {v.sysid: v.autopilot for v in outcome.vehicles}
    assert ids == {1: "ardupilot", 1001: "px4"}


async def test_more_than_254_vehicles_on_one_connection_is_refused_before_connecting(
    tmp_path: Path,
) -> None:
    """The mission's own connections are checked as it loads (tests/core); --connect's here."""
    mission = small_mission()
    two_radios = ("udpin:0.0.0.0:14550", "udpin:0.0.0.0:14551")
    mission = replace(mission, vehicles=replace(mission.vehicles, count=300, connect=two_radios))
    with pytest.raises(ParamsError, match=r"vehicles\.count: more than 254 vehicles on one"):
        await fly(mission, _options(tmp_path / "out", free_udp_port()))
    assert not (tmp_path / "out").exists()
