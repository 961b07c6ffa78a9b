"""`abc-levy-assign`, the default planner: covers every layout, re-plans, beats greedy."""

from __future__ import annotations

import statistics
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from numpy.typing import NDArray

from bee_gcs import coverage as cov
from bee_gcs.coverage import for_mission
from bee_gcs.errors import ParamsError
from bee_gcs.mission import Grid, Hotspot, Mission, Vehicles
from bee_gcs.mission_file import load_mission
from bee_gcs.optimiser import make_planner
from bee_gcs.optimiser.approach import fly_plan
from bee_gcs.optimiser.colony import adaptive_factor
from bee_gcs.optimiser.planner import Planner
from bee_gcs.simulate import run_once

ROOT = Path(__file__).resolve().parents[2]
FloatArray = NDArray[np.float64]
Hook = Callable[[int, cov.CoverageState, NDArray[np.bool_]], cov.CoverageState]


def _layout(family: str, rng: np.random.Generator) -> FloatArray:
    if family == "uniform":
        xy = rng.uniform(0, 99, (20, 2))
    elif family == "clusters":
        centres = rng.uniform(15, 85, (3, 2))
        xy = centres[rng.integers(0, 3, 20)] + rng.normal(0, 5, (20, 2))
    elif family == "adversarial":
        near = np.column_stack([rng.uniform(5, 95, 10), rng.uniform(2, 20, 10)])
        xy = np.vstack([near, rng.normal([rng.uniform(20, 80), 88], 4, (10, 2))])
    elif family == "far":
        xy = np.column_stack([rng.uniform(0, 99, 20), rng.uniform(65, 99, 20)])
    else:  # line
        a, b = np.array([10.0, rng.uniform(20, 90)]), np.array([90.0, rng.uniform(20, 90)])
        xy = a + rng.uniform(0, 1, (20, 1)) * (b - a)
    return np.clip(xy, 0, 99)


def _mission(xy: FloatArray, *, vehicles: int = 5) -> Mission:
    return Mission(
        name="test",
        path="<test>",
        grid=Grid(100, 100),
        start=(50.0, 0.0),
        hotspots=tuple(Hotspot(float(x), float(y)) for x, y in xy),
        vehicles=Vehicles(vehicles),
    )


def _fly(
    mission: Mission,
    planner: Planner,
    *,
    hook: Hook | None = None,
    active_at: Callable[[int], NDArray[np.bool_]] | None = None,
    cap: int = 400,
) -> tuple[int | None, list[FloatArray]]:
    """simulate's loop with a hook to change coverage and the active set between steps."""
    n = mission.vehicles.count
    positions = np.tile(np.asarray(mission.start, dtype=np.float64), (n, 1))
    coverage = for_mission(mission)
    tracks = [positions]
    for step in range(1, cap + 1):
        active = np.ones(n, dtype=np.bool_) if active_at is None else active_at(step)
        if hook is not None:
            coverage = hook(step, coverage, active)
        setpoints = planner.step(positions, coverage, active)
        moved = np.linalg.norm(setpoints - positions, axis=1)
        assert np.all(moved <= mission.max_step + 1e-9)
        assert np.all((setpoints >= 0) & (setpoints <= 99))
        assert np.array_equal(setpoints[~active], positions[~active])
        coverage = cov.advance(
            coverage, positions, setpoints, t_s=float(step), step=step, active=active
        )
        positions = setpoints
        tracks.append(positions)
        if coverage.all_covered:
            return step, tracks
    return None, tracks


def _default(mission: Mission, seed: int) -> Planner:
    return make_planner("abc-levy-assign", mission, np.random.default_rng(seed))


@pytest.mark.parametrize("family", ["uniform", "clusters", "adversarial", "far", "line"])
def test_covers_every_family(family: str) -> None:
    for seed in range(3):
        mission = _mission(_layout(family, np.random.default_rng([seed, 77])))
        run = run_once(mission, seed=seed, algorithm="abc-levy-assign", max_steps=400)
        assert run.metrics.steps_to_cover_all is not None, (family, seed)


def test_covers_the_paper_mission_on_20_seeds() -> None:
    mission = load_mission(ROOT / "missions" / "paper-20-hotspots.yaml")
    for seed in range(20):
        assert run_once(mission, seed=seed, max_steps=400).metrics.steps_to_cover_all is not None


def test_beats_greedy_on_the_adversarial_case() -> None:
    missions = [load_mission(ROOT / "missions" / "paper-adversarial.yaml")]
    missions += [_mission(_layout("adversarial", np.random.default_rng([s, 5]))) for s in range(6)]
    mine: list[int] = []
    greedy: list[int] = []
    for seed, mission in enumerate(missions):
        for name, out in (("abc-levy-assign", mine), ("greedy", greedy)):
            steps = run_once(mission, seed=seed, algorithm=name, max_steps=400).metrics
            assert steps.steps_to_cover_all is not None
            out.append(steps.steps_to_cover_all)
    assert statistics.median(mine) < statistics.median(greedy)


def test_a_lost_vehicle_leaves_its_share_to_the_others() -> None:
    mission = _mission(_layout("uniform", np.random.default_rng(3)))

    def active_at(step: int) -> NDArray[np.bool_]:
        active = np.ones(5, dtype=np.bool_)
        active[[0, 3]] = step < 4
        return active

    steps, tracks = _fly(mission, _default(mission, 0), active_at=active_at)
    assert steps is not None
    assert np.array_equal(tracks[-1][0], tracks[3][0])  # it stayed where it was lost


