"""MAVLink frames and the dialect's facts: what the rest of the link reads, from pymavlink.

One of the three modules of `bee_gcs.link.codec`, the only place pymavlink is imported.
"""

from __future__ import annotations

import enum
import struct
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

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
MAV_CMD_DO_CHANGE_SPEED = mavlink.MAV_CMD_DO_CHANGE_SPEED
MAV_CMD_DO_GRIPPER = mavlink.MAV_CMD_DO_GRIPPER
MAV_CMD_DO_SET_SERVO = mavlink.MAV_CMD_DO_SET_SERVO
GRIPPER_ACTION_RELEASE = mavlink.GRIPPER_ACTION_RELEASE
MAV_PARAM_TYPE_REAL32 = mavlink.MAV_PARAM_TYPE_REAL32
CAMERA_TRACKING_STATUS_FLAGS_ACTIVE = mavlink.CAMERA_TRACKING_STATUS_FLAGS_ACTIVE

V2_HEADER = struct.Struct("<BBBBBBBHB")  # magic, len, incompat, compat, seq, sysid, compid, msgid
V2_MAGIC = 0xFD
V1_MAGIC = 0xFE
V2_OVERHEAD = 12  # header (10) and CRC (2) of an unsigned MAVLink 2 frame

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

    @property
    def mavlink1(self) -> bool:
        """A MAVLink 1 frame (which cannot be signed)."""
        return self.raw[:1] == bytes([V1_MAGIC])


def result_name(result: int) -> str:
    """MAV_RESULT code to its name, e.g. 4 -> 'FAILED'."""
    entry = mavlink.enums["MAV_RESULT"].get(result)
    return f"MAV_RESULT({result})" if entry is None else entry.name.removeprefix("MAV_RESULT_")


def command_name(command: int) -> str:
    """MAV_CMD code to its name, e.g. 400 -> 'COMPONENT_ARM_DISARM'."""
    entry = mavlink.enums["MAV_CMD"].get(command)
    return f"MAV_CMD({command})" if entry is None else entry.name.removeprefix("MAV_CMD_")


def param_type_name(mav_type: int) -> str:
    """MAV_PARAM_TYPE code to its name, e.g. 6 -> 'INT32'."""
    entry = mavlink.enums["MAV_PARAM_TYPE"].get(mav_type)
    return f"TYPE({mav_type})" if entry is None else entry.name.removeprefix("MAV_PARAM_TYPE_")


def param_to_wire(value: float, mav_type: int, *, bytewise: bool) -> float:
    """A parameter's value as PARAM_SET / PARAM_VALUE carry it: floats as they are, integers
    cast (ArduPilot, PARAM_ENCODE_C_CAST) or as their bytes (PX4, PARAM_ENCODE_BYTEWISE)."""
    if mav_type == mavlink.MAV_PARAM_TYPE_REAL32:
        return float(struct.unpack("<f", struct.pack("<f", value))[0])
    if not bytewise:
        return float(round(value))
    return float(struct.unpack("<f", _int_bytes(round(value), mav_type))[0])


def param_from_wire(raw: float, mav_type: int, *, bytewise: bool) -> float:
    """The value a PARAM_VALUE means (the inverse of `param_to_wire`)."""
    if mav_type == mavlink.MAV_PARAM_TYPE_REAL32 or not bytewise:
        return float(raw)
    signed = mav_type in _SIGNED_TYPES
    width = _INT_WIDTHS.get(mav_type, 4)
    data = struct.pack("<f", raw)[:width]
    return float(int.from_bytes(data, "little", signed=signed))


def param_id(raw: bytes | str) -> str:
    """A PARAM_VALUE's `param_id` as text (16 characters, NUL-padded when shorter)."""
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", errors="replace")
    return raw.split("\x00", 1)[0]


_INT_WIDTHS = {
    mavlink.MAV_PARAM_TYPE_UINT8: 1,
    mavlink.MAV_PARAM_TYPE_INT8: 1,
    mavlink.MAV_PARAM_TYPE_UINT16: 2,
    mavlink.MAV_PARAM_TYPE_INT16: 2,
    mavlink.MAV_PARAM_TYPE_UINT32: 4,
    mavlink.MAV_PARAM_TYPE_INT32: 4,
}
_SIGNED_TYPES = frozenset(
    {mavlink.MAV_PARAM_TYPE_INT8, mavlink.MAV_PARAM_TYPE_INT16, mavlink.MAV_PARAM_TYPE_INT32}
)


def _int_bytes(value: int, mav_type: int) -> bytes:
    """An integer parameter's bytes in the float field, zero-padded (PX4's bytewise)."""
    width = _INT_WIDTHS.get(mav_type, 4)
    return value.to_bytes(width, "little", signed=mav_type in _SIGNED_TYPES).ljust(4, b"\x00")


def mav_type(name: str) -> int:
    """A MAV_TYPE by its name in lower case without the prefix, e.g. 'hexarotor' -> 13."""
    return int(getattr(mavlink, f"MAV_TYPE_{name.upper()}"))


def mav_type_name(number: int) -> str:
    """A MAV_TYPE's name as the mission spells it, e.g. 1 -> 'fixed_wing'."""
    entry = mavlink.enums["MAV_TYPE"].get(number)
    return f"mav_type_{number}" if entry is None else entry.name.removeprefix("MAV_TYPE_").lower()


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


def replayed(f: Frame) -> Frame:
    return Frame(FrameKind.REPLAYED, f.raw, f.sysid, f.compid, f.seq)


def frame_of(m: Any) -> Frame:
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
    if kind is not FrameKind.GARBAGE and len(raw) >= V2_HEADER.size and raw[0] == V2_MAGIC:
        _, _, _, _, seq, sysid, compid, _, _ = V2_HEADER.unpack_from(raw)
        return Frame(kind, raw, sysid, compid, seq)
    if kind is not FrameKind.GARBAGE and len(raw) >= 6 and raw[0] == V1_MAGIC:
        return Frame(kind, raw, raw[3], raw[4], raw[2])  # magic, len, seq, sysid, compid
    return Frame(kind, raw, 0, 0, 0)
