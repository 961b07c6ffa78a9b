"""What `fly` says at its end, as the operator runs it (`python -m bee_gcs fly --sitl`):
a flight that missed its goal exits 1 and says why, counted as a search counts."""

from __future__ import annotations

import asyncio
import json
import re
import signal
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from bee_gcs.geo import cell_to_wgs84
from bee_gcs.mission_file import load_mission
from sitl_stub.process import free_udp_port, open_stub
from tests.flight.helpers import read_metrics
from tests.flight.test_fly import home_of
from tests.flight.test_operator import start_gcs, wait_for_line

# Whole flights whose own deadlines pass the suite's 120 s default on a loaded machine.
pytestmark = [pytest.mark.slow, pytest.mark.timeout(480)]

# The small mission with rough estimates: a search, cut short by its flight time limit.
_SEARCH = """\
name: small-search
grid: {size: [40, 40], cell_m: 10.0}
start: [20, 0]
sensing: {detect_radius_m: 30, p_detect: 0.8}
hotspots:
  - {x: 8, y: 12, sigma_m: 20}
  - {x: 30, y: 10, sigma_m: 20}
  - {x: 20, y: 22, sigma_m: 20}
  - {x: 5, y: 35, sigma_m: 20}
vehicles: {count: 2}
limits: {max_flight_time_s: 15}
"""


def write_search(folder: Path) -> tuple[Path, Path]:
    """The mission file and a truth file (the estimates' own places) beside it."""
    mission_path = folder / "small-search.yaml"
    mission_path.write_text(_SEARCH, encoding="utf-8")
    mission = load_mission(mission_path)
    lat, lon = cell_to_wgs84(mission, np.array([[h.x, h.y] for h in mission.hotspots]))
    features = [
        {"type": "Feature", "properties": {}, "geometry": {"type": "Point", "coordinates": [b, a]}}
        for a, b in zip(lat.tolist(), lon.tolist(), strict=True)
    ]
    truth_path = folder / "truth.geojson"
    truth_path.write_text(json.dumps({"type": "FeatureCollection", "features": features}))
    return mission_path, truth_path


def sizes(folder: Path) -> dict[str, int]:
    return {p.name: p.stat().st_size for p in folder.iterdir()}


async def run_gcs(*args: str) -> tuple[int, str, str]:
    gcs = await start_gcs(*args)
    async with asyncio.timeout(180):
        out, err = await gcs.communicate()
    assert gcs.returncode is not None
    return gcs.returncode, out.decode(), err.decode()


async def test_a_search_that_misses_its_goal_exits_1_and_says_why(tmp_path: Path) -> None:
    mission, truth = write_search(tmp_path)
    out = tmp_path / "flight"
    gcs = await start_gcs(
        str(mission), "--sitl", "--speedup", "5", "--truth", str(truth), "--out", str(out),
        "--quiet",
    )  # fmt: skip
    early = await wait_for_line(gcs, "phase survey")
    # The GCS stalls once (a slow machine): every vehicle's setpoint stream stops together.
    gcs.send_signal(signal.SIGSTOP)
    await asyncio.sleep(0.4)  # 2 s of mission time at 5x
    gcs.send_signal(signal.SIGCONT)
    async with asyncio.timeout(180):
        said_b, rest = await gcs.communicate()
    code, said, log = gcs.returncode, said_b.decode(), "".join(early) + rest.decode()
    assert code == 1, log
    _one_line_per_pause_of_the_swarm(log, said, read_metrics(out)["runs"][0]["gcs"])
    assert "detections from: the stub's cameras (--sitl --truth)" in log, log
    (run,) = read_metrics(out)["runs"]
    assert run["status"] == "time limit", run["reason"]
    closing = said.splitlines()[0]
    assert closing.startswith("flight incomplete (time limit): flight time limit"), said
    # A search speaks of true hotspots found and placed and of estimates resolved, never
    # of a sum of estimates and detections.
    assert f"placed {run['placed']}/4 true hotspots ({run['found']} found)" in closing, said
    assert "; estimates: " in closing and " remain" in closing, said
    assert "hotspots, not all" not in closing, said
    assert said.splitlines()[1] == f"outputs in {out}"
    await _the_folder_of_a_flight_is_not_flown_into_again(mission, out)


def _one_line_per_pause_of_the_swarm(log: str, said: str, gcs: dict[str, Any]) -> None:
    """Not one line per vehicle per gap: those are at DEBUG; the count goes to the end."""
    assert not re.search(r"vehicle \d+: no setpoint sent", log), log
    pauses = [line for line in log.splitlines() if "setpoint stream paused (pause" in line]
    assert len(pauses) == gcs["setpoint_pauses"] >= 1, log
    assert any("to 2 of 2 vehicles (1, 2)" in line for line in pauses), pauses
    assert gcs["setpoint_gaps"] >= 2 and gcs["setpoint_gap_max_s"] >= 0.5, gcs
    times = "time" if len(pauses) == 1 else "times"
    assert f"; setpoint stream paused {len(pauses)} {times} (up to " in said, said


async def _the_folder_of_a_flight_is_not_flown_into_again(mission: Path, out: Path) -> None:
    """A second flight into it would append to its tlog and overwrite its metrics."""
    before = sizes(out)
    code, _, log = await run_gcs(
        str(mission), "--sitl", "--speedup", "5", "--out", str(out), "--quiet"
    )
    assert code == 2, log
    assert log.strip().splitlines() == [
        f"bee-gcs: --out {out}: holds an earlier run already (flight.tlog, heatmap.png, "
        "journal.jsonl, metrics.json, placements.geojson, sitl.log); give a new folder"
    ]
    assert sizes(out) == before


_NO_SOURCE = "this mission searches (uncertain estimates), but nothing could detect a hotspot"
_OPTIONS = "give --truth FILE"


async def test_a_search_the_stub_could_find_nothing_in_is_refused(tmp_path: Path) -> None:
    """No truth, no MQTT: the stub's vehicles carry no camera, nothing could be found."""
    mission, _ = write_search(tmp_path)
    out = tmp_path / "flight"
    code, _, log = await run_gcs(str(mission), "--sitl", "--out", str(out), "--quiet")
    assert code == 2, log
    (line,) = log.strip().splitlines()
    assert line.startswith(f"bee-gcs: {_NO_SOURCE}: the stub has no camera"), line
    assert _OPTIONS in line and "--mqtt URL" in line and "cameras" in line, line
    assert not out.exists()


async def test_a_search_with_no_camera_heard_is_refused_before_take_off(tmp_path: Path) -> None:
    """Real vehicles (here the stub over --connect): a camera is known only once heard."""
    mission_path, _ = write_search(tmp_path)
    mission = load_mission(mission_path)
    port = free_udp_port()
    async with open_stub(
        vehicles=2, speedup=5.0, fast_boot=True, home=home_of(mission),
        gcs=f"udpout:127.0.0.1:{port}",
    ) as stub:  # fmt: skip
        code, _, log = await run_gcs(
            str(mission_path), "--connect", f"udpin:127.0.0.1:{port}", "--out",
            str(tmp_path / "flight"), "--quiet",
        )  # fmt: skip
        truth = [await stub.query(sysid) for sysid in stub.sysids]
    assert code == 2, log
    assert f"bee-gcs: {_NO_SOURCE}: no vehicle's camera was heard; {_OPTIONS}" in log, log
    assert "phase takeoff" not in log and not any(v["armed"] for v in truth), truth
    (run,) = read_metrics(tmp_path / "flight")["runs"]
    assert run["status"] == "refused" and run["phase"] == "preflight", run