def test_a_vehicle_that_rejoins_takes_a_share_again() -> None:
    mission = _mission(_layout("far", np.random.default_rng(4)))

    def active_at(step: int) -> NDArray[np.bool_]:
        active = np.ones(5, dtype=np.bool_)
        active[1] = not 2 <= step < 8
        return active

    steps, tracks = _fly(mission, _default(mission, 1), active_at=active_at)
    assert steps is not None
    assert np.linalg.norm(tracks[-1][1] - tracks[8][1]) > mission.max_step


def test_a_hotspot_added_mid_run_is_covered_and_a_removed_one_is_forgotten() -> None:
    mission = _mission(_layout("clusters", np.random.default_rng(6)))

    def hook(
        step: int, coverage: cov.CoverageState, active: NDArray[np.bool_]
    ) -> cov.CoverageState:
        del active
        if step == 6:
            coverage = cov.with_hotspot(coverage, 95.0, 95.0, 2.0)
            open_rows = np.flatnonzero(~coverage.covered)
            coverage = cov.without_hotspot(coverage, int(open_rows[0]))
        return coverage

    steps, tracks = _fly(mission, _default(mission, 2), hook=hook)
    assert steps is not None
    assert min(np.linalg.norm(t - [95.0, 95.0], axis=1).min() for t in tracks) <= 3.0


def test_a_vehicle_pushed_off_its_leg_is_planned_from_where_it_is() -> None:
    # Between events the planner flies its current plan; a vehicle far from its last setpoint
    # (wind, a manual move) is such an event.
    mission = _mission(_layout("uniform", np.random.default_rng(12)))
    planner = _default(mission, 3)
    positions = np.tile(np.asarray(mission.start, dtype=np.float64), (5, 1))
    coverage = for_mission(mission)
    active = np.ones(5, dtype=np.bool_)
    for step in range(1, 401):
        if step == 5:
            positions = positions.copy()
            positions[0] = (2.0, 97.0)  # blown into the far corner
        setpoints = planner.step(positions, coverage, active)
        assert np.all(np.linalg.norm(setpoints - positions, axis=1) <= mission.max_step + 1e-9)
        coverage = cov.advance(coverage, positions, setpoints, t_s=float(step), step=step)
        positions = setpoints
        if coverage.all_covered:
            break
    assert coverage.all_covered


def test_same_seed_same_flight() -> None:
    mission = _mission(_layout("adversarial", np.random.default_rng(8)))
    first = run_once(mission, seed=11, max_steps=400)
    second = run_once(mission, seed=11, max_steps=400)
    assert np.array_equal(first.tracks_xy, second.tracks_xy)


def test_the_cheap_mode_for_large_swarms_covers_everything() -> None:
    mission = _mission(_layout("uniform", np.random.default_rng(9)), vehicles=8)
    planner = make_planner(
        "abc-levy-assign", mission, np.random.default_rng(0), params={"large_size": 1}
    )
    assert _fly(mission, planner)[0] is not None


def test_unknown_and_bad_knobs_name_the_field() -> None:
    mission = _mission(_layout("uniform", np.random.default_rng(0)))
    with pytest.raises(ParamsError) as unknown:
        make_planner("abc-levy-assign", mission, np.random.default_rng(0), params={"colony": 3})
    assert unknown.value.field == "algorithm.params.colony"
    with pytest.raises(ParamsError) as bad:
        make_planner(
            "abc-levy-assign", mission, np.random.default_rng(0), params={"food_sources": 1.5}
        )
    assert bad.value.field == "algorithm.params.food_sources"


def test_the_levy_weight_adapts_to_how_clustered_the_hotspots_are() -> None:
    rng = np.random.default_rng(0)
    scattered = [adaptive_factor(rng.uniform(0, 99, (40, 2))) for _ in range(10)]
    clustered = [adaptive_factor(_layout("clusters", rng)) for _ in range(10)]
    assert 0.7 < statistics.median(scattered) < 1.3
    assert statistics.median(clustered) > statistics.median(scattered)
    assert adaptive_factor(_layout("line", rng)) > 1.3


def test_the_flight_turns_toward_the_next_hotspot_once_the_disk_is_reached() -> None:
    positions = np.array([[0.0, 0.0]])
    first, second = np.array([[4.0, 0.0]]), np.array([[4.0, 20.0]])
    out = fly_plan(positions, first, second, max_step=5.0, aim_radius=2.5)
    assert np.isclose(np.linalg.norm(out[0]), 5.0)
    assert out[0, 1] > 0.5  # bent toward the next one
    a, b = positions[0], out[0]
    t = np.clip(np.dot(first[0] - a, b - a) / np.dot(b - a, b - a), 0, 1)
    assert np.linalg.norm(a + t * (b - a) - first[0]) <= 2.5 + 1e-9  # still covers the first


def test_oracle_on_a_tiny_instance() -> None:
    sys.path.insert(0, str(ROOT / "tools"))
    import oracle

    xy = np.array([[50.0, 30.0], [50.0, 60.0], [50.0, 90.0], [10.0, 10.0]])
    sol = oracle.solve((50.0, 0.0), xy, n_vehicles=2, cover_radius=3.0, time_limit_s=0.5)
    assert sorted(h for r in sol.routes for h in r) == [0, 1, 2, 3]
    assert (0, 1, 2) in sol.routes  # the three in a column are one vehicle's straight run
    assert sol.makespan_cells == pytest.approx(90.0 - 3.0 - 2 * 1.5 * 1, abs=1e-6)
    mission = _mission(xy, vehicles=2)
    steps, _ = _fly(mission, oracle.RoutePlanner(mission, sol.routes))
    assert steps is not None
    assert steps >= np.ceil((90.0 - 3.0) / 5.0)
