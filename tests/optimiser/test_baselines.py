"""The paper's baselines: PSO's update, Karaboga's ABC moves, the lawnmower sweep."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from bee_gcs import coverage as cov
from bee_gcs.coverage import for_mission
from bee_gcs.mission import Grid, Hotspot, Mission, Vehicles
from bee_gcs.mission_file import load_mission
from bee_gcs.optimiser import make_planner
from bee_gcs.optimiser.abc import greedy_select, karaboga_candidates
from bee_gcs.optimiser.lawnmower import lane_ys
from bee_gcs.optimiser.pso import pso_update
from bee_gcs.simulate import run_once

ROOT = Path(__file__).resolve().parents[2]


def sphere(x: np.ndarray) -> np.ndarray:
    total: np.ndarray = np.sum(x * x, axis=1)
    return total


def test_pso_update_converges_on_a_sphere() -> None:
    rng = np.random.default_rng(0)
    x = rng.uniform(-10.0, 10.0, (30, 3))
    v = np.zeros_like(x)
    pbest, pbest_f = x.copy(), sphere(x)
    start_best = pbest_f.min()
    for _ in range(300):
        gbest = pbest[np.argmin(pbest_f)]
        x, v = pso_update(x, v, pbest, gbest, rng, omega=0.7, c1=1.5, c2=1.5)
        f = sphere(x)
        better = f < pbest_f
        pbest[better], pbest_f[better] = x[better], f[better]
    assert start_best > 1.0
    assert pbest_f.min() < 1e-8


def test_pso_update_is_the_papers_equation() -> None:
    x = np.array([[1.0, 2.0]])
    v = np.array([[0.5, -0.5]])
    p = np.array([[3.0, 3.0]])
    g = np.array([[0.0, 5.0]])
    x_new, v_new = pso_update(x, v, p, g, np.random.default_rng(9), omega=0.7, c1=1.5, c2=2.0)
    r = np.random.default_rng(9)
    r1, r2 = r.uniform(0, 1, (1, 2)), r.uniform(0, 1, (1, 2))
    expected_v = 0.7 * v + 1.5 * r1 * (p - x) + 2.0 * r2 * (g - x)
    np.testing.assert_allclose(v_new, expected_v)
    np.testing.assert_allclose(x_new, x + expected_v)
    _, capped = pso_update(x, v * 100, p, g, np.random.default_rng(9), omega=1, c1=0, c2=0, v_max=5)
    assert np.linalg.norm(capped) <= 5.0 + 1e-12


def test_karaboga_moves_one_dimension_toward_or_away_from_a_partner() -> None:
    rng = np.random.default_rng(1)
    sources = rng.uniform(0.0, 100.0, (50, 2))
    for _ in range(20):
        cand = karaboga_candidates(sources, rng)
        changed = cand != sources
        assert np.all(changed.sum(axis=1) <= 1)
        rows, dims = np.nonzero(changed)
        # |v_ij - x_ij| <= |x_ij - x_kj| <= the spread of the sources.
        spread = sources.max(axis=0) - sources.min(axis=0)
        assert np.all(np.abs(cand[rows, dims] - sources[rows, dims]) <= spread[dims])
    lone = np.array([[3.0, 4.0]])
    np.testing.assert_array_equal(karaboga_candidates(lone, rng), lone)


def test_greedy_selection_keeps_each_sources_best_strictly_better_candidate() -> None:
    sources = np.zeros((3, 2))
    fitness = np.array([1.0, 2.0, 0.0])
    which = np.array([0, 0, 1, 2])
    cand = np.array([[1.0, 1.0], [2.0, 2.0], [3.0, 3.0], [4.0, 4.0]])
    cand_f = np.array([1.5, 3.0, 2.0, 0.0])
    new, new_f, improved = greedy_select(sources, fitness, which, cand, cand_f)
    np.testing.assert_array_equal(new, [[2.0, 2.0], [0.0, 0.0], [0.0, 0.0]])
    np.testing.assert_array_equal(new_f, [3.0, 2.0, 0.0])
    np.testing.assert_array_equal(improved, [True, False, False])


@settings(max_examples=200, deadline=None)
@given(st.integers(1, 500), st.floats(0.05, 20.0), st.floats(0.0, 0.9))
def test_lanes_put_every_row_within_the_cover_radius(
    size_y: int, radius: float, overlap: float
) -> None:
    ys = lane_ys(size_y, radius, overlap)
    rows = np.linspace(0.0, size_y - 1, 997)
    gaps = np.abs(rows[:, None] - ys[None, :]).min(axis=1)
    assert gaps.max() <= radius + 1e-9
    assert np.all((ys >= 0.0) & (ys <= size_y - 1))


def sweep_mission(
    size: tuple[int, int], radius: float, max_step: float, n: int, spots: list[tuple[float, float]]
) -> Mission:
    return Mission(
        name="sweep",
        path="<code>",
        grid=Grid(*size),
        start=(0.0, 0.0),
        hotspots=tuple(Hotspot(x, y) for x, y in spots),
        vehicles=Vehicles(count=n),
        cover_radius=radius,
        max_step=max_step,
    )


def fly(mission: Mission, algorithm: str, steps: int, lost: int | None = None) -> cov.CoverageState:
    planner = make_planner(algorithm, mission, np.random.default_rng(0))
    n = mission.vehicles.count
    positions = np.tile(np.asarray(mission.start, dtype=np.float64), (n, 1))
    state = for_mission(mission)
    for step in range(1, steps + 1):
        active = np.ones(n, dtype=bool)
        if lost is not None and step >= 10:
            active[lost] = False
        out = planner.step(positions, state, active)
        state = cov.advance(state, positions, out, t_s=float(step), step=step, active=active)
        positions = out
        if state.all_covered:
            break
    return state


@st.composite
def sweeps(draw: st.DrawFn) -> Mission:
    size = (draw(st.integers(1, 50)), draw(st.integers(1, 50)))
    spot = st.tuples(st.floats(0, size[0] - 1), st.floats(0, size[1] - 1))
    spots = draw(st.lists(spot, min_size=1, max_size=15, unique=True))
    return sweep_mission(
        size, draw(st.floats(1.0, 5.0)), draw(st.floats(1.0, 8.0)), draw(st.integers(1, 6)), spots
    )


@settings(max_examples=40, deadline=None)
@given(sweeps())
def test_lawnmower_covers_every_hotspot_on_any_grid(mission: Mission) -> None:
    assert fly(mission, "lawnmower", steps=5000).all_covered


def test_lawnmower_covers_everything_when_a_vehicle_is_lost_mid_sweep() -> None:
    rng = np.random.default_rng(3)
    spots = [(float(x), float(y)) for x, y in rng.uniform(0.0, 99.0, (40, 2))]
    mission = sweep_mission((100, 100), 3.0, 5.0, 5, spots)
    state = fly(mission, "lawnmower", steps=3000, lost=2)
    assert state.all_covered
    assert np.all(state.covered_step[state.covered_by == 2] < 10)


def test_a_lawnmower_sweep_satisfies_the_stopping_rule_of_a_pure_search() -> None:
    # Lanes 2 x detect radius - 1 apart cover the cells between them wholly: one sweep at
    # p_detect 0.8 leaves the residual below 1 - confidence (it used to end on its budget).
    mission = load_mission(ROOT / "missions" / "pure-search.yaml")
    run = run_once(mission, seed=0, algorithm="lawnmower")
    assert run.stop_reason == "confident"
