"""simulate on a job of sorties: sensors released one per hotspot, never more per sortie than
carried, every sortie home with its reserve, as many sorties as the job needs."""

from __future__ import annotations

from collections import Counter
from dataclasses import replace

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from bee_gcs.metrics import dumps
from bee_gcs.mission import Algorithm, Battery, Grid, Hotspot, Limits, Mission, Payload, Vehicles
from bee_gcs.mission_file import load_mission
from bee_gcs.optimiser.sorties import SortieModel
from bee_gcs.simulate import SimulatedRun, run_once


def with_sorties(mission: Mission, *, sensors: int, endurance_s: float, swap_s: float) -> Mission:
    vehicles = replace(
        mission.vehicles,
        payload=Payload(sensors=sensors),
        battery=Battery(endurance_s=endurance_s, reserve=0.25, swap_s=swap_s),
    )
    return replace(mission, vehicles=vehicles)


def assert_feasible(mission: Mission, run: SimulatedRun) -> None:
    """Capacity, one sensor per hotspot, every sortie home with its reserve."""
    fleet = run.fleet
    assert fleet is not None
    per_sortie = Counter((d.vehicle, d.sortie) for d in fleet.drops)
    payload = mission.vehicles.payload
    assert payload is not None
    assert max(per_sortie.values()) <= payload.sensors
    hotspots = [d.hotspot for d in fleet.drops]
    assert len(hotspots) == len(set(hotspots))
    model = SortieModel.for_mission(mission)
    for _, _, airborne_s in fleet.landings:
        assert airborne_s <= model.usable_s + 1e-9
    # The vehicles still up when the last sensor went could still make it home.
    s = fleet.supply
    last = run.tracks_xy[-1]
    for i in np.flatnonzero(~s.on_ground).tolist():
        back = float(np.hypot(*(last[i] - s.home[i])))
        assert s.airborne_s[i] + back / model.speed <= model.usable_s + 1e-9


def test_the_paper_mission_with_two_sensors_each_places_all_twenty_over_two_sorties_each() -> None:
    paper = load_mission("missions/paper-20-hotspots.yaml")
    mission = with_sorties(paper, sensors=2, endurance_s=1200.0, swap_s=180.0)
    run = run_once(mission, seed=0)
    assert run.fleet is not None
    assert run.coverage.all_covered
    extra = run.metrics.extra
    assert extra["sensors_placed"] == 20
    assert extra["mission_time_to_place_all_s"] is not None
    sorties = Counter(d.vehicle for d in run.fleet.drops)
    assert all(sorties[v] >= 2 for v in range(5))
    assert {(d.vehicle, d.sortie) for d in run.fleet.drops} >= {(v, 2) for v in range(5)}
    assert_feasible(mission, run)


def test_the_same_seed_gives_the_same_run() -> None:
    paper = load_mission("missions/paper-20-hotspots.yaml")
    mission = with_sorties(paper, sensors=3, endurance_s=900.0, swap_s=60.0)
    a, b = run_once(mission, seed=4), run_once(mission, seed=4)
    assert dumps(a.metrics.to_json()) == dumps(b.metrics.to_json())


def test_a_job_too_big_for_one_load_is_done_in_as_many_sorties_as_it_needs() -> None:
    mission = Mission(
        name="one-by-one",
        path="<test>",
        grid=Grid(60, 60, cell_m=10.0),
        start=(30.0, 0.0),
        hotspots=(Hotspot(10.0, 40.0), Hotspot(50.0, 40.0), Hotspot(30.0, 55.0)),
        vehicles=Vehicles(
            count=1,
            payload=Payload(sensors=1),
            battery=Battery(endurance_s=400.0, reserve=0.25, swap_s=60.0),
        ),
        algorithm=Algorithm(name="abc-levy-assign"),
    )
    run = run_once(mission, seed=1)
    assert run.fleet is not None
    assert run.metrics.extra["sensors_placed"] == 3
    assert run.metrics.extra["sorties"] == 3
    assert_feasible(mission, run)


def test_without_payload_or_battery_the_metrics_have_no_sortie_fields() -> None:
    run = run_once(load_mission("missions/paper-20-hotspots.yaml"), seed=0, max_steps=5)
    assert run.fleet is None
    assert "sensors_placed" not in run.metrics.to_json()


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    spots=st.lists(
        st.tuples(st.integers(0, 40), st.integers(0, 40)), min_size=1, max_size=10, unique=True
    ),
    count=st.integers(1, 3),
    sensors=st.integers(1, 3),
    seed=st.integers(0, 1000),
)
def test_every_sortie_keeps_its_capacity_and_reserve(
    spots: list[tuple[int, int]], count: int, sensors: int, seed: int
) -> None:
    mission = Mission(
        name="prop",
        path="<hypothesis>",
        grid=Grid(41, 41, cell_m=10.0),
        start=(20.0, 0.0),
        hotspots=tuple(Hotspot(float(x), float(y)) for x, y in spots),
        vehicles=Vehicles(
            count=count,
            payload=Payload(sensors=sensors),
            battery=Battery(endurance_s=500.0, reserve=0.25, swap_s=30.0),
        ),
        algorithm=Algorithm(name="abc-levy-assign"),
        limits=Limits(max_steps=1500),
    )
    run = run_once(mission, seed=seed)
    assert run.coverage.all_covered
    assert_feasible(mission, run)


def test_a_hotspot_out_of_every_sorties_reach_does_not_hold_up_the_others() -> None:
    mission = Mission(
        name="too-far",
        path="<test>",
        grid=Grid(200, 200, cell_m=10.0),
        start=(0.0, 0.0),
        hotspots=(Hotspot(190.0, 190.0), Hotspot(10.0, 10.0)),
        vehicles=Vehicles(
            count=1,
            payload=Payload(sensors=2),
            battery=Battery(endurance_s=300.0, reserve=0.25, swap_s=30.0),
        ),
        algorithm=Algorithm(name="abc-levy-assign"),
        limits=Limits(max_steps=200),
    )
    run = run_once(mission, seed=0)
    assert run.fleet is not None
    assert [d.hotspot for d in run.fleet.drops] == [1]


def test_searching_a_sensor_is_released_only_over_a_found_hotspot() -> None:
    mission = Mission(
        name="search-and-place",
        path="<test>",
        grid=Grid(40, 40, cell_m=10.0),
        start=(20.0, 0.0),
        hotspots=tuple(
            Hotspot(x, y, sigma_m=20.0) for x, y in ((8.0, 30.0), (32.0, 28.0), (20.0, 15.0))
        ),
        vehicles=Vehicles(
            count=2,
            payload=Payload(sensors=1),
            battery=Battery(endurance_s=900.0, reserve=0.25, swap_s=30.0),
        ),
        limits=Limits(max_steps=600),
    )
    run = run_once(mission, seed=3)
    assert run.fleet is not None and run.found is not None
    search = run.coverage.search
    assert search is not None
    assert run.fleet.drops
    for d in run.fleet.drops:
        assert [d.x, d.y] == search.detections_xy[d.hotspot].tolist()
    assert all(e["error_m"] == 0.0 for e in run.metrics.extra["drops"])
    assert run.metrics.extra["sensors_placed"] == int(run.found.placed.sum())
    assert_feasible(mission, run)
