"""The streaming .tlog reader: MAVLink 1 and 2, signed frames, unknown ids, decoders."""

from __future__ import annotations

import struct
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav2

from bee_gcs.link import codec
from bee_gcs.link.tlog import TlogReader, TlogWriter, decoder
from bee_gcs.mission import Mission

from .logs import T0_UNIX_S, LogBuilder, _Capture


def test_v1_and_v2_frames_round_trip_through_the_writer(
    tmp_path: Path, hand_mission: Mission
) -> None:
    log = LogBuilder(hand_mission)
    frames = [
        log.heartbeat(0.0, 1, version=1),
        log.position(0.5, 1, (3, 4), version=1),
        log.heartbeat(1.0, 2),
        log.position(1.5, 2, (7, 8)),
    ]
    path = tmp_path / "w.tlog"
    with TlogWriter(path) as writer:
        for t_s, frame in log.records:
            writer.write(frame, t_unix_s=T0_UNIX_S + t_s)
    got = list(TlogReader(path))
    assert [f.frame for f in got] == frames
    assert [f.sysid for f in got] == [1, 1, 2, 2]
    assert [f.t_unix_s - T0_UNIX_S for f in got] == pytest.approx([0.0, 0.5, 1.0, 1.5])
    assert got[0].frame[0] == 0xFE and got[2].frame[0] == 0xFD


def test_signed_frames_and_unknown_ids(tmp_path: Path) -> None:
    out = _Capture()
    mav = mav2.MAVLink(out, srcSystem=4, srcComponent=1)
    mav.signing.secret_key = bytes(range(32))
    mav.signing.sign_outgoing = True
    mav.signing.link_id = 0
    mav.signing.timestamp = 1
    mav.heartbeat_send(2, 3, 0, 0, 0)
    signed = out.frame
    assert signed[2] & 1 and len(signed) == 12 + 9 + 13
    # A frame with an id no dialect has (its CRC cannot be checked): stepped over.
    unknown = bytearray(signed[:-13])
    unknown[2] = 0  # unsigned
    unknown[7:10] = (0xFFFF00).to_bytes(3, "little")
    path = tmp_path / "s.tlog"
    ts = struct.pack(">Q", int(T0_UNIX_S * 1e6))
    path.write_bytes(ts + signed + ts + bytes(unknown) + ts + signed)
    reader = TlogReader(path)
    got = list(reader)
    assert [f.frame for f in got] == [signed, signed]
    assert reader.unknown_messages == 1 and reader.bad_records == 0


@pytest.mark.parametrize(
    ("name", "fields"),
    [
        (
            "HEARTBEAT",
            dict(
                type=2,
                autopilot=3,
                base_mode=209,
                custom_mode=4,
                system_status=4,
                mavlink_version=3,
            ),
        ),
        (
            "GLOBAL_POSITION_INT",
            dict(
                time_boot_ms=5,
                lat=-34653000,
                lon=-622159000,
                alt=90000,
                relative_alt=30000,
                vx=1,
                vy=-2,
                vz=0,
                hdg=0,
            ),
        ),
        ("STATUSTEXT", dict(severity=2, text=b"Battery Failsafe", id=0, chunk_seq=0)),
        (
            "SYS_STATUS",
            dict(
                onboard_control_sensors_present=1,
                onboard_control_sensors_enabled=1,
                onboard_control_sensors_health=1,
                load=0,
                voltage_battery=12000,
                current_battery=-1,
                battery_remaining=73,
                drop_rate_comm=0,
                errors_comm=0,
                errors_count1=0,
                errors_count2=0,
                errors_count3=0,
                errors_count4=0,
            ),
        ),
        (
            "BATTERY_STATUS",
            dict(
                id=0,
                battery_function=0,
                type=0,
                temperature=0,
                voltages=[0] * 10,
                current_battery=0,
                current_consumed=0,
                energy_consumed=0,
                battery_remaining=42,
            ),
        ),
        ("EXTENDED_SYS_STATE", dict(vtol_state=0, landed_state=2)),
        ("COMMAND_ACK", dict(command=400, result=4)),
    ],
)
def test_decoders_agree_with_pymavlink(tmp_path: Path, name: str, fields: dict) -> None:
    out = _Capture()
    mav = mav2.MAVLink(out, srcSystem=1, srcComponent=1)
    message = getattr(mav2, f"MAVLink_{name.lower()}_message")(**fields)
    mav.send(message)
    path = tmp_path / "d.tlog"
    path.write_bytes(struct.pack(">Q", 0) + out.frame)
    (frame,) = list(TlogReader(path))
    assert frame.msgid == codec.message_id(name)
    values = decoder(name)(frame.payload)
    expected = mav2.MAVLink(None).decode(bytearray(out.frame))
    flat = []
    for field in expected.ordered_fieldnames:
        value = getattr(expected, field)
        flat.extend(value if isinstance(value, list) else [value])
    for got, want in zip(values, flat, strict=False):
        if isinstance(got, bytes):
            assert got.rstrip(b"\0").decode() == want
        else:
            assert got == want


def test_wanted_filters_but_counts_everything(tmp_path: Path, hand_mission: Mission) -> None:
    log = LogBuilder(hand_mission)
    for k in range(5):
        log.heartbeat(k, 1)
        log.position(k + 0.5, 1, (k, k))
    path = log.write(tmp_path / "f.tlog")
    reader = TlogReader(path, wanted={codec.message_id("GLOBAL_POSITION_INT")})
    assert len(list(reader)) == 5 and reader.records == 10


def test_memory_stays_at_a_chunk_whatever_the_file_size(tmp_path: Path) -> None:
    import tracemalloc

    out = _Capture()
    mav = mav2.MAVLink(out, srcSystem=1, srcComponent=1)
    mav.attitude_send(1, 0.1, 0.2, 0.3, 0.0, 0.0, 0.0)
    record = struct.pack(">Q", int(T0_UNIX_S * 1e6)) + out.frame
    path = tmp_path / "big.tlog"
    path.write_bytes(record * 30_000)  # ~1.4 MB: 20 chunks
    chunk = 64 * 1024
    reader = TlogReader(path, wanted={codec.message_id("GLOBAL_POSITION_INT")}, chunk_bytes=chunk)
    tracemalloc.start()
    try:
        assert list(reader) == []
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert reader.records == 30_000
    assert peak < 8 * chunk  # a few chunks (the chunk, the buffer, its bit-reversed copy)
