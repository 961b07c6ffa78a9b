"""What `fly --resume` gets back from the journal: every row the flight added (a
detection, the operator's hotspot) or removed, every hotspot covered with its drop
point, each vehicle's sortie and sensors left, and every release; written by the
journal's own follower from a real `Flight`, read back from the file."""

from __future__ import annotations

import asyncio
from pathlib import Path

import numpy as np

from bee_gcs import coverage as cov
from bee_gcs.drops import Drop
from bee_gcs.flight import journal, journaling, sorties
from bee_gcs.flight.context import Flight
from bee_gcs.flight.journal import Resumed
from bee_gcs.optimiser import SortiePlanner, make_planner
from tests.flight.helpers import ROOT, a_flight, mission_for_tests, until

SEARCH = ROOT / "missions" / "search-uncertain.yaml"
SORTIES = ROOT / "missions" / "paper-sorties.yaml"


async def journalled(f: Flight, path: Path, change: object, *, expect: str, count: int) -> None:
    """Run the journal's follower while `change(f)` changes the flight, until `count`
    `expect` events are in the file."""
    with journal.JournalWriter(path) as writer:
        task = asyncio.create_task(journaling.follow(f, writer))
        try:
            await asyncio.sleep(0)
            change(f)  # type: ignore[operator]
            await until(
                lambda: _read(path),
                lambda events: len([e for e in events if e.event == expect]) >= count,
                timeout_s=30.0,
            )
        finally:
            task.cancel()
            await asyncio.gather(task, return_exceptions=True)


async def _read(path: Path) -> list[journal.Event]:
    return list(journal.read(path).events)  # the writer made it: it exists


def resumed_from(path: Path) -> Resumed:
    return Resumed(path.parent, journal.read(path), False, 0.0, 1.0, 2)


def assert_same_rows(got: cov.CoverageState, want: cov.CoverageState) -> None:
    np.testing.assert_allclose(got.hotspots_xy, want.hotspots_xy, atol=1e-3)
    np.testing.assert_array_equal(got.covered, want.covered)
    np.testing.assert_array_equal(got.covered_by, want.covered_by)
    np.testing.assert_allclose(got.closest_xy, want.closest_xy, atol=1e-3)


async def test_operator_hotspots_removals_and_drop_points_come_back_on_resume(
    tmp_path: Path,
) -> None:
    f = a_flight(tmp_path / "out")
    path = tmp_path / "journal.jsonl"

    def change(f: Flight) -> None:
        c = cov.with_hotspot(f.coverage, 12.5, 7.25, 2.0)  # the operator's, on the map
        c = cov.without_hotspot(c, 0)  # renumbers every row after it
        c = cov.with_release(c, 1, vehicle=1, xy=np.array([30.4, 9.8]), t_s=40.0, step=9)
        f.coverage = cov.with_release(
            c, c.n_hotspots - 1, vehicle=0, xy=np.array([12.0, 7.0]), t_s=55.0, step=12
        )

    await journalled(f, path, change, expect="covered", count=2)
    back = journal.rebuild(a_flight(tmp_path / "again").coverage, journal.read(path).events)
    assert_same_rows(back, f.coverage)
    assert back.covered_t_s[back.covered].tolist() == [40.0, 55.0]


async def test_a_search_gets_back_its_detections_attributed_as_found(tmp_path: Path) -> None:
    mission = mission_for_tests(SEARCH)
    f = a_flight(tmp_path / "out", mission=mission)
    start = f.coverage
    assert start.search is not None
    path = tmp_path / "journal.jsonl"
    # Where the first estimate is: a detection there resolves it.
    x, y = (float(v) + 1.5 for v in start.search.est_xy[0])

    def change(f: Flight) -> None:
        c = cov.with_detection(f.coverage, x, y)
        f.coverage = cov.with_release(
            c, c.n_hotspots - 1, vehicle=0, xy=np.array([x, y]), t_s=80.0, step=20
        )

    await journalled(f, path, change, expect="covered", count=1)
    back = journal.rebuild(a_flight(tmp_path / "again", mission=mission).coverage,
                           journal.read(path).events)  # fmt: skip
    assert_same_rows(back, f.coverage)
    assert back.search is not None and f.coverage.search is not None
    np.testing.assert_array_equal(back.search.row_detection, f.coverage.search.row_detection)
    np.testing.assert_array_equal(back.search.est_resolved, f.coverage.search.est_resolved)
    assert back.search.est_resolved[0]


async def test_sorties_resume_with_their_sensors_left_and_their_drops(tmp_path: Path) -> None:
    mission = mission_for_tests(SORTIES)
    planner = make_planner(mission.algorithm.name, mission, np.random.default_rng(0))
    assert isinstance(planner, SortiePlanner)
    f = a_flight(tmp_path / "out", mission=mission)
    f.sorties = sorties.start(f, planner)
    path = tmp_path / "journal.jsonl"

    def change(f: Flight) -> None:
        s = f.sorties
        assert s is not None
        s.drops.append(Drop(2, 1, 5, 57.2, 33.1, 61.0))
        s.sensors_left[2] -= 1
        s.sortie[4], s.sensors_left[4] = 2, 1

    await journalled(f, path, change, expect="drop", count=1)
    again = a_flight(tmp_path / "again", mission=mission, resume=resumed_from(path))
    s = sorties.start(again, planner)
    assert s.sensors_left.tolist() == f.sorties.sensors_left.tolist() == [2, 2, 1, 2, 1]
    assert s.sortie.tolist() == [1, 1, 1, 1, 2]
    assert s.drops == [Drop(2, 1, 5, 57.2, 33.1, 61.0)] and s.restored_drops == 1
