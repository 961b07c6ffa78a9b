"""A damaged onboard log is read up to the damage and the damage counted; never a traceback.

The logs are written by a real stub process (`--onboard-log`), then cut short or
overwritten in the middle, as an SD card pulled mid-write or a bad sector leaves them.
"""

from __future__ import annotations

import asyncio
import json
import time
from pathlib import Path

import pytest

from bee_gcs.errors import LogError
from bee_gcs.mission import Mission
from bee_gcs.replay import ReplayOptions, replay
from sitl_stub.process import free_udp_port, open_stub

_MIN_BYTES = 20_000  # some thousand records: a few seconds of the stub at 5x


async def _stub_logs(directory: Path, autopilot: str, suffix: str) -> list[Path]:
    port = free_udp_port()
    async with open_stub(
        vehicles=2,
        autopilot=autopilot,
        gcs=f"udpout:127.0.0.1:{port}",
        speedup=5.0,
        fast_boot=True,
        home=(0.0, 0.0, 10.0),
        extra_args=("--onboard-log", str(directory)),
    ):
        deadline = time.monotonic() + 60.0
        logs = [directory / f"sysid1{suffix}", directory / f"sysid2{suffix}"]
        while not all(p.exists() and p.stat().st_size >= _MIN_BYTES for p in logs):
            assert time.monotonic() < deadline, "the stub wrote no onboard logs"
            await asyncio.sleep(0.2)
    return logs


async def _replayed(path: Path, mission: Mission, out: Path) -> dict:
    await replay([path], mission, ReplayOptions(json_path=out))
    return _run(out)["runs"][0]["source"]


def _run(path: Path) -> dict:
    return json.loads(path.read_text())


@pytest.mark.parametrize(("autopilot", "suffix"), [("ardupilot", ".bin"), ("px4", ".ulg")])
async def test_truncated_and_corrupted_onboard_logs_are_read_up_to_the_damage(
    tmp_path: Path, hand_mission: Mission, autopilot: str, suffix: str
) -> None:
    whole, _ = await _stub_logs(tmp_path / "logs", autopilot, suffix)
    data = whole.read_bytes()
    half = len(data) // 2
    truncated = tmp_path / f"truncated{suffix}"
    truncated.write_bytes(data[: half + 7])  # cut inside a record
    corrupted = tmp_path / f"corrupted{suffix}"
    corrupted.write_bytes(data[:half] + bytes(range(256)) * 3 + data[half + 768 :])

    intact = await _replayed(whole, hand_mission, tmp_path / "whole.json")
    cut = await _replayed(truncated, hand_mission, tmp_path / "cut.json")
    broken = await _replayed(corrupted, hand_mission, tmp_path / "broken.json")

    assert intact["bad_records"] == intact["bad_bytes"] == 0
    assert cut["bad_records"] == 1 and cut["bad_bytes"] > 0
    assert broken["bad_records"] >= 1 and broken["bad_bytes"] >= 768 - 256
    # Everything before the damage was read: about half of the records, not none.
    for damaged in (cut, broken):
        assert 0.4 * intact["records"] < damaged["records"] <= intact["records"]
        assert damaged["files"][0]["kind"] == suffix[1:]


@pytest.mark.parametrize("suffix", [".bin", ".ulg"])
async def test_a_file_that_is_no_onboard_log_is_one_line_naming_it(
    tmp_path: Path, hand_mission: Mission, suffix: str
) -> None:
    for name, data in (("garbage", b"not a log " * 100), ("empty", b"")):
        path = tmp_path / f"{name}{suffix}"
        path.write_bytes(data)
        with pytest.raises(LogError) as raised:
            await replay([path], hand_mission, ReplayOptions())
        assert str(path) in str(raised.value)
        assert "\n" not in str(raised.value)
