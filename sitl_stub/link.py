"""One MAVLink session of one vehicle: its codec (sequence, signing, parser) and rates."""

from __future__ import annotations

import math
import struct
import time
from collections.abc import Callable

from pymavlink.dialects.v10 import ardupilotmega as mavlink1
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

M = mavlink2
_GOLDEN = 0.6180339887  # spreads phases evenly over [0, 1)
_V1_MAGIC = 0xFE
# A MAVLink 1 frame carries only the fields a message had before MAVLink 2 extended it.
_V1_PAYLOAD_BYTES = {i: cls.unpacker.size for i, cls in mavlink1.mavlink_map.items()}


class _Sink:
    """pymavlink wants a file to write to; our links write through `Link.send`."""

    def write(self, data: bytes) -> None:
        raise RuntimeError("write through Link.send")


class Link:
    """One MAVLink session of one vehicle (a UDP peer or a TCP connection): its own
    codec (sequence numbers, signing state, parser) and its own stream rates."""

    def __init__(
        self,
        name: str,
        write: Callable[[bytes], None],
        *,
        sysid: int,
        streams_hz: dict[int, float],
        signing_key: bytes | None,
        now_s: float,
        phase: float = 0.0,
    ) -> None:
        self.name = name
        self.write = write
        self.codec = _codec(sysid, 1, signing_key)
        self._signing_key = signing_key
        self._component_codecs: dict[int, mavlink2.MAVLink] = {}
        self.interval_s: dict[int, float] = {}
        self.next_due_s: dict[int, float] = {}
        self.next_any_due_s = math.inf
        # Spread the links' streams over their periods (`phase` in [0, 1)), as vehicles
        # that booted at different times would, so that N vehicles do not send in bursts.
        for k, (msg_id, hz) in enumerate(sorted(streams_hz.items())):
            self.set_interval(msg_id, 1.0 / hz, now_s + (phase + k * _GOLDEN) % 1.0 / hz)
        self.next_heartbeat_s = now_s + phase
        self.rejected = 0
        self.mavlink1 = False  # send and accept MAVLink 1 only (an old radio or autopilot)
        self.rejected_v2 = 0
        self.unsendable_v1 = 0  # messages with ids above 255, which MAVLink 1 cannot carry

    def set_interval(self, msg_id: int, interval_s: float | None, now_s: float) -> None:
        """Stream `msg_id` every `interval_s` (None: stop)."""
        if interval_s is None or interval_s <= 0.0 or not math.isfinite(interval_s):
            self.interval_s.pop(msg_id, None)
            self.next_due_s.pop(msg_id, None)
        else:
            self.interval_s[msg_id] = interval_s
            self.next_due_s[msg_id] = now_s
        self.next_any_due_s = min(self.next_due_s.values(), default=math.inf)

    def send(self, msg: mavlink2.MAVLink_message) -> None:
        frame = _pack_v1(msg, self.codec) if self.mavlink1 else msg.pack(self.codec)
        self.codec.seq = (self.codec.seq + 1) % 256
        self.write(frame)

    def send_as(self, compid: int, msg: mavlink2.MAVLink_message) -> None:
        """Send `msg` from another component of this vehicle (its own sequence numbers)."""
        codec = self._component_codecs.get(compid)
        if codec is None:
            codec = _codec(self.codec.srcSystem, compid, self._signing_key)
            self._component_codecs[compid] = codec
        if self.mavlink1 and msg.get_msgId() not in _V1_PAYLOAD_BYTES:
            self.unsendable_v1 += 1
            return
        frame = _pack_v1(msg, codec) if self.mavlink1 else msg.pack(codec)
        codec.seq = (codec.seq + 1) % 256
        self.write(frame)

    def parse(self, data: bytes) -> list[mavlink2.MAVLink_message]:
        msgs = self.codec.parse_buffer(data) or []
        signing = self.codec.signing
        self.rejected = signing.reject_count + signing.badsig_count
        if self.mavlink1:
            v1 = [m for m in msgs if m.get_type() == "BAD_DATA" or _is_v1(m)]
            self.rejected_v2 += len(msgs) - len(v1)
            return v1
        return msgs


def _is_v1(msg: mavlink2.MAVLink_message) -> bool:
    return bool(msg.get_msgbuf()[0] == _V1_MAGIC)


def _pack_v1(msg: mavlink2.MAVLink_message, codec: mavlink2.MAVLink) -> bytes:
    """`msg` as a MAVLink 1 frame: no extension fields, never signed."""
    full = msg.pack(codec, force_mavlink1=True)  # header, every field, CRC
    msg_id = msg.get_msgId()
    payload = bytes(full[6:-2][: _V1_PAYLOAD_BYTES.get(msg_id, len(full) - 8)])
    header = struct.pack(
        "<BBBBBB", _V1_MAGIC, len(payload), codec.seq, codec.srcSystem, codec.srcComponent, msg_id
    )
    crc = mavlink2.x25crc(header[1:] + payload)
    crc.accumulate(struct.pack("B", msg.crc_extra))
    return header + payload + struct.pack("<H", int(crc.crc))


def _codec(sysid: int, compid: int, signing_key: bytes | None) -> mavlink2.MAVLink:
    codec = mavlink2.MAVLink(_Sink(), srcSystem=sysid, srcComponent=compid)
    codec.robust_parsing = True
    if signing_key is not None:
        codec.signing.secret_key = signing_key
        codec.signing.sign_outgoing = True
        codec.signing.link_id = 0
        codec.signing.timestamp = _signing_timestamp()
        # As ArduPilot: only RADIO_STATUS may come unsigned.
        codec.signing.allow_unsigned_callback = _allow_unsigned
    return codec


def _allow_unsigned(_codec: mavlink2.MAVLink, msg_id: int) -> bool:
    return bool(msg_id == M.MAVLINK_MSG_ID_RADIO_STATUS)


def _signing_timestamp() -> int:
    # MAVLink signing time: 10 us units since 2015-01-01 (wall clock, not sim time:
    # a peer rejects timestamps that go back across restarts).
    return int((time.time() - 1420070400) * 100_000)
