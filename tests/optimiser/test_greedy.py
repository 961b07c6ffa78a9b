"""`greedy`, the baseline: nearest unclaimed hotspot, claims kept, shared helpers."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from bee_gcs import coverage as cov
from bee_gcs.coverage import for_mission
from bee_gcs.errors import ParamsError
from bee_gcs.mission_file import load_mission
from bee_gcs.optimiser import make_planner
from bee_gcs.optimiser.claims import HotspotTable, claim_nearest
from bee_gcs.simulate import run_once

ROOT = Path(__file__).resolve().parents[2]
PAPER = ROOT / "missions" / "paper-20-hotspots.yaml"


def test_covers_the_paper_missions() -> None:
    for name in ("paper-20-hotspots.yaml", "paper-adversarial.yaml"):
        run = run_once(load_mission(ROOT / "missions" / name), seed=0, algorithm="greedy")
        assert run.metrics.steps_to_cover_all is not None


def test_is_deterministic() -> None:
    mission = load_mission(PAPER)
    first = run_once(mission, seed=0, algorithm="greedy")
    second = run_once(mission, seed=5, algorithm="greedy")
    assert np.array_equal(first.tracks_xy, second.tracks_xy)


def test_vehicles_head_for_distinct_hotspots() -> None:
    mission = load_mission(PAPER)
    planner = make_planner("greedy", mission, np.random.default_rng(0))
    positions = np.array([[50.0, 0.0], [50.0, 0.0], [20.0, 20.0], [80.0, 10.0], [5.0, 95.0]])
    setpoints = planner.step(positions, for_mission(mission), np.ones(5, dtype=np.bool_))
    xy = np.array([[h.x, h.y] for h in mission.hotspots])
    heading = setpoints - positions
    goals = []
    for p, d in zip(positions, heading, strict=True):
        cosine = (xy - p) @ d / (np.linalg.norm(xy - p, axis=1) * np.linalg.norm(d))
        goals.append(int(np.argmax(cosine)))
    assert len(set(goals)) == 5


def test_claim_nearest_is_the_greedy_matching() -> None:
    hotspots = np.array([[0.0, 1.0], [0.0, 2.0], [0.0, 3.0], [10.0, 0.0]])
    vehicles = np.array([[0.0, 0.0], [0.0, 0.0], [9.0, 0.0], [0.0, 0.0], [0.0, 0.0]])
    claim = claim_nearest(vehicles, hotspots)
    assert claim.tolist() == [0, 1, 3, 2, -1]  # co-located vehicles take the nearest in turn


def test_claim_nearest_scales_to_a_co_located_swarm() -> None:
    rng = np.random.default_rng(0)
    hotspots = rng.uniform(0, 999, (1000, 2))
    claim = claim_nearest(np.zeros((1000, 2)), hotspots)
    assert sorted(claim.tolist()) == list(range(1000))


def test_hotspot_ids_survive_additions_and_removals() -> None:
    mission = load_mission(PAPER)
    state = for_mission(mission)
    table = HotspotTable()
    before = table.ids(state.hotspots_xy)
    state = cov.with_hotspot(cov.without_hotspot(state, 3), 1.0, 2.0, 1.0)
    after = table.ids(state.hotspots_xy)
    assert after[:-1].tolist() == np.delete(before, 3).tolist()
    assert after[-1] == len(before)


def test_rejects_any_knob() -> None:
    with pytest.raises(ParamsError) as err:
        make_planner("greedy", load_mission(PAPER), np.random.default_rng(0), params={"k": 1.0})
    assert err.value.field == "algorithm.params.k"


def test_a_pure_search_with_nothing_listed_holds_instead_of_raising() -> None:
    """Nothing to fly to: greedy only spreads out of the shared launch point and holds."""
    mission = load_mission(ROOT / "missions" / "pure-search.yaml")
    run = run_once(mission, seed=0, algorithm="greedy", max_steps=20)
    moved = np.linalg.norm(run.tracks_xy[-1] - run.tracks_xy[0], axis=1)
    assert (moved < mission.max_step).all(), moved
