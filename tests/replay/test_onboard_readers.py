"""The fast paths of onboard-log replay read what the libraries read.

A ULog's wanted topics read as numpy blocks (link.ulog_blocks) are pyulog's values;
the MAVLink frames packed by struct and numpy (link.codec.packing) are pymavlink's
bytes, so a replay of an onboard log is the one it was before they were fast.
"""

from __future__ import annotations

import random
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink
from pyulog import ULog

from bee_gcs.link import codec
from bee_gcs.link.ulog import _FIELDS
from bee_gcs.link.ulog_blocks import read_columns

REAL_ULOG = Path(__file__).resolve().parents[1] / "fixtures" / "real" / "px4-1.16-dev.ulg"


def _pymavlink_frame(sysid: int, name: str, fields: dict[str, Any]) -> bytes:
    cls = mavlink.mavlink_map[codec.message_id(name)]
    lengths = dict(zip(cls.ordered_fieldnames, cls.array_lengths, strict=True))
    values: dict[str, Any] = {
        f: b"" if t == "char" else ([0] * lengths[f] if lengths[f] else 0)
        for f, t in zip(cls.fieldnames, cls.fieldtypes, strict=True)
    }
    values.update(fields)
    return bytes(cls(**values).pack(mavlink.MAVLink(None, srcSystem=sysid, srcComponent=1)))


def _rows(name: str, rng: random.Random, n: int) -> list[dict[str, int]]:
    def one() -> dict[str, int]:
        if name == "GLOBAL_POSITION_INT":
            return {
                "lat": rng.randint(-900_000_000, 900_000_000),
                "lon": rng.choice([0, rng.randint(-1_800_000_000, 1_800_000_000)]),
                "relative_alt": rng.choice([0, rng.randint(-100_000, 100_000)]),
                "hdg": rng.choice([65535, 0, rng.randint(0, 35999)]),
            }
        if name == "BATTERY_STATUS":  # mostly zero: the payload's trailing zeros are trimmed
            return {"battery_remaining": rng.choice([0, rng.randint(0, 100)])}
        return {
            "custom_mode": rng.choice([0, rng.randint(0, 2**32 - 1)]),
            "type": 2,
            "autopilot": rng.choice([3, 12]),
            "base_mode": rng.choice([0, 1, 129]),
            "system_status": rng.choice([0, 4]),
            "mavlink_version": 3,
        }

    return [one() for _ in range(n)]


@pytest.mark.parametrize("name", ["GLOBAL_POSITION_INT", "BATTERY_STATUS", "HEARTBEAT"])
def test_frames_packed_here_are_pymavlinks_bytes(name: str) -> None:
    rng = random.Random(23)
    for n in (1, 7, 500):
        rows = _rows(name, rng, n)
        sysid = rng.randint(1, 255)
        want = [_pymavlink_frame(sysid, name, row) for row in rows]
        columns = {f: [row[f] for row in rows] for f in rows[0]}
        assert codec.frames_bytes(sysid, 1, name, columns) == want
        assert [codec.frame_bytes(sysid, 1, name, **row) for row in rows] == want


def test_the_ulog_blocks_are_pyulogs_values_on_a_real_px4_log() -> None:
    read = read_columns(REAL_ULOG, _FIELDS)
    assert read is not None  # a whole, undamaged log: read here, not handed to pyulog
    ulog = ULog(str(REAL_ULOG), list(_FIELDS))
    theirs = {d.name: d.data for d in ulog.data_list if d.multi_id == 0}
    assert sorted(read.topics) == sorted(theirs)
    for topic, columns in read.topics.items():
        assert columns, topic
        for field, values in columns.items():
            assert values.dtype == theirs[topic][field].dtype, (topic, field)
            assert np.array_equal(values, theirs[topic][field]), (topic, field)
    assert read.parameters["MAV_SYS_ID"] == ulog.initial_parameters["MAV_SYS_ID"]
    assert read.last_timestamp_us == ulog.last_timestamp


def test_a_ulog_cut_mid_message_is_left_to_pyulog(tmp_path: Path) -> None:
    cut = tmp_path / "cut.ulg"
    cut.write_bytes(REAL_ULOG.read_bytes()[:-7])
    assert read_columns(cut, _FIELDS) is None


def test_reading_a_long_ulog_holds_its_wanted_columns_not_the_file(tmp_path: Path) -> None:
    """pyulog held the file and every record of the topics, and replay a fact object per
    record on top (2.5 times the file); the block reader holds the wanted fields' columns
    (0.9 times this file, less the longer the log)."""
    import tracemalloc

    from bee_gcs.link.onboard import OnboardReader
    from tools.bench_onboard import long_ulog

    path = tmp_path / "long.ulg"
    long_ulog(path, copies=20)
    reader = OnboardReader(path)
    tracemalloc.start()
    try:
        frames = sum(1 for _ in reader)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert frames > 40_000 and reader.bad_records == 0
    assert peak < path.stat().st_size, (peak, path.stat().st_size)
