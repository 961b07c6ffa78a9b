"""A plan that stops advancing is seen within steps, not at the flight time limit.

The survey's progress watch over a real `Flight` and real links, no network: a
vehicle at an unchanged setpoint without new coverage is told about after
STALL_STEPS steps (with its altitude when it is below the survey floor), and a
swarm that is all stalled ends the survey with the reason.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import pytest

from bee_gcs.coverage import survey_floor_m
from bee_gcs.flight.context import Flight
from bee_gcs.flight.survey import STALL_STEPS, _watch_progress
from tests.flight.helpers import a_flight


def steps(f: Flight, count: int, *, moving: int | None = None, closing_m: float = 0.0) -> str:
    """`count` planning steps at unchanged setpoints (vehicle index `moving` moves); the
    vehicles `closing_m` nearer their setpoints at each step."""
    n = len(f.members)
    here = np.zeros((n, 2))
    reason = ""
    for k in range(count):
        there = here.copy()
        if moving is not None:
            there[moving] += 2.0 * (k + 1)
        off_cells = max(0.0, 0.9 - k * closing_m / f.mission.grid.cell_m)
        at = there + np.array([off_cells, 0.0])
        reason = _watch_progress(
            f, at, here, there, np.ones(n, bool), np.ones(n, bool), float(k), progressed=False
        )
        here = there
    return reason


def test_a_swarm_that_stops_advancing_ends_the_survey(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    f = a_flight(tmp_path)
    with caplog.at_level(logging.WARNING):
        assert steps(f, STALL_STEPS - 1) == ""
        reason = steps(f, 1)
    assert reason.startswith("the plan stopped advancing"), reason
    floor_m = survey_floor_m(f.mission.survey_altitude_m)
    stalled = [r.getMessage() for r in caplog.records if "stalled" in r.getMessage()]
    assert len(stalled) == 2 and f"below the {floor_m:.1f} m" in stalled[0], stalled
    assert not f.members[0].failsafes  # told, not a failsafe of the metrics


def test_one_vehicle_moving_keeps_the_survey_going(tmp_path: Path) -> None:
    f = a_flight(tmp_path)
    assert steps(f, 3 * STALL_STEPS, moving=1) == ""
    assert f.members[0].idle_steps >= STALL_STEPS and f.members[1].idle_steps == 0


def test_new_coverage_resets_the_count(tmp_path: Path) -> None:
    f = a_flight(tmp_path)
    steps(f, STALL_STEPS - 1)
    n = len(f.members)
    still = np.zeros((n, 2))
    ones = np.ones(n, bool)
    assert _watch_progress(f, still, still, still, ones, ones, 0.0, progressed=True) == ""
    assert all(m.idle_steps == 0 for m in f.members)
    assert steps(f, STALL_STEPS - 1) == ""


def test_a_vehicle_closing_in_on_its_setpoint_is_not_stalled(tmp_path: Path) -> None:
    # Within a cell of a drop point a multirotor creeps the last metres over several
    # ticks: no new coverage, the same setpoint, yet no stall.
    f = a_flight(tmp_path)
    assert steps(f, 3 * STALL_STEPS, closing_m=0.3) == ""
    # Once it is there and stays, it counts again.
    assert steps(f, STALL_STEPS).startswith("the plan stopped advancing")
