"""The fast path: common telemetry decoded and setpoints packed without pymavlink's parser.

Results equal pymavlink's own, byte for byte and field for field (tests/link/test_codec_fast.py).
"""

from __future__ import annotations

import binascii
import operator
from collections.abc import Callable
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from bee_gcs.link.codec.frames import (
    BIT_REVERSED,
    V2_HEADER,
    V2_MAGIC,
    V2_OVERHEAD,
    Frame,
    FrameKind,
    message_id,
    payload_decoder,
)

SETPOINT = mavlink.MAVLink_set_position_target_global_int_message


def pack_unsigned(msgtype: Any, payload: bytes, *, seq: int, sysid: int, compid: int) -> bytes:
    """An unsigned MAVLink 2 frame, as pymavlink's `MAVLink_message._pack` makes it."""
    payload = payload.rstrip(b"\x00") or payload[:1]  # MAVLink 2 trims trailing zeros
    msgid = int(msgtype.id)
    header = V2_HEADER.pack(
        V2_MAGIC, len(payload), 0, 0, seq, sysid, compid, msgid & 0xFFFF, msgid >> 16
    )
    body = header[1:] + payload
    crc = binascii.crc_hqx(
        bytes([BIT_REVERSED[msgtype.crc_extra]]),
        binascii.crc_hqx(body.translate(BIT_REVERSED), 0xFFFF),
    )
    return header + payload + bytes([BIT_REVERSED[crc >> 8], BIT_REVERSED[crc & 0xFF]])


class FastDecoder:
    """Builds pymavlink's message object for one message type from a checked frame.

    The result is what pymavlink's `MAVLink.decode` returns for an unsigned
    frame: same class, same field values (wire order sorted back to the
    definition's, arrays as lists), same `_msgbuf`, `_payload`, `_crc`, `_header`.
    """

    def __init__(self, msgtype: Any) -> None:
        self._msgtype = msgtype
        self.reversed_extra = bytes([BIT_REVERSED[msgtype.crc_extra]])
        self._unpack = payload_decoder(msgtype.msgname)
        self._args = argument_builder(list(msgtype.orders), list(msgtype.lengths))

    def frame(self, raw: bytes) -> Frame:
        m = self._msgtype(*self._args(self._unpack(raw[10:-2])))
        msgbuf = bytearray(raw)
        m._signed = False
        m._msgbuf = msgbuf
        m._payload = msgbuf[6:-2]  # (sic: pymavlink's offset, kept for equality)
        m._crc = raw[-2] | raw[-1] << 8
        _, mlen, incompat, compat, seq, sysid, compid, low, high = V2_HEADER.unpack_from(raw)
        m._header = mavlink.MAVLink_header(
            low | high << 16, incompat, compat, mlen, seq, sysid, compid
        )
        return Frame(FrameKind.MESSAGE, raw, sysid, compid, seq, m)


def argument_builder(orders: list[int], lengths: list[int]) -> Callable[[tuple[Any, ...]], Any]:
    """Wire-order values to constructor arguments, as pymavlink's decode sorts them."""
    if all(n == 1 for n in lengths):
        return operator.itemgetter(*orders)  # every fast message has several fields
    spans = []
    for order in orders:
        start = sum(lengths[:order])
        spans.append((start, lengths[order]))
    return lambda t: [t[a] if n == 1 else list(t[a : a + n]) for a, n in spans]


# The messages that make up nearly all inbound traffic: the vehicles' telemetry
# streams and command answers. None has a char array (pymavlink strips those).
FAST_MESSAGES = (
    "HEARTBEAT",
    "GLOBAL_POSITION_INT",
    "SYS_STATUS",
    "BATTERY_STATUS",
    "GPS_RAW_INT",
    "EKF_STATUS_REPORT",
    "ESTIMATOR_STATUS",
    "EXTENDED_SYS_STATE",
    "HOME_POSITION",
    "VFR_HUD",
    "COMMAND_ACK",
    "ATTITUDE",
)
FAST_DECODERS = {
    message_id(name): FastDecoder(mavlink.mavlink_map[message_id(name)]) for name in FAST_MESSAGES
}


def decode_front(data: bytes) -> tuple[list[Frame], int]:
    """The whole, unsigned, CRC-valid frames of FAST_MESSAGES at the front of `data`,
    and where they end: the first frame that is anything else stops it."""
    frames: list[Frame] = []
    n = len(data)
    pos = 0
    reversed_data = b""
    while n - pos >= V2_OVERHEAD and data[pos] == V2_MAGIC and data[pos + 2] == 0:
        end = pos + V2_OVERHEAD + data[pos + 1]
        fast = FAST_DECODERS.get(data[pos + 7] | data[pos + 8] << 8 | data[pos + 9] << 16)
        if fast is None or end > n:
            break
        if not reversed_data:
            reversed_data = bytes(data).translate(BIT_REVERSED)
        crc_at = end - 2
        crc = binascii.crc_hqx(
            fast.reversed_extra, binascii.crc_hqx(reversed_data[pos + 1 : crc_at], 0xFFFF)
        )
        if crc != reversed_data[crc_at] << 8 | reversed_data[crc_at + 1]:
            break  # pymavlink reports it
        frames.append(fast.frame(bytes(data[pos:end])))
        pos = end
    return frames, pos
