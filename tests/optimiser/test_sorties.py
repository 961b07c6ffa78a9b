"""The sortie planner's orders: drop only over a hotspot, home when the sortie is spent,
never a drop the battery could not finish with the way home and the reserve."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from bee_gcs import coverage as cov
from bee_gcs.mission import Algorithm, Battery, Grid, Hotspot, Mission, Payload, Vehicles
from bee_gcs.optimiser import SortiePlanner, make_planner
from bee_gcs.optimiser.sorties import Intent, Orders, SortieModel, Supply


def job(*, sensors: int = 2, endurance_s: float = 600.0, count: int = 1) -> Mission:
    return Mission(
        name="sorties",
        path="<test>",
        grid=Grid(100, 100, cell_m=10.0),
        start=(0.0, 0.0),
        hotspots=(Hotspot(40.0, 0.0), Hotspot(40.0, 10.0), Hotspot(0.0, 30.0)),
        vehicles=Vehicles(
            count=count,
            payload=Payload(sensors=sensors),
            battery=Battery(endurance_s=endurance_s, reserve=0.25, swap_s=60.0),
        ),
        algorithm=Algorithm(name="abc-levy-assign"),
    )


def orders_for(mission: Mission, positions: list[list[float]], supply: Supply) -> Orders:
    planner = make_planner(mission.algorithm.name, mission, np.random.default_rng(1))
    assert isinstance(planner, SortiePlanner)
    pos = np.asarray(positions, dtype=np.float64)
    return planner.orders(pos, cov.for_mission(mission), np.ones(len(positions), bool), supply)


def supply(
    mission: Mission, *, sensors: list[int], airborne_s: list[float], ground: list[bool]
) -> Supply:
    return Supply(
        sensors_left=np.asarray(sensors, dtype=np.int64),
        airborne_s=np.asarray(airborne_s, dtype=np.float64),
        home=np.zeros((len(sensors), 2)),
        on_ground=np.asarray(ground, dtype=np.bool_),
    )


def test_a_payload_or_battery_makes_a_sortie_planner_and_without_them_nothing_changes() -> None:
    mission = job()
    assert isinstance(
        make_planner("abc-levy-assign", mission, np.random.default_rng(0)), SortiePlanner
    )
    plain = replace(mission, vehicles=Vehicles(count=1))
    assert not isinstance(
        make_planner("abc-levy-assign", plain, np.random.default_rng(0)), SortiePlanner
    )


def test_over_a_hotspot_the_order_is_drop_there_and_the_vehicle_holds() -> None:
    mission = job()
    out = orders_for(
        mission, [[40.0, 0.0]], supply(mission, sensors=[2], airborne_s=[50.0], ground=[False])
    )
    assert out.intent.tolist() == [Intent.DROP]
    assert out.drop_hotspot.tolist() == [0]
    assert out.setpoints.tolist() == [[40.0, 0.0]]


def test_no_sensor_left_means_home() -> None:
    mission = job()
    out = orders_for(
        mission, [[20.0, 0.0]], supply(mission, sensors=[0], airborne_s=[10.0], ground=[False])
    )
    assert out.intent.tolist() == [Intent.HOME]
    assert out.setpoints[0, 0] < 20.0  # on its way to (0, 0)


def test_a_drop_the_battery_could_not_finish_and_get_home_is_never_planned() -> None:
    mission = job()
    model = SortieModel.for_mission(mission)
    # At (20, 0): the nearest drop is 20 cells on, then 40 home; leave less than that.
    need = model.leg_s(20.0) + model.hold_s + model.leg_s(40.0)
    spent = model.usable_s - need + 1.0
    out = orders_for(
        mission, [[20.0, 0.0]], supply(mission, sensors=[2], airborne_s=[spent], ground=[False])
    )
    assert out.intent.tolist() == [Intent.HOME]
    enough = orders_for(
        mission,
        [[20.0, 0.0]],
        supply(mission, sensors=[2], airborne_s=[spent - 2.0], ground=[False]),
    )
    assert enough.intent.tolist() == [Intent.SURVEY]


def test_a_vehicle_on_the_ground_is_not_commanded() -> None:
    mission = job(count=2)
    out = orders_for(
        mission,
        [[0.0, 0.0], [30.0, 0.0]],
        supply(mission, sensors=[2, 2], airborne_s=[0.0, 20.0], ground=[True, False]),
    )
    assert out.setpoints[0].tolist() == [0.0, 0.0]
    assert out.intent[0] == Intent.HOME
    assert out.intent[1] == Intent.SURVEY


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    spots=st.lists(
        st.tuples(st.floats(0, 39), st.floats(0, 39)), min_size=1, max_size=8, unique=True
    ),
    count=st.integers(1, 4),
    sensors=st.integers(1, 3),
    data=st.data(),
)
def test_orders_keep_to_max_step_and_drop_only_over_their_hotspot(
    spots: list[tuple[float, float]], count: int, sensors: int, data: st.DataObject
) -> None:
    mission = Mission(
        name="prop",
        path="<hypothesis>",
        grid=Grid(40, 40, cell_m=10.0),
        start=(20.0, 0.0),
        hotspots=tuple(Hotspot(x, y) for x, y in spots),
        vehicles=Vehicles(
            count=count,
            payload=Payload(sensors=sensors),
            battery=Battery(endurance_s=900.0, reserve=0.25, swap_s=30.0),
        ),
        algorithm=Algorithm(name="abc-levy-assign"),
    )
    planner = make_planner(mission.algorithm.name, mission, np.random.default_rng(0))
    assert isinstance(planner, SortiePlanner)
    cell = st.floats(0, 39)
    positions = np.array(
        [[data.draw(cell), data.draw(cell)] for _ in range(count)], dtype=np.float64
    )
    told = Supply(
        sensors_left=np.array([data.draw(st.integers(0, sensors)) for _ in range(count)]),
        airborne_s=np.array([data.draw(st.floats(0, 900)) for _ in range(count)]),
        home=np.tile([20.0, 0.0], (count, 1)),
        on_ground=np.array([data.draw(st.booleans()) for _ in range(count)]),
    )
    coverage = cov.for_mission(mission)
    out = planner.orders(positions, coverage, np.ones(count, dtype=bool), told)
    step = np.hypot(*(out.setpoints - positions).T)
    assert np.all(step <= mission.max_step + 1e-9)
    assert np.all((out.setpoints >= -1e-9) & (out.setpoints <= 39 + 1e-9))
    for i in range(count):
        if told.on_ground[i]:
            assert out.setpoints[i].tolist() == positions[i].tolist()
        if out.intent[i] == Intent.DROP:
            row = int(out.drop_hotspot[i])
            gap = float(np.hypot(*(positions[i] - coverage.hotspots_xy[row])))
            assert gap <= planner.model.drop_radius + 1e-9
            assert told.sensors_left[i] > 0
        else:
            assert out.drop_hotspot[i] == -1
