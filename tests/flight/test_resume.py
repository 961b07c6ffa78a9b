"""Surviving our own death (issue 21): fly's journal, and `fly --resume DIR --take-back`.

`fly` runs as the operator runs it, a subprocess, against a stub started on its
own, which keeps running while fly is killed with SIGKILL and started again.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import subprocess
import sys
from collections import Counter
from collections.abc import AsyncIterator
from pathlib import Path

import pytest

from bee_gcs import coverage as cov
from bee_gcs.flight import journal
from bee_gcs.mission_file import load_mission
from sitl_stub.process import Stub, free_udp_port, open_stub
from tests.flight.helpers import ROOT, read_metrics, until
from tests.flight.test_fly import home_of
from tests.flight.test_operator import SMALL, start_gcs

_SPEEDUP = "5"


def covered_rows(folder: Path) -> Counter[int]:
    """How many times the journal in `folder` says each hotspot row was covered."""
    path = folder / "journal.jsonl"
    if not path.exists():
        return Counter()
    return Counter(e.data["row"] for e in journal.read(path).of("covered"))


async def covered_now(folder: Path) -> Counter[int]:
    return covered_rows(folder)


def bee_gcs(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "bee_gcs", *args],
        capture_output=True,
        text=True,
        timeout=60,
        env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"},
        check=False,
    )


# Slow descents: the vehicles their failsafe sends home are still in the air after a
# first --resume without --take-back has left them to it.
_SLOW = {
    "ardupilot": ("RTL", ("--param", "WPNAV_SPEED_DN=20", "--param", "LAND_SPEED=20")),
    "px4": ("AUTO.RTL", ("--param", "MPC_Z_VEL_MAX_DN=0.2", "--param", "MPC_LAND_SPEED=0.2")),
}


@contextlib.asynccontextmanager
async def killed_mid_survey(
    folder: Path, *, autopilot: str = "ardupilot", extra_args: tuple[str, ...] = ()
) -> AsyncIterator[tuple[Stub, tuple[str, ...]]]:
    """The small mission flown by `fly` into `folder` against a stub of its own, and fly
    killed with SIGKILL once some hotspots are placed, not all; yields the stub (still
    running) and the --connect arguments for the next session."""
    mission = load_mission(SMALL)
    n = len(mission.hotspots)
    port = free_udp_port()
    connect = ("--connect", f"udpin:127.0.0.1:{port}", "--speedup", _SPEEDUP, "--quiet")
    async with open_stub(
        vehicles=mission.vehicles.count, gcs=f"udpout:127.0.0.1:{port}",
        autopilot=autopilot, speedup=float(_SPEEDUP), fast_boot=True, home=home_of(mission),
        extra_args=extra_args,
    ) as stub:  # fmt: skip
        first = await start_gcs(str(SMALL), *connect, "--out", str(folder))
        try:
            await until(
                lambda: covered_now(folder),
                lambda rows: 1 <= len(rows) < n - 1,
                timeout_s=120,
                every_s=0.1,
            )
        finally:
            first.kill()
            await first.wait()
        yield stub, connect


@pytest.mark.slow
# Its own deadlines add up to 8 minutes; alone on a quiet machine it takes 83-150 s, past
# the suite's 120 s default (it failed there once in the full suite).
@pytest.mark.timeout(480)
@pytest.mark.parametrize("autopilot", ["ardupilot", "px4"])
async def test_resume_after_kill_9_places_every_hotspot_once(
    autopilot: str, tmp_path: Path
) -> None:
    n = len(load_mission(SMALL).hotspots)
    rtl, slow = _SLOW[autopilot]
    async with killed_mid_survey(tmp_path, autopilot=autopilot, extra_args=slow) as (
        stub,
        connect,
    ):
        before = covered_rows(tmp_path)
        await until(
            lambda: asyncio.gather(*(stub.query(s) for s in stub.sysids)),
            lambda truths: all(t["mode"] == rtl for t in truths),
            every_s=0.1,
        )
        # Their own failsafe has them on the way home: theirs, unless the operator says.
        left = await start_gcs("--resume", str(tmp_path), *connect)
        async with asyncio.timeout(120):
            _, said = await left.communicate()
        assert left.returncode == 2, said.decode()[-3000:]
        assert (
            "no vehicle to take back: on their own failsafe: "
            f"vehicles 1 ({rtl}), 2 ({rtl}), 3 ({rtl})" in said.decode()
        )
        truth = [await stub.query(s) for s in stub.sysids]
        assert all(t["mode"] == rtl and t["armed"] for t in truth), truth
        assert not journal.read(tmp_path / "journal.jsonl").finished
        # --take-back, and it finishes.
        second = await start_gcs("--resume", str(tmp_path), "--take-back", *connect)
        async with asyncio.timeout(240):
            out, err = await second.communicate()
        assert second.returncode == 0, err.decode()[-3000:]
        truth = [await stub.query(s) for s in stub.sysids]
    assert "flight complete" in out.decode()
    assert "taken back into the plan (was" in err.decode(), err.decode()[-3000:]
    assert all(t["landed"] and not t["armed"] for t in truth), truth
    # Every hotspot placed once, whoever placed it: none again after the resume.
    rows = covered_rows(tmp_path)
    assert set(rows) == set(range(n)) and set(rows.values()) == {1}, rows
    assert set(before) <= set(rows)
    (run,) = read_metrics(tmp_path)["runs"]
    assert run["status"] == "completed" and run["covered"] == n, run
    read = journal.read(tmp_path / "journal.jsonl")
    assert [e.data["session"] for e in read.of("flight")] == [1, 2, 3]
    seqs = [e.seq for e in read.events]
    assert seqs == list(range(1, len(seqs) + 1))
    # One tlog for both sessions, which replay still reads.
    replayed = bee_gcs("replay", str(tmp_path / "flight.tlog"), "--mission", str(SMALL))
    assert replayed.returncode in (0, 1), replayed.stderr
    # Finished now: a second --resume is refused with its one line.
    again = bee_gcs("fly", "--resume", str(tmp_path))
    assert again.returncode == 2
    assert "that flight ended (completed: all hotspots covered): nothing to resume" in again.stderr


@pytest.mark.slow
@pytest.mark.timeout(480)
async def test_resume_take_back_flies_the_vehicles_their_failsafe_landed(tmp_path: Path) -> None:
    mission = load_mission(SMALL)
    n = len(mission.hotspots)
    async with killed_mid_survey(tmp_path) as (stub, connect):
        before = covered_rows(tmp_path)
        # Their GCS-loss failsafe brings every one home and lands it.
        await until(
            lambda: asyncio.gather(*(stub.query(s) for s in stub.sysids)),
            lambda truths: all(t["landed"] and not t["armed"] for t in truths),
            timeout_s=180,
            every_s=0.2,
        )
        second = await start_gcs("--resume", str(tmp_path), "--take-back", *connect)
        async with asyncio.timeout(240):
            out, err = await second.communicate()
        assert second.returncode == 0, err.decode()[-3000:]
        truth = [await stub.query(s) for s in stub.sysids]
    said = err.decode()
    relaunched = said.count("taken back into the plan (was on the ground)")
    assert relaunched == mission.vehicles.count, said[-3000:]
    assert "flight complete" in out.decode()
    assert all(t["landed"] and not t["armed"] for t in truth), truth
    rows = covered_rows(tmp_path)
    assert set(rows) == set(range(n)) and set(rows.values()) == {1}, rows
    assert set(before) <= set(rows)


def _journal(folder: Path, *lines: str) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "journal.jsonl"
    path.write_text("".join(lines))
    return path


def _flight_line(mission: Path, sha: str | None = None) -> str:
    doc = {
        "seq": 1, "t_s": 0.0, "event": "flight", "mission": str(mission),
        "mission_sha256": sha or journal.mission_sha256(mission), "seed": 0,
        "speedup": 5.0, "zero_unix_s": 0.0, "session": 1,
    }  # fmt: skip
    return json.dumps(doc) + "\n"


def _covered_line(seq: int, row: int) -> str:
    doc = {"seq": seq, "t_s": 50.0, "event": "covered", "row": row, "index": 0, "step": 3}
    return json.dumps(doc) + "\n"


def test_a_torn_last_line_is_counted_and_skipped(tmp_path: Path) -> None:
    path = _journal(
        tmp_path, _flight_line(SMALL), _covered_line(2, 0), '{"seq": 3, "t_s": 51.0, "ev'
    )
    read = journal.read(path)
    assert read.torn == 1 and [e.event for e in read.events] == ["flight", "covered"]
    fresh = cov.for_mission(load_mission(SMALL), n_vehicles=3, searching=False)
    state = journal.rebuild(fresh, [*read.events, *read.events])  # twice: still once
    assert state.covered.tolist()[:2] == [True, False]
    assert state.covered_t_s[0] == 50.0 and state.covered_step[0] == 3


def test_a_corrupt_middle_line_is_one_error_naming_file_and_line(tmp_path: Path) -> None:
    path = _journal(tmp_path, _flight_line(SMALL), "garbage\n", _covered_line(3, 0))
    with pytest.raises(journal.JournalError, match=rf"^{path}:2: journal: not an event"):
        journal.read(path)
    refused = bee_gcs("fly", "--resume", str(tmp_path))
    assert refused.returncode == 2 and f"{path}:2: journal: not an event" in refused.stderr


def test_resume_refuses_another_mission_a_folder_without_journal_and_take_back_alone(
    tmp_path: Path,
) -> None:
    _journal(tmp_path / "flight", _flight_line(SMALL, sha="0" * 64), _covered_line(2, 0))
    other = bee_gcs("fly", str(SMALL), "--resume", str(tmp_path / "flight"))
    assert other.returncode == 2
    assert "flown with another mission" in other.stderr and "Traceback" not in other.stderr
    (tmp_path / "empty").mkdir()
    empty = bee_gcs("fly", "--resume", str(tmp_path / "empty"))
    assert empty.returncode == 2 and "no journal.jsonl there" in empty.stderr
    alone = bee_gcs("fly", str(SMALL), "--take-back")
    assert alone.returncode == 2 and "--take-back: needs --resume FLIGHT_DIR" in alone.stderr
