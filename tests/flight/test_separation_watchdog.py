"""The separation watchdog acting, over a real `Flight` and real links, no network:
a pair inside the limit is counted, logged, published and held apart; a vehicle out
of our hands is never commanded, ours holds away from it; clear again, back in the plan."""

from __future__ import annotations

import logging
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from bee_gcs.flight import separation
from bee_gcs.flight.context import Flight, Member
from bee_gcs.geo import cell_to_wgs84, wgs84_to_cell
from bee_gcs.model import Autopilot, LandedState
from tests.flight.helpers import a_flight


@dataclass
class Events:
    """Stands in for the MQTT bridge: the events the flight published."""

    seen: list[tuple[str, int | None]] = field(default_factory=list)

    def event(self, kind: str, *, t_s: float, sysid: int | None = None, **_: Any) -> None:
        self.seen.append((kind, sysid))

    def kinds(self, sysid: int) -> list[str]:
        return [kind for kind, who in self.seen if who == sysid]


def fly_at(f: Flight, m: Member, east_m: float, north_m: float, *, v_east: float = 0.0) -> None:
    """Put the vehicle in the air at (east, north) metres from the grid's origin, 30 m up."""
    lat, lon = cell_to_wgs84(f.mission, np.array([east_m, north_m]) / f.mission.grid.cell_m)
    m.link._state = replace(
        m.link.state,
        autopilot=Autopilot.ARDUPILOT,
        armed=True,
        landed=LandedState.IN_AIR,
        lat_deg=float(lat),
        lon_deg=float(lon),
        rel_alt_m=30.0,
        velocity_ned_m_s=(0.0, v_east, 0.0),
    )


def metres(f: Flight, m: Member) -> np.ndarray:
    sp = m.link.setpoint
    assert sp is not None
    return np.asarray(wgs84_to_cell(f.mission, sp.lat_deg, sp.lon_deg)) * f.mission.grid.cell_m


def watched(tmp_path: Path, vehicles: int) -> tuple[Flight, Events]:
    f = a_flight(tmp_path, vehicles=vehicles)
    events = Events()
    for m in f.members:
        m.bridge = events  # type: ignore[assignment]
    return f, events


def test_a_pair_inside_the_limit_is_counted_published_and_held_apart(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    f, events = watched(tmp_path, 2)
    a, b = f.members
    limit_m = f.mission.safety.min_separation_m
    fly_at(f, a, 100.0, 100.0)
    fly_at(f, b, 103.0, 100.0)
    separation.check(f, 10.0)
    assert f.separation.breaches == 1 and f.separation.holds == 2
    assert f.separation.min_m == pytest.approx(3.0, abs=0.01)
    assert "separation broken: 3.0 m from vehicle 2" in caplog.text
    assert events.kinds(1) == ["separation_breach", "separation_hold"]
    assert events.kinds(2) == ["separation_hold"]
    # Each holds where it is, pushed apart along the line between them, half each.
    held = [metres(f, a), metres(f, b)]
    assert np.linalg.norm(held[1] - held[0]) >= limit_m
    assert a.separation_hold is not None and b.separation_hold is not None
    # Still inside on the next tick: the same breach, not a new one.
    separation.check(f, 10.1)
    assert f.separation.breaches == 1 and f.separation.holds == 2
    # Apart again and not closing: both go back to the plan.
    fly_at(f, a, 90.0, 100.0)
    fly_at(f, b, 110.0, 100.0)
    separation.check(f, 12.0)
    assert a.separation_hold is None and b.separation_hold is None
    assert events.kinds(2)[-1] == "separation_resumed"


def test_a_pair_on_course_to_meet_is_held_before_it_does(tmp_path: Path) -> None:
    f, events = watched(tmp_path, 2)
    a, b = f.members
    fly_at(f, a, 100.0, 100.0, v_east=8.0)
    fly_at(f, b, 130.0, 100.0, v_east=-8.0)  # head on, 30 m apart: 5 m in 1.6 s
    separation.check(f, 10.0)
    assert f.separation.breaches == 0
    assert events.kinds(1) == ["separation_hold"] and events.kinds(2) == ["separation_hold"]


def test_a_vehicle_out_of_our_hands_is_never_commanded_ours_moves_away(tmp_path: Path) -> None:
    f, events = watched(tmp_path, 2)
    ours, pilots = f.members
    pilots.role = "pilot"
    fly_at(f, ours, 100.0, 100.0)
    fly_at(f, pilots, 102.0, 100.0)
    separation.check(f, 10.0)
    assert pilots.link.setpoint is None and pilots.separation_hold is None
    assert events.kinds(2) == []
    # Ours takes all of the way apart, away from it.
    assert metres(f, ours)[0] < 100.0
    assert np.linalg.norm(metres(f, ours) - np.array([102.0, 100.0])) >= 5.0
    # Taken by a pilot meanwhile: ours is let go of by the watchdog too.
    ours.role = "pilot"
    separation.check(f, 10.1)
    assert ours.separation_hold is None


def test_a_pair_launched_inside_the_limit_is_no_breach_until_it_was_apart(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    # Launch pads 2 m apart (phases.takeoff found them): not a breach, and not held where
    # it is (held, it would never get apart): spread.py moves it apart.
    f, events = watched(tmp_path, 2)
    a, b = f.members
    f.separation.crowded = {(1, 2)}
    fly_at(f, a, 100.0, 100.0)
    fly_at(f, b, 102.0, 100.0)
    separation.check(f, 10.0)
    assert f.separation.breaches == 0 and f.separation.holds == 0
    assert a.separation_hold is None and b.separation_hold is None
    assert f.separation.min_m == pytest.approx(2.0, abs=0.01)  # measured all the same
    # Closing in on each other: held apart as any pair.
    fly_at(f, b, 102.0, 100.0, v_east=-1.0)
    separation.check(f, 10.1)
    assert f.separation.breaches == 0 and f.separation.holds == 2
    # Apart once: from then on any pair, and coming inside again is a breach.
    fly_at(f, a, 90.0, 100.0)
    fly_at(f, b, 110.0, 100.0)
    with caplog.at_level(logging.INFO):
        separation.check(f, 12.0)
    assert f.separation.crowded == set()
    assert "vehicles 1 and 2 apart, launched inside the limit" in caplog.text
    fly_at(f, b, 93.0, 100.0)
    separation.check(f, 13.0)
    assert f.separation.breaches == 1 and "separation_breach" in events.kinds(1)
