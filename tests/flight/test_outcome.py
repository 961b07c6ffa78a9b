"""What `fly` says at its end, as the operator runs it (`python -m bee_gcs fly --sitl`):
a flight that missed its goal exits 1 and says why, counted as a search counts."""

from __future__ import annotations

import asyncio
import json
from pathlib import Path

import numpy as np
import pytest

from bee_gcs.geo import cell_to_wgs84
from bee_gcs.mission_file import load_mission
from tests.flight.helpers import read_metrics
from tests.flight.test_operator import start_gcs

pytestmark = pytest.mark.slow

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
    code, said, log = await run_gcs(
        str(mission), "--sitl", "--speedup", "5", "--truth", str(truth), "--out", str(out),
        "--quiet",
    )  # fmt: skip
    assert code == 1, log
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


async def _the_folder_of_a_flight_is_not_flown_into_again(mission: Path, out: Path) -> None:
    """A second flight into it would append to its tlog and overwrite its metrics."""
    before = sizes(out)
    code, _, log = await run_gcs(
        str(mission), "--sitl", "--speedup", "5", "--out", str(out), "--quiet"
    )
    assert code == 2, log
    assert log.strip().splitlines() == [
        f"bee-gcs: --out {out}: holds an earlier run already (flight.tlog, heatmap.png, "
        "metrics.json, placements.geojson, sitl.log); give a new folder"
    ]
    assert sizes(out) == before
