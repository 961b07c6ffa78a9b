"""MAVLink framing: the only module of bee-gcs that imports pymavlink.

pymavlink's generated `MAVLink` class is used as a codec only: one instance per
peer (its own parse state, sequence numbers and signing streams), fed bytes by
our transports and asked to pack messages. `time_boot_ms` and the other wire
details stay here; the rest of the link speaks keyword-named functions.

Versions: a codec speaks MAVLink 1 to its peer until it hears a MAVLink 2 frame
from it, then MAVLink 2 (the MAVLink guide's "automatic switching", as ArduPilot
and MAVProxy do); with signing it speaks signed MAVLink 2 from the start.
Signatures are checked here, not by pymavlink (which records a stream's
timestamp before checking the signature, so one forged frame could make every
genuine one look old): a frame with a good signature but a timestamp not newer
than its stream's last (a replay) is rejected as REPLAYED and counted apart.
"""

from __future__ import annotations

import binascii
import enum
import hashlib
import hmac
import operator
import struct
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from bee_gcs.errors import LinkError

# Re-exported wire constants the link needs (names as in the MAVLink spec).
MAV_AUTOPILOT_ARDUPILOTMEGA = mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
MAV_AUTOPILOT_PX4 = mavlink.MAV_AUTOPILOT_PX4
MAV_AUTOPILOT_INVALID = mavlink.MAV_AUTOPILOT_INVALID
MAV_TYPE_GCS = mavlink.MAV_TYPE_GCS
MAV_COMP_ID_AUTOPILOT1 = mavlink.MAV_COMP_ID_AUTOPILOT1
MAV_MODE_FLAG_SAFETY_ARMED = mavlink.MAV_MODE_FLAG_SAFETY_ARMED
MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
MAV_CMD_COMPONENT_ARM_DISARM = mavlink.MAV_CMD_COMPONENT_ARM_DISARM
MAV_CMD_DO_SET_MODE = mavlink.MAV_CMD_DO_SET_MODE
MAV_CMD_NAV_TAKEOFF = mavlink.MAV_CMD_NAV_TAKEOFF
MAV_CMD_NAV_LAND = mavlink.MAV_CMD_NAV_LAND
MAV_CMD_NAV_RETURN_TO_LAUNCH = mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH
MAV_CMD_SET_MESSAGE_INTERVAL = mavlink.MAV_CMD_SET_MESSAGE_INTERVAL
MAV_RESULT_ACCEPTED = mavlink.MAV_RESULT_ACCEPTED
MAV_RESULT_TEMPORARILY_REJECTED = mavlink.MAV_RESULT_TEMPORARILY_REJECTED
MAV_RESULT_IN_PROGRESS = mavlink.MAV_RESULT_IN_PROGRESS
EKF_POS_HORIZ_ABS = mavlink.EKF_POS_HORIZ_ABS
EKF_PRED_POS_HORIZ_ABS = mavlink.EKF_PRED_POS_HORIZ_ABS
ESTIMATOR_POS_HORIZ_ABS = mavlink.ESTIMATOR_POS_HORIZ_ABS

# Position only: ignore velocity, acceleration, yaw and yaw rate (ArduPilot's 0x0DF8).
_POSITION_ONLY_MASK = (
    mavlink.POSITION_TARGET_TYPEMASK_VX_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_VY_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_VZ_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_AX_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_AY_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_AZ_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_YAW_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE
)

# MAVLink signing timestamps count 10 us units since 2015-01-01 00:00 UTC.
_SIGNING_EPOCH_UNIX_S = 1420070400
_V2_HEADER = struct.Struct("<BBBBBBBHB")  # magic, len, incompat, compat, seq, sysid, compid, msgid
_V2_MAGIC = 0xFD
_V1_MAGIC = 0xFE
_SIGNED = 0x01  # MAVLINK_IFLAG_SIGNED
_SIGNATURE_LEN = 13  # link id (1), timestamp (6), signature (6)
_NEW_STREAM_MAX_AGE = 60 * 100_000  # a new signing stream may start a minute in the past
_V2_OVERHEAD = 12  # header (10) and CRC (2) of an unsigned MAVLink 2 frame

# Bytes with their bits reversed: the MAVLink CRC (CRC-16/MCRF4XX) is the reflected
# form of CRC-CCITT, so binascii.crc_hqx (C speed) over bit-reversed bytes computes it
# with the result bit-reversed too. Shared with the .tlog reader.
BIT_REVERSED = bytes(int(f"{i:08b}"[::-1], 2) for i in range(256))


