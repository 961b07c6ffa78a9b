"""A small asyncio MAVLink ground station for the stub's tests (real UDP/TCP sockets).

It plays the GCS side with pymavlink's generated codec: one codec per vehicle it talks
to, replies to the address each vehicle sent from, and keeps the latest message of each
type per sysid plus every STATUSTEXT and COMMAND_ACK.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import time
from collections import defaultdict
from collections.abc import AsyncIterator, Callable
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

M = mavlink2
HOME = (-3.4653, -62.2159, 60.0)


class _Sink:
    def __init__(self) -> None:
        self.frames: list[bytes] = []

    def write(self, data: bytes) -> None:
        self.frames.append(bytes(data))


class Gcs:
    """The test's ground station."""

    def __init__(self, *, sysid: int = 255, signing_key: bytes | None = None) -> None:
        self.sysid = sysid
        self.signing_key = signing_key
        self.latest: dict[int, dict[str, Any]] = defaultdict(dict)
        self.texts: dict[int, list[str]] = defaultdict(list)
        self.acks: dict[int, list[Any]] = defaultdict(list)
        self.counts: dict[int, dict[str, int]] = defaultdict(lambda: defaultdict(int))
        self.params: dict[int, dict[str, float]] = defaultdict(dict)
        self.missions: dict[int, list[Any]] = defaultdict(list)  # every MISSION_* message
        self._codecs: dict[Any, mavlink2.MAVLink] = {}
        self._sinks: dict[Any, _Sink] = {}
        self._where: dict[int, Any] = {}  # sysid -> key of the peer it speaks from
        self._send_raw: dict[Any, Callable[[bytes], None]] = {}
        self._changed = asyncio.Event()
        self.udp: asyncio.DatagramTransport | None = None
        self.bad_data = 0
        self.port = 0

    def codec(self, key: Any) -> mavlink2.MAVLink:
        if key not in self._codecs:
            sink = _Sink()
            codec = mavlink2.MAVLink(sink, srcSystem=self.sysid, srcComponent=190)
            codec.robust_parsing = True
            if self.signing_key is not None:
                codec.signing.secret_key = self.signing_key
                codec.signing.sign_outgoing = True
                codec.signing.timestamp = int((time.time() - 1420070400) * 100_000)
            self._codecs[key], self._sinks[key] = codec, sink
        return self._codecs[key]

    def feed(self, key: Any, data: bytes) -> None:
        for msg in self.codec(key).parse_buffer(data) or []:
            name = msg.get_type()
            if name == "BAD_DATA":
                self.bad_data += 1
                continue
            sysid = msg.get_srcSystem()
            self._where[sysid] = key
            self.latest[sysid][name] = msg
            self.counts[sysid][name] += 1
            if name == "STATUSTEXT":
                self.texts[sysid].append(msg.text)
            elif name == "COMMAND_ACK":
                self.acks[sysid].append(msg)
            elif name.startswith("MISSION_"):
                self.missions[sysid].append(msg)
            elif name == "PARAM_VALUE":
                self.params[sysid][msg.param_id] = msg.param_value
        # Wake every waiter; each re-checks its own condition.
        self._changed.set()
        self._changed = asyncio.Event()

    async def wait_for(self, predicate: Callable[[], Any], timeout_s: float = 10.0) -> Any:
        async with asyncio.timeout(timeout_s):
            while not (result := predicate()):
                await self._changed.wait()
            return result

    def send(self, sysid: int, msg: mavlink2.MAVLink_message) -> None:
        key = self._where[sysid]
        codec = self.codec(key)
        codec.send(msg)
        sink = self._sinks[key]
        for frame in sink.frames:
            self._send_raw[key](frame)
        sink.frames.clear()

    def heartbeat(self, sysid: int) -> None:
        self.send(
            sysid, M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3)
        )

    async def command(
        self, sysid: int, command: int, *params: float, timeout_s: float = 5.0
    ) -> int:
        """COMMAND_LONG; returns the result of its (single) COMMAND_ACK."""
        p = [*params, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0][:7]
        before = len(self.acks[sysid])
        self.send(sysid, M.MAVLink_command_long_message(sysid, 1, command, 0, *p))
        ack = await self.wait_for(
            lambda: next((a for a in self.acks[sysid][before:] if a.command == command), None),
            timeout_s,
        )
        return int(ack.result)

    async def wait_msg(self, sysid: int, name: str, timeout_s: float = 10.0) -> Any:
        return await self.wait_for(lambda: self.latest[sysid].get(name), timeout_s)

    async def wait_text(self, sysid: int, fragment: str, timeout_s: float = 10.0) -> str:
        return str(
            await self.wait_for(
                lambda: next((t for t in self.texts[sysid] if fragment in t), None), timeout_s
            )
        )

    def mode(self, sysid: int) -> int | None:
        hb = self.latest[sysid].get("HEARTBEAT")
        return None if hb is None else int(hb.custom_mode)

    def armed(self, sysid: int) -> bool:
        hb = self.latest[sysid].get("HEARTBEAT")
        return hb is not None and bool(hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)

    def rel_alt_m(self, sysid: int) -> float:
        gp = self.latest[sysid].get("GLOBAL_POSITION_INT")
        return math.nan if gp is None else gp.relative_alt / 1000.0

    def position_global(self, sysid: int, lat: float, lon: float, alt_rel_m: float) -> None:
        self.send(
            sysid,
            M.MAVLink_set_position_target_global_int_message(
                0, sysid, 1, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, 0b110111111000,
                int(lat * 1e7), int(lon * 1e7), alt_rel_m, 0, 0, 0, 0, 0, 0, 0, 0,
            ),
        )  # fmt: skip

    def position_local(
        self, sysid: int, frame: int, x: float, y: float, z: float, mask: int = 0b110111111000
    ) -> None:
        self.send(
            sysid,
            M.MAVLink_set_position_target_local_ned_message(
                0, sysid, 1, frame, mask, x, y, z, x, y, z, 0, 0, 0, 0, 0
            ),
        )

    def request_streams(self, sysid: int, hz: int = 10) -> None:
        self.send(
            sysid, M.MAVLink_request_data_stream_message(sysid, 1, M.MAV_DATA_STREAM_ALL, hz, 1)
        )


