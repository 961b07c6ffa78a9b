"""`abc-levy`, the paper's Algorithm 1: it covers the paper's missions, deterministically."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from bee_gcs import coverage as cov
from bee_gcs.coverage import for_mission
from bee_gcs.mission import Grid, Hotspot, Mission, Vehicles
from bee_gcs.mission_file import load_mission
from bee_gcs.optimiser import make_planner
from bee_gcs.simulate import run_once

MISSIONS = Path(__file__).resolve().parents[2] / "missions"


def paper_mission() -> Mission:
    mission = load_mission(MISSIONS / "paper-20-hotspots.yaml")
    # The paper's setting, whatever the file's default algorithm.
    assert (mission.grid.size_x, mission.grid.size_y) == (100, 100)
    assert len(mission.hotspots) == 20
    assert mission.vehicles.count == 5
    assert mission.start == (50.0, 0.0)
    assert mission.max_step == 5
    assert mission.algorithm.levy_weight == 3.0
    assert mission.limits.max_steps == 3000
    return mission


def test_covers_the_paper_mission_on_20_seeds() -> None:
    mission = paper_mission()
    steps = []
    for seed in range(20):
        run = run_once(mission, seed=seed, algorithm="abc-levy")
        assert run.metrics.covered == 20, seed
        steps.append(run.metrics.steps_to_cover_all)
    assert all(s is not None and s <= mission.limits.max_steps for s in steps)


def test_covers_the_adversarial_case_the_baselines_get_stuck_on() -> None:
    mission = load_mission(MISSIONS / "paper-adversarial.yaml")
    for seed in range(5):
        run = run_once(mission, seed=seed, algorithm="abc-levy")
        assert run.metrics.steps_to_cover_all is not None, seed


def test_the_same_seed_gives_byte_identical_runs_and_seeds_differ() -> None:
    mission = paper_mission()
    a = run_once(mission, seed=3, algorithm="abc-levy", max_steps=150)
    b = run_once(mission, seed=3, algorithm="abc-levy", max_steps=150)
    c = run_once(mission, seed=4, algorithm="abc-levy", max_steps=150)
    assert a.tracks_xy.tobytes() == b.tracks_xy.tobytes()
    assert a.metrics == b.metrics
    assert a.tracks_xy.tobytes() != c.tracks_xy.tobytes()


def fly(
    mission: Mission,
    planner_seed: int,
    *,
    steps: int,
    active_at: object = None,
    state: cov.CoverageState | None = None,
    add_at: dict[int, tuple[float, float]] | None = None,
) -> cov.CoverageState:
    """Ideal kinematics, like simulate, with an active mask and hotspots changing in flight."""
    planner = make_planner("abc-levy", mission, np.random.default_rng(planner_seed))
    n = mission.vehicles.count
    positions = np.tile(np.asarray(mission.start, dtype=np.float64), (n, 1))
    state = state or for_mission(mission)
    for step in range(1, steps + 1):
        active = active_at(step) if callable(active_at) else np.ones(n, dtype=bool)
        if add_at and step in add_at:
            state = cov.with_hotspot(state, *add_at[step], 2.0)
        out = planner.step(positions, state, active)
        state = cov.advance(state, positions, out, t_s=float(step), step=step, active=active)
        positions = out
        if state.all_covered:
            break
    return state


def test_a_lost_vehicle_leaves_the_plan_and_the_others_take_its_share() -> None:
    mission = paper_mission()

    def active_at(step: int) -> np.ndarray:
        mask = np.ones(5, dtype=bool)
        mask[1] = not 5 <= step < 400  # lost early, back much later
        mask[3] = step < 30  # lost for good
        return mask

    state = fly(mission, 0, steps=3000, active_at=active_at)
    assert state.all_covered
    # The vehicle lost for good covered nothing after it left.
    assert np.all(state.covered_step[state.covered_by == 3] < 30)


def test_a_hotspot_added_in_flight_is_covered() -> None:
    mission = paper_mission()
    state = fly(mission, 1, steps=3000, add_at={20: (95.0, 95.0), 60: (2.0, 97.0)})
    assert state.n_hotspots == 22
    assert state.all_covered


def test_zone_escape_flies_straight_at_the_nearest_open_hotspot() -> None:
    # No Levy step, no safe zone: outside every zone the bee beelines at max_step.
    mission = Mission(
        name="escape",
        path="<code>",
        grid=Grid(100, 100),
        start=(0.0, 0.0),
        hotspots=(Hotspot(60.0, 80.0), Hotspot(99.0, 99.0)),
        vehicles=Vehicles(count=1),
        max_step=5.0,
    )
    planner = make_planner(
        "abc-levy",
        mission,
        np.random.default_rng(0),
        levy_weight=0.0,
        params={"safe_radius": 0.0, "onlookers": 0.0},
    )
    state = for_mission(mission)
    position = np.array([[0.0, 0.0]])
    for _ in range(10):
        out = planner.step(position, state, np.ones(1, dtype=bool))
        move = out[0] - position[0]
        assert np.linalg.norm(move) == pytest.approx(5.0)
        np.testing.assert_allclose(move / 5.0, np.array([0.6, 0.8]), atol=1e-9)
        position = out


def test_a_stagnating_bee_scouts_by_flying_not_by_teleporting() -> None:
    mission = replace(paper_mission(), vehicles=Vehicles(count=1))
    planner = make_planner(
        "abc-levy",
        mission,
        np.random.default_rng(5),
        params={"stagnation_limit": 3.0, "zone_radius": 200.0},
    )
    state = for_mission(mission)
    position = np.array([[50.0, 0.0]])
    scouted = 0
    for _ in range(300):
        out = planner.step(position, state, np.ones(1, dtype=bool))
        assert np.linalg.norm(out - position) <= mission.max_step + 1e-9
        if planner._scouting[0]:  # type: ignore[attr-defined]
            # A scout flies straight at its random point, one max_step at a time.
            target = planner._scout_xy[0]  # type: ignore[attr-defined]
            gap = target - position[0]
            expected = position[0] + gap * min(1.0, mission.max_step / np.linalg.norm(gap))
            np.testing.assert_allclose(out[0], expected, atol=1e-9)
            scouted += 1
        position = out
    assert scouted > 10