class FrameKind(enum.Enum):
    MESSAGE = "message"
    CRC_ERROR = "crc_error"
    BAD_SIGNATURE = "bad_signature"
    REPLAYED = "replayed"  # signed correctly, but not newer than its stream's last frame
    UNKNOWN_MESSAGE = "unknown_message"
    GARBAGE = "garbage"


@dataclass(frozen=True, slots=True)
class Frame:
    """One frame out of the byte stream: a decoded message or the reason it was rejected.

    `msg` is pymavlink's message object (fields as attributes, `get_type()`)
    for MESSAGE frames and None otherwise; sysid/compid/seq come from the
    header, so rejected frames can still be charged to the vehicle that sent them.
    """

    kind: FrameKind
    raw: bytes
    sysid: int
    compid: int
    seq: int
    msg: Any = None

    @property
    def type(self) -> str:
        return "" if self.msg is None else str(self.msg.get_type())


def result_name(result: int) -> str:
    """MAV_RESULT code to its name, e.g. 4 -> 'FAILED'."""
    entry = mavlink.enums["MAV_RESULT"].get(result)
    return f"MAV_RESULT({result})" if entry is None else entry.name.removeprefix("MAV_RESULT_")


def command_name(command: int) -> str:
    """MAV_CMD code to its name, e.g. 400 -> 'COMPONENT_ARM_DISARM'."""
    entry = mavlink.enums["MAV_CMD"].get(command)
    return f"MAV_CMD({command})" if entry is None else entry.name.removeprefix("MAV_CMD_")


def message_id(name: str) -> int:
    """A message name to its id, e.g. 'GLOBAL_POSITION_INT' -> 33."""
    return int(getattr(mavlink, f"MAVLINK_MSG_ID_{name}"))


def boot_clock_s(msg: Any) -> float | None:
    """The sender's own clock in a time-stamped message (`time_boot_ms`), seconds since
    its boot: 32 bits of milliseconds, so it wraps after 49.7 days. None for 0 (unset)."""
    ms = int(msg.time_boot_ms)
    return None if ms == 0 else ms * 1e-3


def tracking_geo(msg: Any) -> tuple[float, float, float, float] | None:
    """CAMERA_TRACKING_GEO_STATUS to (lat_deg, lon_deg, alt_m, h_acc_m); None without a
    position (tracking not active, lat/lon 0 or out of range). Unknown alt/h_acc: NaN."""
    if msg.tracking_status != mavlink.CAMERA_TRACKING_STATUS_FLAGS_ACTIVE:
        return None
    lat, lon = msg.lat / 1e7, msg.lon / 1e7
    if (msg.lat == 0 and msg.lon == 0) or abs(lat) > 90.0 or abs(lon) > 180.0:
        return None
    return lat, lon, float(msg.alt), float(msg.h_acc)


class _Capture:
    """The `file` pymavlink writes packed frames to: we take them back."""

    def __init__(self) -> None:
        self.frame = b""

    def write(self, frame: bytes) -> None:
        self.frame = bytes(frame)