class _GcsUdp(asyncio.DatagramProtocol):
    def __init__(self, gcs: Gcs) -> None:
        self.gcs = gcs

    def datagram_received(self, data: bytes, addr: tuple[str, int]) -> None:
        self.gcs.feed(addr, data)


@contextlib.asynccontextmanager
async def open_udp_gcs(**kw: Any) -> AsyncIterator[Gcs]:
    """A GCS listening on an ephemeral UDP port (udpin)."""
    gcs = Gcs(**kw)
    loop = asyncio.get_running_loop()
    transport, _ = await loop.create_datagram_endpoint(
        lambda: _GcsUdp(gcs), local_addr=("127.0.0.1", 0)
    )
    gcs.udp = transport
    gcs.port = transport.get_extra_info("sockname")[1]
    original_feed = gcs.feed

    def feed(key: Any, data: bytes) -> None:
        gcs._send_raw.setdefault(key, lambda frame, a=key: transport.sendto(frame, a))
        original_feed(key, data)

    gcs.feed = feed  # type: ignore[method-assign]
    try:
        yield gcs
    finally:
        transport.close()


@contextlib.asynccontextmanager
async def open_tcp_gcs(endpoints: list[str], **kw: Any) -> AsyncIterator[Gcs]:
    """A GCS connected to each `tcp:HOST:PORT` endpoint."""
    gcs = Gcs(**kw)
    tasks: list[asyncio.Task[None]] = []
    writers: list[asyncio.StreamWriter] = []

    async def pump(key: str, reader: asyncio.StreamReader) -> None:
        while data := await reader.read(65536):
            gcs.feed(key, data)

    for ep in endpoints:
        _, host, port = ep.split(":")
        reader, writer = await asyncio.open_connection(host, int(port))
        writers.append(writer)
        gcs._send_raw[ep] = writer.write
        tasks.append(asyncio.create_task(pump(ep, reader), name=f"gcs.{ep}"))
    try:
        yield gcs
    finally:
        for task in tasks:
            task.cancel()
        for writer in writers:
            writer.close()
        for task in tasks:
            with contextlib.suppress(asyncio.CancelledError):
                await task


async def wait_state(
    stub: Any, sysid: int, predicate: Callable[[dict[str, Any]], bool], timeout_s: float = 10.0
) -> dict[str, Any]:
    """Poll the stub's true state until `predicate` holds (the stub has no push)."""
    async with asyncio.timeout(timeout_s):
        while not predicate(state := await stub.query(sysid)):  # noqa: ASYNC110
            await asyncio.sleep(0.05)
        return state


async def sim_wait(stub: Any, sim_s: float, timeout_s: float = 20.0) -> float:
    """Wait until the stub's clock has run `sim_s` sim seconds on; returns its time then.

    For "nothing happens for a while" checks: counts sim time, which a loaded machine
    slows down, rather than wall time.
    """
    start = float((await stub.stats())["sim_s"])
    async with asyncio.timeout(timeout_s):
        while (now := float((await stub.stats())["sim_s"])) < start + sim_s:  # noqa: ASYNC110
            await asyncio.sleep(0.02)
        return now


async def sim_wait_state(stub: Any, sim_s: float, sysid: int = 1) -> dict[str, Any]:
    """`sim_wait`, then the vehicle's true state."""
    await sim_wait(stub, sim_s)
    state: dict[str, Any] = await stub.query(sysid)
    return state
