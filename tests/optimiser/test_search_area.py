"""The search area: point-in-polygon, projection, and every planner's setpoints inside it."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from bee_gcs import coverage as cov
from bee_gcs.area import Area
from bee_gcs.mission import Grid, Hotspot, Mission, SearchArea, Vehicles
from bee_gcs.optimiser import ALGORITHMS, make_planner

SQUARE_WITH_HOLE = SearchArea(
    exterior=((2.0, 2.0), (30.0, 2.0), (30.0, 30.0), (2.0, 30.0)),
    holes=(((10.0, 10.0), (20.0, 10.0), (20.0, 20.0), (10.0, 20.0)),),
)


def test_contains_and_project_know_the_exterior_and_the_holes() -> None:
    area = Area.of((39.0, 39.0), SQUARE_WITH_HOLE)
    pts = np.array([[5.0, 5.0], [15.0, 15.0], [35.0, 5.0], [2.0, 10.0], [10.0, 15.0]])
    assert area.contains(pts).tolist() == [True, False, False, True, True]
    projected = area.project(np.array([[15.0, 12.0], [35.0, 5.0]]))
    assert area.contains(projected).all()
    np.testing.assert_allclose(projected, [[15.0, 10.0], [30.0, 5.0]], atol=1e-2)


def test_a_move_into_a_hole_slides_along_its_edge_and_never_crosses_it() -> None:
    area = Area.of((39.0, 39.0), SQUARE_WITH_HOLE)
    pos = np.array([[9.0, 15.0]])
    out = area.clamp_moves(pos, np.array([[13.0, 15.0]]))  # straight into the hole's west edge
    along = pos + np.linspace(0.0, 1.0, 200)[:, None] * (out - pos)
    assert area.contains(along).all()
    assert np.linalg.norm(out - pos) >= 2.0  # at least half the move, turned along the edge
    # A move that stays inside is left alone.
    free = area.clamp_moves(pos, np.array([[6.0, 15.0]]))
    np.testing.assert_allclose(free, [[6.0, 15.0]])


@st.composite
def missions(draw: st.DrawFn) -> Mission:
    size = draw(st.integers(20, 60))
    centre = (size / 2.0, size / 2.0)
    n_vertices = draw(st.integers(3, 10))
    radii = draw(
        st.lists(st.floats(4.0, size / 2.0 - 1.0), min_size=n_vertices, max_size=n_vertices)
    )
    ring = tuple(
        (
            centre[0] + r * math.cos(2 * math.pi * i / n_vertices),
            centre[1] + r * math.sin(2 * math.pi * i / n_vertices),
        )
        for i, r in enumerate(radii)
    )
    polygon = SearchArea(exterior=ring)
    area = Area.of((size - 1.0, size - 1.0), polygon)
    spots = draw(st.lists(st.tuples(st.floats(0, 1), st.floats(0, 1)), min_size=1, max_size=6))
    hotspots = []
    sigma = draw(st.sampled_from([0.0, 30.0]))
    for u, v in spots:
        # A point of the polygon: along a ray from the centre, inside the star-shaped ring.
        angle = 2 * math.pi * u
        p = np.array(
            [[centre[0] + 3.0 * v * math.cos(angle), centre[1] + 3.0 * v * math.sin(angle)]]
        )
        if area.contains(p)[0]:
            hotspots.append(Hotspot(float(p[0, 0]), float(p[0, 1]), sigma_m=sigma))
    if not hotspots:
        hotspots.append(Hotspot(centre[0], centre[1], sigma_m=sigma))
    return Mission(
        name="area",
        path="<hypothesis>",
        grid=Grid(size, size, cell_m=10.0),
        start=centre,
        hotspots=tuple(hotspots),
        vehicles=Vehicles(count=draw(st.integers(1, 4))),
        cover_radius=draw(st.floats(1.0, 4.0)),
        max_step=draw(st.floats(1.0, 8.0)),
        search_area=polygon,
    )


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(missions(), st.sampled_from(ALGORITHMS))
def test_every_setpoint_of_every_planner_stays_in_the_search_area(
    mission: Mission, algorithm: str
) -> None:
    area = Area.for_mission(mission)
    planner = make_planner(algorithm, mission, np.random.default_rng(0))
    n = mission.vehicles.count
    positions = np.tile(np.asarray(mission.start, dtype=np.float64), (n, 1))
    state = cov.for_mission(mission)
    active = np.ones(n, dtype=np.bool_)
    for step in range(1, 25):
        setpoints = planner.step(positions, state, active)
        assert area.contains(setpoints).all(), (step, setpoints)
        state = cov.advance(state, positions, setpoints, t_s=step, step=step)
        positions = setpoints


def test_the_lawnmower_sweeps_a_convex_search_area_and_covers_every_hotspot_in_it() -> None:
    diamond = SearchArea(exterior=((20.0, 2.0), (38.0, 20.0), (20.0, 38.0), (2.0, 20.0)))
    spots = ((20.0, 5.0), (34.0, 20.0), (20.0, 35.0), (6.0, 20.0), (20.0, 20.0), (27.0, 27.0))
    mission = Mission(
        name="diamond",
        path="<test>",
        grid=Grid(40, 40, cell_m=10.0),
        start=(20.0, 4.0),
        hotspots=tuple(Hotspot(x, y) for x, y in spots),
        vehicles=Vehicles(count=2),
        cover_radius=3.0,
        max_step=5.0,
        search_area=diamond,
    )
    area = Area.for_mission(mission)
    planner = make_planner("lawnmower", mission, np.random.default_rng(0))
    positions = np.tile(np.asarray(mission.start, dtype=np.float64), (2, 1))
    state = cov.for_mission(mission)
    active = np.ones(2, dtype=np.bool_)
    for step in range(1, 200):
        setpoints = planner.step(positions, state, active)
        assert area.contains(setpoints).all()
        state = cov.advance(state, positions, setpoints, t_s=step, step=step)
        positions = setpoints
        if state.all_covered:
            break
    assert state.all_covered