class Codec:
    """MAVLink encoder and decoder for one peer. Not thread-safe; one per peer."""

    def __init__(
        self,
        *,
        sysid: int,
        compid: int = mavlink.MAV_COMP_ID_MISSIONPLANNER,
        signing_key: bytes | None = None,
        link_id: int = 0,
    ) -> None:
        self._out = _Capture()
        self._mav = mavlink.MAVLink(self._out, srcSystem=sysid, srcComponent=compid)
        self._mav.robust_parsing = True
        self._boot_monotonic_s = time.monotonic()
        self.mavlink2 = signing_key is not None  # what we send; switched on by the peer's
        self.heard_mavlink1 = False
        self._replays: set[bytes] = set()
        if signing_key is not None:
            if len(signing_key) != 32:
                raise LinkError(f"a MAVLink signing key is 32 bytes (got {len(signing_key)})")
            signing = self._mav.signing
            signing.secret_key = signing_key
            signing.sign_outgoing = True
            signing.link_id = link_id & 0xFF
            signing.timestamp = int((time.time() - _SIGNING_EPOCH_UNIX_S) * 1e5)
            signing.allow_unsigned_callback = None  # unsigned frames are rejected
            # pymavlink calls self.check_signature: ours checks the signature first.
            self._mav.check_signature = self._check_signature

    def __repr__(self) -> str:
        # Never the key (pymavlink's objects would show it).
        return (
            f"Codec(sysid={self._mav.srcSystem}, compid={self._mav.srcComponent}, "
            f"signing={self.signing}, mavlink2={self.mavlink2})"
        )

    @property
    def signing(self) -> bool:
        return self._mav.signing.secret_key is not None

    def _check_signature(self, msgbuf: bytearray, src_system: int, src_component: int) -> bool:
        """The signature, then the timestamp against its stream (link id, sysid, compid)."""
        signing = self._mav.signing
        frame = bytes(msgbuf)
        digest = hashlib.sha256(signing.secret_key + frame[:-6]).digest()[:6]
        if not hmac.compare_digest(digest, frame[-6:]):
            return False
        timestamp = int.from_bytes(frame[-12:-6], "little")
        stream = (frame[-13], src_system, src_component)
        last = signing.stream_timestamps.get(stream)
        if timestamp <= (signing.timestamp - _NEW_STREAM_MAX_AGE if last is None else last):
            self._replays.add(frame)
            return False
        signing.stream_timestamps[stream] = timestamp
        signing.timestamp = max(signing.timestamp, timestamp)
        return True

    def decode(self, data: bytes) -> list[Frame]:
        """Every complete frame in `data` (partial frames wait for the next call).

        Whole, unsigned, CRC-valid frames of the common telemetry messages at the
        front of `data` are decoded here (in half the time pymavlink's parser
        takes); the first frame that is anything else, and everything after it, goes
        to pymavlink, as does all of `data` while signing is on or pymavlink holds
        a partial frame. pymavlink would have accepted those frames the same way
        and been left with an empty buffer, so the results are the same as its.
        """
        mav = self._mav
        if mav.signing.secret_key is not None or mav.buf_len():
            return self._parse(data)
        frames: list[Frame] = []
        n = len(data)
        pos = 0
        reversed_data = b""
        while n - pos >= _V2_OVERHEAD and data[pos] == _V2_MAGIC and data[pos + 2] == 0:
            end = pos + _V2_OVERHEAD + data[pos + 1]
            fast = _FAST_DECODERS.get(data[pos + 7] | data[pos + 8] << 8 | data[pos + 9] << 16)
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
        if pos:  # leave pymavlink as its own parse of these frames would have
            self.mavlink2 = True
            mav.total_packets_received += len(frames)
            mav.total_bytes_received += pos
            mav.expected_length = _V2_OVERHEAD
        if pos < n:
            frames.extend(self._parse(data[pos:]))
        return frames

    def _parse(self, data: bytes) -> list[Frame]:
        parsed = self._mav.parse_buffer(data)
        if parsed is None:
            return []
        frames = [_frame(m) for m in parsed]
        for f in frames:
            if f.kind is FrameKind.MESSAGE and f.raw[0] == _V2_MAGIC:
                self.mavlink2 = True
            elif f.raw[:1] == bytes([_V1_MAGIC]) and f.kind is not FrameKind.GARBAGE:
                self.heard_mavlink1 = True  # with signing on, refused as unsigned
        if self._replays:
            frames = [_replayed(f) if f.raw in self._replays else f for f in frames]
            self._replays.clear()
        return frames

    def _pack(self, message: Any) -> bytes:
        self._mav.send(message, force_mavlink1=not self.mavlink2)
        return self._out.frame

    def _time_boot_ms(self) -> int:
        return int((time.monotonic() - self._boot_monotonic_s) * 1000) & 0xFFFFFFFF

    def heartbeat(
        self,
        *,
        mav_type: int = mavlink.MAV_TYPE_GCS,
        autopilot: int = mavlink.MAV_AUTOPILOT_INVALID,
        base_mode: int = 0,
        custom_mode: int = 0,
        system_status: int = mavlink.MAV_STATE_ACTIVE,
    ) -> bytes:
        return self._pack(
            mavlink.MAVLink_heartbeat_message(
                type=mav_type,
                autopilot=autopilot,
                base_mode=base_mode,
                custom_mode=custom_mode,
                system_status=system_status,
                mavlink_version=3,
            )
        )

    def command_long(
        self,
        *,
        target_system: int,
        target_component: int,
        command: int,
        confirmation: int = 0,
        param1: float = 0.0,
        param2: float = 0.0,
        param3: float = 0.0,
        param4: float = 0.0,
        param5: float = 0.0,
        param6: float = 0.0,
        param7: float = 0.0,
    ) -> bytes:
        return self._pack(
            mavlink.MAVLink_command_long_message(
                target_system=target_system,
                target_component=target_component,
                command=command,
                confirmation=confirmation,
                param1=param1,
                param2=param2,
                param3=param3,
                param4=param4,
                param5=param5,
                param6=param6,
                param7=param7,
            )
        )

    def command_ack(
        self, *, command: int, result: int, target_system: int, target_component: int
    ) -> bytes:
        return self._pack(
            mavlink.MAVLink_command_ack_message(
                command=command,
                result=result,
                progress=0,
                result_param2=0,
                target_system=target_system,
                target_component=target_component,
            )
        )

    def position_target_global(
        self,
        *,
        target_system: int,
        target_component: int,
        lat_deg: float,
        lon_deg: float,
        rel_alt_m: float,
    ) -> bytes:
        """SET_POSITION_TARGET_GLOBAL_INT, position only, altitude relative to home.

        Unsigned MAVLink 2 frames are packed here, byte for byte as pymavlink
        would (it is the one message sent at the setpoint rate to every
        vehicle); signed and MAVLink 1 ones by pymavlink, which owns the signing
        timestamp.
        """
        mav = self._mav
        if self.mavlink2 and not mav.signing.sign_outgoing:
            payload = _SETPOINT.unpacker.pack(
                self._time_boot_ms(),
                round(lat_deg * 1e7),
                round(lon_deg * 1e7),
                rel_alt_m,
                0.0,
                0.0,
                0.0,
                0.0,
                0.0,
                0.0,
                0.0,
                0.0,
                _POSITION_ONLY_MASK,
                target_system,
                target_component,
                mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
            )
            frame = _pack_unsigned(
                _SETPOINT, payload, seq=mav.seq, sysid=mav.srcSystem, compid=mav.srcComponent
            )
            mav.seq = (mav.seq + 1) % 256
            mav.total_packets_sent += 1
            mav.total_bytes_sent += len(frame)
            return frame
        return self._pack(
            mavlink.MAVLink_set_position_target_global_int_message(
                time_boot_ms=self._time_boot_ms(),
                target_system=target_system,
                target_component=target_component,
                coordinate_frame=mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                type_mask=_POSITION_ONLY_MASK,
                lat_int=round(lat_deg * 1e7),
                lon_int=round(lon_deg * 1e7),
                alt=rel_alt_m,
                vx=0.0,
                vy=0.0,
                vz=0.0,
                afx=0.0,
                afy=0.0,
                afz=0.0,
                yaw=0.0,
                yaw_rate=0.0,
            )
        )

    def statustext(self, *, text: str, severity: int = mavlink.MAV_SEVERITY_INFO) -> bytes:
        return self._pack(
            mavlink.MAVLink_statustext_message(
                severity=severity, text=text.encode()[:50], id=0, chunk_seq=0
            )
        )


