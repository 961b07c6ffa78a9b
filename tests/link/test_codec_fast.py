"""The codec's fast paths give exactly what pymavlink gives, on random and damaged input."""

from __future__ import annotations

import itertools
import struct
from typing import Any

from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import ardupilotmega as mavlink
from pymavlink.generator.mavcrc import x25crc

from bee_gcs.link import codec
from bee_gcs.link.codec import Codec, Frame, FrameKind
from bee_gcs.link.codec.fast import FAST_MESSAGES
from bee_gcs.link.codec.frames import frame_of

# The fast messages, and two that always go to pymavlink (a char array; not in the table).
_TYPES = [mavlink.mavlink_map[codec.message_id(name)] for name in FAST_MESSAGES] + [
    mavlink.MAVLink_statustext_message,
    mavlink.MAVLink_command_long_message,
]

_INTS = {
    "uint8_t": (0, 2**8 - 1),
    "int8_t": (-(2**7), 2**7 - 1),
    "uint16_t": (0, 2**16 - 1),
    "int16_t": (-(2**15), 2**15 - 1),
    "uint32_t": (0, 2**32 - 1),
    "int32_t": (-(2**31), 2**31 - 1),
    "uint64_t": (0, 2**64 - 1),
    "int64_t": (-(2**63), 2**63 - 1),
}


def _value(fieldtype: str) -> st.SearchStrategy[Any]:
    if fieldtype in _INTS:
        low, high = _INTS[fieldtype]
        # Zeros often, so that MAVLink 2 trims trailing payload bytes.
        return st.one_of(st.just(0), st.integers(low, high))
    if fieldtype == "float":
        return st.one_of(st.just(0.0), st.floats(allow_nan=False, width=32))
    if fieldtype == "char":
        return st.binary(max_size=50)
    raise AssertionError(fieldtype)


@st.composite
def _message(draw: st.DrawFn) -> Any:
    msgtype = draw(st.sampled_from(_TYPES))
    # array_lengths are in wire order, fieldtypes in the definition's (the constructor's).
    lengths = dict(zip(msgtype.ordered_fieldnames, msgtype.array_lengths, strict=True))
    args = []
    for name, fieldtype in zip(msgtype.fieldnames, msgtype.fieldtypes, strict=True):
        length = lengths[name]
        if length and fieldtype != "char":
            args.append(draw(st.lists(_value(fieldtype), min_size=length, max_size=length)))
        else:
            args.append(draw(_value(fieldtype)))
    return msgtype(*args)


class _Capture:
    def __init__(self) -> None:
        self.frame = b""

    def write(self, frame: bytes) -> None:
        self.frame = bytes(frame)


def _sender(sysid: int, compid: int, seq: int) -> Any:
    mav = mavlink.MAVLink(_Capture(), srcSystem=sysid, srcComponent=compid)
    mav.seq = seq
    return mav


def _packed(mav: Any, message: Any, *, mavlink1: bool = False) -> bytes:
    mav.send(message, force_mavlink1=mavlink1)
    return bytes(mav.file.frame)


def _reference() -> Any:
    """pymavlink alone, set up as the codec sets it up."""
    mav = mavlink.MAVLink(_Capture(), srcSystem=255, srcComponent=190)
    mav.robust_parsing = True
    return mav


def _reference_decode(mav: Any, data: bytes) -> list[Frame]:
    parsed = mav.parse_buffer(data)
    return [] if parsed is None else [frame_of(m) for m in parsed]


def _comparable(frame: Frame) -> tuple[Any, ...]:
    m = frame.msg
    if m is None:
        return (frame.kind, frame.raw, frame.sysid, frame.compid, frame.seq)
    h = m._header
    return (
        frame.kind,
        frame.raw,
        frame.sysid,
        frame.compid,
        frame.seq,
        type(m),
        m.to_dict(),
        (h.msgId, h.incompat_flags, h.compat_flags, h.mlen, h.seq, h.srcSystem, h.srcComponent),
        None if m._payload is None else bytes(m._payload),
        m._crc,
        m._signed,
        bytes(m.get_msgbuf()),
        m.get_srcSystem(),
        m.get_seq(),
    )


_damage = st.one_of(
    st.tuples(st.just("flip"), st.integers(0), st.integers(1, 255)),
    st.tuples(st.just("cut"), st.integers(0), st.just(0)),
    st.tuples(st.just("insert"), st.integers(0), st.integers(0, 255)),
    st.tuples(st.just("drop"), st.integers(0), st.just(0)),
)


def _apply(data: bytes, damage: list[tuple[str, int, int]]) -> bytes:
    buf = bytearray(data)
    for op, at, value in damage:
        if not buf:
            break
        i = at % len(buf)
        if op == "flip":
            buf[i] ^= value
        elif op == "cut":
            del buf[i:]
        elif op == "insert":
            buf.insert(i, value)
        else:
            del buf[i]
    return bytes(buf)


@settings(max_examples=300, deadline=None)
@given(
    messages=st.lists(_message(), min_size=1, max_size=6),
    sysid=st.integers(1, 254),
    compid=st.integers(0, 255),
    seq=st.integers(0, 255),
    damage=st.lists(_damage, max_size=3),
    cuts=st.lists(st.integers(0), max_size=4),
)
def test_decode_matches_pymavlink(
    messages: list[Any],
    sysid: int,
    compid: int,
    seq: int,
    damage: list[tuple[str, int, int]],
    cuts: list[int],
) -> None:
    sender = _sender(sysid, compid, seq)
    data = _apply(b"".join(_packed(sender, m) for m in messages), damage)
    # The same bytes in the same chunks (datagrams, or reads of a stream) to both.
    points = sorted({c % (len(data) + 1) for c in cuts} | {0, len(data)})
    chunks = [data[a:b] for a, b in itertools.pairwise(points)]
    ours, reference = Codec(sysid=255), _reference()
    for chunk in chunks:
        got = [_comparable(f) for f in ours.decode(chunk)]
        want = [_comparable(f) for f in _reference_decode(reference, chunk)]
        assert got == want
        assert ours._mav.buf_len() == reference.buf_len()
        assert ours._mav.expected_length == reference.expected_length
    assert ours._mav.total_bytes_received == reference.total_bytes_received
    assert ours._mav.total_packets_received == reference.total_packets_received


