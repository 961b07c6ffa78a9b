"""MAVLink 2 framing: the only module of bee-gcs that imports pymavlink.

pymavlink's generated `MAVLink` class is used as a codec only: one instance per
peer (its own parse state, sequence numbers and signing streams), fed bytes by
our transports and asked to pack messages. `time_boot_ms` and the other wire
details stay here; the rest of the link speaks keyword-named functions.
"""

from __future__ import annotations

import enum
import struct
import time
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


class FrameKind(enum.Enum):
    MESSAGE = "message"
    CRC_ERROR = "crc_error"
    BAD_SIGNATURE = "bad_signature"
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


class _Capture:
    """The `file` pymavlink writes packed frames to: we take them back."""

    def __init__(self) -> None:
        self.frame = b""

    def write(self, frame: bytes) -> None:
        self.frame = bytes(frame)


class Codec:
    """MAVLink 2 encoder and decoder for one peer. Not thread-safe; one per peer."""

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
        if signing_key is not None:
            if len(signing_key) != 32:
                raise ValueError("a MAVLink signing key is 32 bytes")
            signing = self._mav.signing
            signing.secret_key = signing_key
            signing.sign_outgoing = True
            signing.link_id = link_id
            signing.timestamp = int((time.time() - _SIGNING_EPOCH_UNIX_S) * 1e5)
            signing.allow_unsigned_callback = None  # unsigned frames are rejected

    @property
    def signing(self) -> bool:
        return self._mav.signing.secret_key is not None

    def decode(self, data: bytes) -> list[Frame]:
        """Every complete frame in `data` (partial frames wait for the next call)."""
        parsed = self._mav.parse_buffer(data)
        return [] if parsed is None else [_frame(m) for m in parsed]

    def _pack(self, message: Any) -> bytes:
        self._mav.send(message)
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
        """SET_POSITION_TARGET_GLOBAL_INT, position only, altitude relative to home."""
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
    if kind is not FrameKind.GARBAGE and len(raw) >= _V2_HEADER.size and raw[0] == 0xFD:
        _, _, _, _, seq, sysid, compid, _, _ = _V2_HEADER.unpack_from(raw)
        return Frame(kind, raw, sysid, compid, seq)
    return Frame(kind, raw, 0, 0, 0)


# -- dialect tables for the .tlog reader (added for replay; additive) ----------------------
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