# -- dialect tables for the .tlog reader and the fast paths below -------------------------
# The reader in link/tlog.py checks and decodes frames itself for speed; these give it
# the dialect's facts so that it needs no pymavlink import of its own.


def crc_extras() -> dict[int, int]:
    """Message id -> CRC_EXTRA for every message of the dialect (ardupilotmega and common)."""
    return {int(msgid): int(cls.crc_extra) for msgid, cls in mavlink.mavlink_map.items()}


def payload_format(name: str) -> str:
    """The struct format of a message's payload on the wire, fields in wire order.

    E.g. 'HEARTBEAT' -> '<IBBBBB'. MAVLink 2 may trim trailing zero bytes: pad
    the payload to `struct.calcsize` before unpacking.
    """
    return str(mavlink.mavlink_map[message_id(name)].unpacker.format)


def payload_decoder(name: str) -> Callable[[bytes], tuple[Any, ...]]:
    """A payload (as on the wire) to its field values in wire order, zero-padding trimmed ones.

    Longer payloads (fields of a newer dialect) are cut to the known fields, as pymavlink does.
    """
    unpacker = struct.Struct(payload_format(name))
    size = unpacker.size
    unpack = unpacker.unpack_from

    def decode(payload: bytes) -> tuple[Any, ...]:
        if len(payload) < size:
            payload = payload + bytes(size - len(payload))
        return unpack(payload)

    return decode