def test_clean_telemetry_frames_skip_pymavlink_parser() -> None:
    sender = _sender(9, 1, 250)
    data = b"".join(
        _packed(sender, mavlink.MAVLink_global_position_int_message(1, 2, 3, 4, 5, 6, 7, 8, 9))
        for _ in range(8)
    )
    ours = Codec(sysid=255)

    def refuse(data: bytes) -> None:
        raise AssertionError("pymavlink parser used")

    ours._mav.parse_buffer = refuse
    frames = ours.decode(data)
    assert [f.seq for f in frames] == [250, 251, 252, 253, 254, 255, 0, 1]
    assert all(f.kind is FrameKind.MESSAGE and f.msg.relative_alt == 5 for f in frames)


def test_longer_payload_than_known_is_cut_as_pymavlink_cuts_it() -> None:
    # A newer dialect's extension fields: pymavlink decodes what it knows.
    msgtype = mavlink.MAVLink_extended_sys_state_message
    payload = bytes([3, 2, 7, 7])
    header = struct.pack("<BBBBBBBHB", 0xFD, len(payload), 0, 0, 5, 4, 1, msgtype.id, 0)
    crc = x25crc(header[1:] + payload)
    crc.accumulate(bytes([msgtype.crc_extra]))
    frame = header + payload + struct.pack("<H", crc.crc)
    got = [_comparable(f) for f in Codec(sysid=255).decode(frame)]
    want = [_comparable(f) for f in _reference_decode(_reference(), frame)]
    assert got == want and got[0][6]["landed_state"] == 2


def test_signed_link_decodes_as_pymavlink() -> None:
    key = bytes(range(32))
    signed = Codec(sysid=1, compid=1, signing_key=key)
    data = signed.heartbeat() + Codec(sysid=1, compid=1).heartbeat() + signed.heartbeat()
    kinds = [f.kind for f in Codec(sysid=255, signing_key=key).decode(data)]
    assert kinds == [FrameKind.MESSAGE, FrameKind.BAD_SIGNATURE, FrameKind.MESSAGE]


def _pymavlink_setpoint(
    mav: Any,
    t_ms: int,
    target: tuple[int, int],
    lat_deg: float,
    lon_deg: float,
    alt_m: float,
    *,
    mavlink1: bool,
) -> bytes:
    return _packed(
        mav,
        mavlink.MAVLink_set_position_target_global_int_message(
            time_boot_ms=t_ms,
            target_system=target[0],
            target_component=target[1],
            coordinate_frame=mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
            type_mask=0x0DF8,
            lat_int=round(lat_deg * 1e7),
            lon_int=round(lon_deg * 1e7),
            alt=alt_m,
            vx=0.0,
            vy=0.0,
            vz=0.0,
            afx=0.0,
            afy=0.0,
            afz=0.0,
            yaw=0.0,
            yaw_rate=0.0,
        ),
        mavlink1=mavlink1,
    )


_setpoints = st.lists(
    st.tuples(
        st.integers(0, 2**32 - 1),
        st.tuples(st.integers(0, 255), st.integers(0, 255)),
        st.one_of(st.just(0.0), st.floats(-90, 90)),
        st.one_of(st.just(0.0), st.floats(-180, 180)),
        st.one_of(st.just(0.0), st.floats(-1000, 10000)),
    ),
    min_size=1,
    max_size=4,
)


@settings(max_examples=300, deadline=None)
@given(
    setpoints=_setpoints,
    sysid=st.integers(1, 255),
    compid=st.integers(0, 255),
    seq=st.integers(0, 255),
    signed=st.booleans(),
    heard_mavlink2=st.booleans(),
)
def test_setpoint_bytes_match_pymavlink(
    setpoints: list[tuple[int, tuple[int, int], float, float, float]],
    sysid: int,
    compid: int,
    seq: int,
    signed: bool,
    heard_mavlink2: bool,
) -> None:
    key = bytes(range(32)) if signed else None
    ours = Codec(sysid=sysid, compid=compid, signing_key=key, link_id=3)
    ours.mavlink2 = ours.mavlink2 or heard_mavlink2
    mavlink1 = not ours.mavlink2
    reference = _sender(sysid, compid, seq)
    ours._mav.seq = seq
    if key is not None:
        reference.signing.secret_key = key
        reference.signing.sign_outgoing = True
        reference.signing.link_id = 3
        reference.signing.timestamp = ours._mav.signing.timestamp
    for t_ms, target, lat_deg, lon_deg, alt_m in setpoints:
        ours._time_boot_ms = lambda t_ms=t_ms: t_ms  # type: ignore[method-assign]
        got = ours.position_target_global(
            target_system=target[0],
            target_component=target[1],
            lat_deg=lat_deg,
            lon_deg=lon_deg,
            rel_alt_m=alt_m,
        )
        expected = _pymavlink_setpoint(
            reference, t_ms, target, lat_deg, lon_deg, alt_m, mavlink1=mavlink1
        )
        assert got == expected
    assert ours._mav.seq == reference.seq
    assert ours._mav.total_bytes_sent == reference.total_bytes_sent
