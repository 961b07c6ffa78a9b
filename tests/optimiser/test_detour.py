"""Paths round no-fly zones: a sweep reaches the far side of a hole, and no move enters one."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from bee_gcs import coverage as cov
from bee_gcs.area import Area
from bee_gcs.detour import Detour
from bee_gcs.mission import Grid, Hotspot, Mission, SearchArea, SearchGoal, Sensing, Vehicles
from bee_gcs.optimiser import ALGORITHMS, make_planner

GRID = ((0.0, 0.0), (39.0, 0.0), (39.0, 39.0), (0.0, 39.0))
# A no-fly zone across the middle of the area, a gap of six cells at either end.
ACROSS = ((6.0, 15.0), (33.0, 15.0), (33.0, 25.0), (6.0, 25.0))


def _pure_search(
    hole: tuple[tuple[float, float], ...], vehicles: int = 3, listed: tuple[Hotspot, ...] = ()
) -> Mission:
    return Mission(
        name="no-fly",
        path="<test>",
        grid=Grid(40, 40, cell_m=10.0),
        start=(20.0, 0.0),
        hotspots=listed,
        vehicles=Vehicles(count=vehicles),
        cover_radius=3.0,
        max_step=5.0,
        sensing=Sensing(p_detect=1.0),
        search=SearchGoal(unlisted_expected=2.0, confidence=0.99),
        search_area=SearchArea(exterior=GRID, holes=(hole,)),
    )


def _fly(
    mission: Mission, algorithm: str, steps: int, params: dict[str, float] | None = None
) -> tuple[cov.CoverageState, int]:
    """Fly the planner until the search is confident; every move checked along its length."""
    area = Area.for_mission(mission)
    planner = make_planner(algorithm, mission, np.random.default_rng(0), params=params)
    n = mission.vehicles.count
    positions = np.tile(np.asarray(mission.start, dtype=np.float64), (n, 1))
    state = cov.for_mission(mission)
    active = np.ones(n, dtype=np.bool_)
    along = np.linspace(0.0, 1.0, 64)
    for step in range(1, steps + 1):
        setpoints = planner.step(positions, state, active)
        segments = positions[:, None, :] + along[None, :, None] * (setpoints - positions)[:, None]
        assert area.contains(segments.reshape(-1, 2)).all(), (step, positions, setpoints)
        state = cov.advance(state, positions, setpoints, t_s=step, step=step)
        positions = setpoints
        assert state.search is not None
        if state.search.confident:
            return state, step
    return state, steps


def test_the_way_round_a_hole_starts_toward_its_nearer_corner() -> None:
    area = Area.for_mission(_pure_search(ACROSS))
    detour = Detour.of(area)
    leg = detour.first_legs(np.array([[20.0, 10.0], [2.0, 10.0]]), np.array([[20.0, 30.0]] * 2))
    # Straight north is blocked: the first leg is to the nearer corner, half a cell off each edge.
    np.testing.assert_allclose(leg[0], [33.5, 14.5])
    # From the west gap the far corner is in sight past the hole's west edge.
    np.testing.assert_allclose(leg[1], [5.5, 25.5])
    # A move in the open is left alone.
    free = detour.first_legs(np.array([[2.0, 2.0]]), np.array([[30.0, 5.0]]))
    np.testing.assert_allclose(free, [[30.0, 5.0]])


# The lawnmower's lanes as close as abc-search's (2 x radius - 1), so that the cells between
# them are wholly covered: at its default spacing no sweep satisfies the whole-cell rule.
@pytest.mark.parametrize(
    ("algorithm", "params"), [("lawnmower", {"overlap": 1.0 / 6.0}), ("abc-search", {})]
)
def test_a_pure_search_sweeps_both_sides_of_a_no_fly_zone_across_the_area(
    algorithm: str, params: dict[str, float]
) -> None:
    state, steps = _fly(_pure_search(ACROSS), algorithm, steps=600, params=params)
    assert state.search is not None
    assert state.search.swept_fraction >= 0.99, (steps, state.search.swept_fraction)
    assert state.search.residual_p < 0.01, (steps, state.search.residual_p)


@st.composite
def convex_holes(draw: st.DrawFn) -> tuple[tuple[float, float], ...]:
    cx, cy = draw(st.floats(10.0, 29.0)), draw(st.floats(10.0, 29.0))
    r = draw(st.floats(2.0, 8.0))
    n = draw(st.integers(3, 8))
    turn = draw(st.floats(0.0, 2.0 * math.pi))
    return tuple(
        (
            cx + r * math.cos(turn + 2 * math.pi * i / n),
            cy + r * math.sin(turn + 2 * math.pi * i / n),
        )
        for i in range(n)
    )


@settings(max_examples=20, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(convex_holes(), st.sampled_from(ALGORITHMS), st.integers(1, 4))
def test_no_setpoint_nor_move_between_setpoints_enters_a_random_convex_hole(
    hole: tuple[tuple[float, float], ...], algorithm: str, vehicles: int
) -> None:
    # One listed hotspot beyond the hole: every planner has somewhere to go.
    _fly(_pure_search(hole, vehicles, (Hotspot(35.0, 35.0, sigma_m=30.0),)), algorithm, steps=40)