# -- fast paths -----------------------------------------------------------------------------

_SETPOINT = mavlink.MAVLink_set_position_target_global_int_message


def _pack_unsigned(msgtype: Any, payload: bytes, *, seq: int, sysid: int, compid: int) -> bytes:
    """An unsigned MAVLink 2 frame, as pymavlink's `MAVLink_message._pack` makes it."""
    payload = payload.rstrip(b"\x00") or payload[:1]  # MAVLink 2 trims trailing zeros
    msgid = int(msgtype.id)
    header = _V2_HEADER.pack(
        _V2_MAGIC, len(payload), 0, 0, seq, sysid, compid, msgid & 0xFFFF, msgid >> 16
    )
    body = header[1:] + payload
    crc = binascii.crc_hqx(
        bytes([BIT_REVERSED[msgtype.crc_extra]]),
        binascii.crc_hqx(body.translate(BIT_REVERSED), 0xFFFF),
    )
    return header + payload + bytes([BIT_REVERSED[crc >> 8], BIT_REVERSED[crc & 0xFF]])


class _FastDecoder:
    """Builds pymavlink's message object for one message type from a checked frame.

    The result is what pymavlink's `MAVLink.decode` returns for an unsigned
    frame: same class, same field values (wire order sorted back to the
    definition's, arrays as lists), same `_msgbuf`, `_payload`, `_crc`, `_header`.
    """

    def __init__(self, msgtype: Any) -> None:
        self._msgtype = msgtype
        self.reversed_extra = bytes([BIT_REVERSED[msgtype.crc_extra]])
        self._unpack = payload_decoder(msgtype.msgname)
        self._args = _argument_builder(list(msgtype.orders), list(msgtype.lengths))

    def frame(self, raw: bytes) -> Frame:
        m = self._msgtype(*self._args(self._unpack(raw[10:-2])))
        msgbuf = bytearray(raw)
        m._signed = False
        m._msgbuf = msgbuf
        m._payload = msgbuf[6:-2]  # (sic: pymavlink's offset, kept for equality)
        m._crc = raw[-2] | raw[-1] << 8
        _, mlen, incompat, compat, seq, sysid, compid, low, high = _V2_HEADER.unpack_from(raw)
        m._header = mavlink.MAVLink_header(
            low | high << 16, incompat, compat, mlen, seq, sysid, compid
        )
        return Frame(FrameKind.MESSAGE, raw, sysid, compid, seq, m)


def _argument_builder(orders: list[int], lengths: list[int]) -> Callable[[tuple[Any, ...]], Any]:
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
_FAST_MESSAGES = (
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
_FAST_DECODERS = {
    message_id(name): _FastDecoder(mavlink.mavlink_map[message_id(name)]) for name in _FAST_MESSAGES
}


def _replayed(f: Frame) -> Frame:
    return Frame(FrameKind.REPLAYED, f.raw, f.sysid, f.compid, f.seq)


def _frame(m: Any) -> Frame:
    raw = bytes(m.get_msgbuf())
    if m.get_type() != "BAD_DATA":
        return Frame(
            FrameKind.MESSAGE, raw, m.get_srcSystem(), m.get_srcComponent(), m.get_seq(), m
        )
    reason = str(m.reason)
    if "signature" in reason:
        kind = FrameKind.BAD_SIGNATURE
    elif "CRC" in reason:
        kind = FrameKind.CRC_ERROR
    elif "unknown MAVLink message" in reason:
        kind = FrameKind.UNKNOWN_MESSAGE
    else:
        kind = FrameKind.GARBAGE
    if kind is not FrameKind.GARBAGE and len(raw) >= _V2_HEADER.size and raw[0] == _V2_MAGIC:
        _, _, _, _, seq, sysid, compid, _, _ = _V2_HEADER.unpack_from(raw)
        return Frame(kind, raw, sysid, compid, seq)
    if kind is not FrameKind.GARBAGE and len(raw) >= 6 and raw[0] == _V1_MAGIC:
        return Frame(kind, raw, raw[3], raw[4], raw[2])  # magic, len, seq, sysid, compid
    return Frame(kind, raw, 0, 0, 0)
