"""The Codec: one peer's MAVLink encoder and decoder (parse state, sequence, signing, version).

One of the three modules of `bee_gcs.link.codec`, the only place pymavlink is imported.
"""

from __future__ import annotations

import hashlib
import hmac
import time
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from bee_gcs.errors import LinkError
from bee_gcs.link.codec import fast
from bee_gcs.link.codec.frames import (
    V2_MAGIC,
    V2_OVERHEAD,
    Frame,
    FrameKind,
    frame_of,
    replayed,
)
from bee_gcs.link.codec.plans import PlanFrames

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
_SIGNED = 0x01  # MAVLINK_IFLAG_SIGNED
_SIGNATURE_LEN = 13  # link id (1), timestamp (6), signature (6)
_NEW_STREAM_MAX_AGE = 60 * 100_000  # a new signing stream may start a minute in the past


class _Capture:
    """The `file` pymavlink writes packed frames to: we take them back."""

    def __init__(self) -> None:
        self.frame = b""

    def write(self, frame: bytes) -> None:
        self.frame = bytes(frame)


class Codec(PlanFrames):
    """MAVLink encoder and decoder for one peer. Not thread-safe; one per peer.

    The mission protocol's encoders come from `PlanFrames` (codec/plans.py).
    """

    def __init__(
        self,
        *,
        sysid: int,
        compid: int = mavlink.MAV_COMP_ID_MISSIONPLANNER,
        signing_key: bytes | None = None,
        link_id: int = 0,
        streams: dict[tuple[int, int, int], int] | None = None,
    ) -> None:
        self._out = _Capture()
        self._mav = mavlink.MAVLink(self._out, srcSystem=sysid, srcComponent=compid)
        self._mav.robust_parsing = True
        self._boot_monotonic_s = time.monotonic()
        self.mavlink2 = signing_key is not None  # what we send; switched on by the peer's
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
            if streams is not None:
                # Shared by every peer of a connection (as ArduPilot shares them over its
                # channels): a frame replayed from another address is as old there too.
                signing.stream_timestamps = streams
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
        frames, pos = fast.decode_front(data)
        if pos:  # leave pymavlink as its own parse of these frames would have
            self.mavlink2 = True
            mav.total_packets_received += len(frames)
            mav.total_bytes_received += pos
            mav.expected_length = V2_OVERHEAD
        if pos < len(data):
            frames.extend(self._parse(data[pos:]))
        return frames

    def _parse(self, data: bytes) -> list[Frame]:
        parsed = self._mav.parse_buffer(data)
        if parsed is None:
            return []
        frames = [frame_of(m) for m in parsed]
        for f in frames:
            if f.kind is FrameKind.MESSAGE and f.raw[0] == V2_MAGIC:
                self.mavlink2 = True
        if self._replays:
            frames = [replayed(f) if f.raw in self._replays else f for f in frames]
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

    def param_request_read(self, *, target_system: int, target_component: int, name: str) -> bytes:
        return self._pack(
            mavlink.MAVLink_param_request_read_message(
                target_system=target_system,
                target_component=target_component,
                param_id=name.encode(),
                param_index=-1,
            )
        )

    def param_set(
        self,
        *,
        target_system: int,
        target_component: int,
        name: str,
        wire_value: float,
        mav_type: int,
    ) -> bytes:
        """PARAM_SET with the value already encoded for the autopilot (`param_to_wire`)."""
        return self._pack(
            mavlink.MAVLink_param_set_message(
                target_system=target_system,
                target_component=target_component,
                param_id=name.encode(),
                param_value=wire_value,
                param_type=mav_type,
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
            payload = fast.SETPOINT.unpacker.pack(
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
            frame = fast.pack_unsigned(
                fast.SETPOINT, payload, seq=mav.seq, sysid=mav.srcSystem, compid=mav.srcComponent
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
