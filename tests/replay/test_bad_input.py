"""Bad input never crashes replay: it is counted, skipped and reported; exit 2 if nothing valid."""

from __future__ import annotations

import json
import random
import struct
from pathlib import Path

import pytest

from bee_gcs.cli import main
from bee_gcs.errors import LogError
from bee_gcs.link.tlog import TlogReader
from bee_gcs.mission import Mission
from bee_gcs.replay import ReplayOptions, replay

from .logs import two_vehicle_flight

_GOOD_RECORDS = 2 * 22 + 2 * 20 + 1 + 1 + 2  # heartbeats, positions, GCS, gimbal, texts


def _records(data: bytes) -> list[tuple[int, int]]:
    """(offset, length) of every record of a clean log."""
    out, pos = [], 0
    while pos < len(data):
        magic, plen = data[pos + 8], data[pos + 9]
        size = 8 + (12 + plen if magic == 0xFD else 8 + plen)
        out.append((pos, size))
        pos += size
    return out


async def _run(path: Path, mission: Mission) -> dict:
    out = path.with_suffix(".json")
    await replay(path, mission, ReplayOptions(json_path=out))
    return json.loads(out.read_text())["runs"][0]


async def test_clean_log_has_no_bad_records(tmp_path: Path, hand_mission: Mission) -> None:
    path = two_vehicle_flight(hand_mission).write(tmp_path / "clean.tlog")
    run = await _run(path, hand_mission)
    assert run["source"]["records"] == _GOOD_RECORDS
    assert run["source"]["bad_records"] == 0


async def test_garbage_in_the_middle_is_skipped(tmp_path: Path, hand_mission: Mission) -> None:
    data = two_vehicle_flight(hand_mission).data()
    records = _records(data)
    rng = random.Random(3)
    # Garbage (with magic bytes in it) between records, and one record's payload flipped.
    cut = records[30][0]
    garbage = bytes(rng.randrange(256) for _ in range(500)) + b"\xfd\xfe\xfd" * 5
    off, size = records[60]
    corrupt = bytearray(data[off : off + size])
    corrupt[20] ^= 0xFF
    damaged = data[:cut] + garbage + data[cut:off] + bytes(corrupt) + data[off + size :]
    path = tmp_path / "garbage.tlog"
    path.write_bytes(damaged)
    run = await _run(path, hand_mission)
    assert run["source"]["bad_records"] == 2
    assert run["source"]["records"] == _GOOD_RECORDS - 1
    assert run["covered"] == 3


async def test_truncated_file(tmp_path: Path, hand_mission: Mission) -> None:
    data = two_vehicle_flight(hand_mission).data()
    path = tmp_path / "truncated.tlog"
    path.write_bytes(data[: len(data) - 7])  # the last record loses its tail
    run = await _run(path, hand_mission)
    assert run["source"]["bad_records"] == 1
    assert run["source"]["records"] == _GOOD_RECORDS - 1


async def test_timestamps_going_backwards(tmp_path: Path, hand_mission: Mission) -> None:
    data = bytearray(two_vehicle_flight(hand_mission).data())
    records = _records(bytes(data))
    for off, _ in records[50:53]:
        (t_us,) = struct.unpack_from(">Q", data, off)
        struct.pack_into(">Q", data, off, t_us - 30_000_000)  # 30 s into the past
    path = tmp_path / "backwards.tlog"
    path.write_bytes(bytes(data))
    run = await _run(path, hand_mission)
    assert run["source"]["timestamps_backwards"] == 3
    assert run["source"]["bad_records"] == 0
    assert run["covered"] == 3
    assert run["time_to_cover_all_s"] == pytest.approx(10.0)


@pytest.mark.parametrize(
    "content",
    [
        b"",
        b"this is not a tlog\n" * 100,
        bytes(random.Random(1).randrange(256) for _ in range(20000)),
    ],
    ids=["empty", "text", "random"],
)
async def test_not_a_tlog_is_a_log_error(
    tmp_path: Path, hand_mission: Mission, content: bytes
) -> None:
    path = tmp_path / "x.tlog"
    path.write_bytes(content)
    with pytest.raises(LogError, match=r"x\.tlog: no valid MAVLink frame"):
        await replay(path, hand_mission, ReplayOptions())


async def test_no_vehicle_is_a_log_error(tmp_path: Path, hand_mission: Mission) -> None:
    log = two_vehicle_flight(hand_mission)
    log.records = [r for r in log.records if r[1][5] == 255 or r[1][5] == 0xFF]  # GCS only
    path = log.write(tmp_path / "gcs-only.tlog")
    with pytest.raises(LogError, match="no autopilot HEARTBEAT"):
        await replay(path, hand_mission, ReplayOptions())


def test_cli_exit_2_names_the_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    mission = tmp_path / "m.yaml"
    from .conftest import HAND_MISSION

    mission.write_text(HAND_MISSION)
    path = tmp_path / "notes.tlog"
    path.write_text("hello\n")
    assert main(["replay", str(path), "--mission", str(mission)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "notes.tlog" in err[0]
    assert main(["replay", str(tmp_path / "missing.tlog"), "--mission", str(mission)]) == 2


def test_random_corruption_never_crashes(tmp_path: Path, hand_mission: Mission) -> None:
    data = two_vehicle_flight(hand_mission).data()
    rng = random.Random(7)
    for trial in range(20):
        damaged = bytearray(data)
        for _ in range(rng.randrange(1, 40)):
            damaged[rng.randrange(len(damaged))] = rng.randrange(256)
        cut = rng.randrange(len(damaged) // 2, len(damaged) + 1)
        path = tmp_path / f"r{trial}.tlog"
        path.write_bytes(bytes(damaged[:cut]))
        reader = TlogReader(path, chunk_bytes=300)  # small chunks: frames across chunk edges
        frames = list(reader)
        assert reader.records == len(frames) <= _GOOD_RECORDS
        assert all(f.frame[0] in (0xFD, 0xFE) for f in frames)


def test_cli_prints_the_summary(
    tmp_path: Path, hand_mission: Mission, capsys: pytest.CaptureFixture[str]
) -> None:
    from .conftest import HAND_MISSION

    mission = tmp_path / "m.yaml"
    mission.write_text(HAND_MISSION)
    tlog = two_vehicle_flight(hand_mission).write(tmp_path / "hand.tlog")
    out = tmp_path / "out.json"
    code = main(["replay", str(tlog), "--mission", str(mission), "--json", str(out)])
    assert code == 0
    printed = capsys.readouterr().out.strip().splitlines()
    assert printed == [
        f"hand.tlog: {_GOOD_RECORDS} records (0 bad, skipped), 21.0 s; vehicles 1, 2; "
        "covered 3/3 hotspots, all in 9.0 s of survey (10.0 s of mission)"
    ]
    assert json.loads(out.read_text())["mission"] == "replay-hand"
