"""The shared final stage: APF separation, the step limit, the grid; safe zone; zone escape."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from bee_gcs.optimiser.avoidance import escape_targets, finalise, repel
from bee_gcs.optimiser.spatial import pairs_within

GRID = (40, 30)
EPS = 1e-9


def min_gap(points: np.ndarray) -> float:
    d = np.linalg.norm(points[:, None, :] - points[None, :, :], axis=2)
    d[np.diag_indices_from(d)] = np.inf
    return float(d.min())


@st.composite
def spread_positions(draw: st.DrawFn) -> tuple[np.ndarray, float]:
    """Positions inside GRID at least `sep` apart (the feasible case), and `sep`."""
    sep = draw(st.floats(0.1, 3.0))
    n = draw(st.integers(2, 25))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    hi = np.array([GRID[0] - 1, GRID[1] - 1], dtype=float)
    points: list[np.ndarray] = []
    for candidate in rng.uniform(0.0, hi, (400, 2)):
        if all(np.linalg.norm(candidate - p) >= sep * 1.0001 for p in points):
            points.append(candidate)
        if len(points) == n:
            break
    return np.array(points), sep


@settings(max_examples=150, deadline=None)
@given(spread_positions(), st.integers(0, 2**32 - 1), st.floats(0.2, 8.0))
def test_commands_keep_the_safe_separation_when_positions_do(
    case: tuple[np.ndarray, float], seed: int, max_step: float
) -> None:
    positions, sep = case
    n = positions.shape[0]
    rng = np.random.default_rng(seed)
    # Desired points aimed at each other and at a few common points: the worst case.
    common = rng.uniform(0.0, 29.0, (3, 2))
    desired = np.where(
        rng.random((n, 1)) < 0.5, common[rng.integers(0, 3, n)], rng.uniform(-5, 45, (n, 2))
    )
    active = np.asarray(rng.random(n) < 0.8, dtype=np.bool_)
    out = finalise(
        desired, positions, active, max_step=max_step, grid_shape=GRID, min_separation=sep
    )
    assert min_gap(out) >= sep - EPS
    step = np.linalg.norm(out - positions, axis=1)
    assert np.all(step <= max_step + EPS)
    assert np.all(out >= 0.0)
    assert np.all(out <= np.array(GRID) - 1)
    np.testing.assert_array_equal(out[~active], positions[~active])


@settings(max_examples=60, deadline=None)
@given(
    st.integers(2, 12),
    st.floats(0.1, 1.0),
    st.sampled_from([(50.0, 0.0), (0.0, 0.0), (20.0, 15.0)]),
)
def test_a_swarm_launched_from_one_point_fans_out_in_one_step(
    n: int, sep: float, start: tuple[float, float]
) -> None:
    # Up to 12 vehicles 1 cell apart fit in the quarter disc of reach of a corner.
    positions = np.tile(start, (n, 1))
    grid = (100, 100)
    out = finalise(
        positions.copy(),
        positions,
        np.ones(n, dtype=bool),
        max_step=5.0,
        grid_shape=grid,
        min_separation=sep,
    )
    assert min_gap(out) >= sep - EPS
    assert np.all(np.linalg.norm(out - positions, axis=1) <= 5.0 + EPS)
    assert np.all((out >= 0.0) & (out <= 99.0))


def test_inactive_vehicles_are_obstacles_and_hold() -> None:
    positions = np.array([[10.0, 10.0], [12.0, 10.0]])
    desired = np.array([[12.0, 10.0], [30.0, 30.0]])  # vehicle 0 wants the lost one's spot
    out = finalise(
        desired,
        positions,
        np.array([True, False]),
        max_step=5.0,
        grid_shape=GRID,
        min_separation=1.0,
    )
    np.testing.assert_array_equal(out[1], positions[1])
    assert np.linalg.norm(out[0] - out[1]) >= 1.0 - EPS


def test_nothing_moves_when_nothing_is_active() -> None:
    positions = np.array([[1.0, 2.0], [3.0, 4.0]])
    out = finalise(
        positions + 9,
        positions,
        np.zeros(2, dtype=bool),
        max_step=5.0,
        grid_shape=GRID,
        min_separation=1.0,
    )
    np.testing.assert_array_equal(out, positions)


def test_far_apart_commands_are_only_clamped() -> None:
    positions = np.array([[5.0, 5.0], [30.0, 20.0]])
    desired = np.array([[5.0, 25.0], [30.0, 22.0]])
    out = finalise(
        desired,
        positions,
        np.ones(2, dtype=bool),
        max_step=5.0,
        grid_shape=GRID,
        min_separation=1.0,
    )
    np.testing.assert_allclose(out, [[5.0, 10.0], [30.0, 22.0]])


def test_large_swarms_use_the_kd_tree_path_and_still_separate() -> None:
    rng = np.random.default_rng(0)
    grid = (400, 400)
    positions = np.array([[x, y] for x in range(0, 400, 13) for y in range(0, 400, 13)], float)
    desired = positions + rng.normal(0.0, 6.0, positions.shape)
    out = finalise(
        desired,
        positions,
        np.ones(len(positions), dtype=bool),
        max_step=5.0,
        grid_shape=grid,
        min_separation=2.0,
    )
    assert pairs_within(out, 2.0 - EPS).shape[0] == 0


def test_repel_moves_each_close_pair_apart_by_the_radius() -> None:
    points = np.array([[10.0, 10.0], [11.0, 10.0], [30.0, 30.0]])
    out = repel(points, 2.0, np.random.default_rng(0))
    np.testing.assert_allclose(out, [[8.0, 10.0], [13.0, 10.0], [30.0, 30.0]])
    same = repel(np.array([[5.0, 5.0], [5.0, 5.0]]), 2.0, np.random.default_rng(0))
    assert np.linalg.norm(same[0] - same[1]) == pytest.approx(4.0)


def test_escape_targets_the_nearest_open_hotspot_outside_every_zone() -> None:
    points = np.array([[0.0, 0.0], [50.0, 50.0]])
    hotspots = np.array([[52.0, 50.0], [10.0, 0.0], [90.0, 90.0]])
    leave, targets = escape_targets(points, hotspots, zone_radius=5.0)
    np.testing.assert_array_equal(leave, [True, False])
    np.testing.assert_array_equal(targets[0], [10.0, 0.0])
    none, _ = escape_targets(points, np.zeros((0, 2)), zone_radius=5.0)
    assert not none.any()


def test_a_hundred_vehicles_launched_from_an_edge_fan_out_in_one_step() -> None:
    grid = (1000, 1000)
    for start in [(500.0, 0.0), (500.0, 500.0)]:
        positions = np.tile(start, (100, 1))
        out = finalise(
            positions.copy(),
            positions,
            np.ones(100, dtype=bool),
            max_step=5.0,
            grid_shape=grid,
            min_separation=0.5,
        )
        assert pairs_within(out, 0.5 - EPS).shape[0] == 0
        assert np.all(np.linalg.norm(out - positions, axis=1) <= 5.0 + EPS)
        assert np.all(out[:, 1] >= 0.0)


def test_a_vanishing_separation_does_not_overflow_the_seating_lattice() -> None:
    # Found by hypothesis: min_separation 2e-159 m squared the lattice size past a float.
    from bee_gcs.optimiser.avoidance import _sunflower

    points = _sunflower(2.1e-159, 1.0)
    assert points.shape == (4000, 2)
    assert np.all(np.hypot(points[:, 0], points[:, 1]) <= 1.0)
