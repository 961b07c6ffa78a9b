"""Moves that keep their distance: segment distances, conflicts, their fixes; closing pairs."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial import cKDTree

from bee_gcs.optimiser.deconflict import (
    SLACK,
    closing_pairs,
    conflicts,
    deconflict,
    deconflict_outward,
    escape_points,
    segment_distances,
    spread_points,
)
from bee_gcs.optimiser.spatial import close_pairs

coordinate = st.floats(-20.0, 20.0, allow_nan=False)


def sampled_distance(a0: np.ndarray, a1: np.ndarray, b0: np.ndarray, b1: np.ndarray) -> float:
    """The distance between two segments by brute force over 801 points of each."""
    s = np.linspace(0.0, 1.0, 801)[:, None]
    a, b = a0 + (a1 - a0) * s, b0 + (b1 - b0) * s
    return float(cKDTree(b).query(a)[0].min())


@settings(max_examples=100, deadline=None)
@given(
    st.integers(2, 3).flatmap(
        lambda dim: st.lists(
            st.lists(coordinate, min_size=dim, max_size=dim), min_size=4, max_size=4
        )
    ),
    st.sampled_from(["segments", "a is a point", "b is a point", "parallel"]),
)
def test_segment_distance_is_the_closest_any_two_points_come(
    ends: list[list[float]], shape: str
) -> None:
    a0, a1, b0, b1 = (np.array([p]) for p in ends)
    if shape == "a is a point":
        a1 = a0.copy()
    elif shape == "b is a point":
        b1 = b0.copy()
    elif shape == "parallel":
        b1 = b0 + 0.5 * (a1 - a0)
    got = float(segment_distances(a0, a1, b0, b1)[0])
    sampled = sampled_distance(a0[0], a1[0], b0[0], b1[0])
    # Sampling overestimates by at most half a sample spacing of each segment.
    spacing = (np.linalg.norm(a1 - a0) + np.linalg.norm(b1 - b0)) / 800.0
    assert got <= sampled + 1e-9
    assert got >= sampled - spacing - 1e-9


def test_two_neighbours_that_swap_sides_are_a_conflict_and_one_waits() -> None:
    # Issue 18: vehicles 3 and 4 launched 7.5 m apart, were sent north 50 m to points
    # 5 m apart on each other's side, and passed 0.2 m apart. In metres, separation 10.
    start = np.array([[0.0, 0.0], [7.5, 0.0]])
    end = np.array([[4.5, 50.0], [-0.5, 50.0]])
    pairs, gaps = conflicts(start, end, 10.0)
    assert pairs.tolist() == [[0, 1]] and gaps[0] < 0.5
    fixed = deconflict(start, end, np.array([True, True]), 10.0)
    # The shorter move waits a step while the other passes its launch point 7.4 m off.
    assert fixed.tolist() == [[0.0, 0.0], [-0.5, 50.0]]
    assert conflicts(start, fixed, 10.0)[0].shape[0] == 0


def test_two_that_would_trade_places_trade_setpoints_instead() -> None:
    # Head on: neither can wait while the other flies through where it waits.
    start = np.array([[0.0, 0.0], [30.0, 0.0]])
    end = np.array([[30.0, 1.0], [0.0, -1.0]])
    fixed = deconflict(start, end, np.array([True, True]), 5.0)
    assert fixed.tolist() == [[0.0, -1.0], [30.0, 1.0]]


def test_a_move_past_a_vehicle_out_of_our_hands_holds_and_that_vehicle_is_never_moved() -> None:
    start = np.array([[0.0, 0.0], [20.0, 1.0]])
    end = np.array([[40.0, 0.0], [25.0, 30.0]])  # the second is a pilot's: not ours
    fixed = deconflict(start, end, np.array([True, False]), 5.0)
    assert fixed.tolist() == [[0.0, 0.0], [20.0, 1.0]]


@st.composite
def swarms(draw: st.DrawFn) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """Positions and setpoints, each at least `sep` apart, moves up to 5 x sep; who is ours."""
    sep = draw(st.floats(0.5, 3.0))
    n = draw(st.integers(2, 20))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))

    def spread(points: np.ndarray) -> np.ndarray:
        kept: list[np.ndarray] = []
        for p in points:
            if all(np.linalg.norm(p - q) >= sep for q in kept):
                kept.append(p)
        return np.array(kept)

    start = spread(rng.uniform(0.0, 8.0 * sep, (n * 4, 2)))[:n]
    end = start + rng.uniform(-5.0 * sep, 5.0 * sep, start.shape)
    movable = rng.random(start.shape[0]) < 0.8
    return start, end, movable, sep


@settings(max_examples=200, deadline=None)
@given(swarms())
def test_deconflicted_moves_are_pairwise_clear_and_only_ours_change(
    swarm: tuple[np.ndarray, np.ndarray, np.ndarray, float],
) -> None:
    start, end, movable, sep = swarm
    fixed = deconflict(start, end, movable, sep)
    assert conflicts(start, fixed, sep)[0].shape[0] == 0
    # Every move is its own, held, or one of the planned setpoints traded.
    planned = {tuple(p) for p in end[movable]}
    for k in range(start.shape[0]):
        if not movable[k]:
            assert np.array_equal(fixed[k], start[k])
        else:
            assert np.array_equal(fixed[k], start[k]) or tuple(fixed[k]) in planned
    # Clear pairs of the plan, checked on their own, keep exactly that: nothing changes
    # for a swarm whose moves were clear to begin with.
    if conflicts(start, np.where(movable[:, None], end, start), sep)[0].shape[0] == 0:
        assert np.array_equal(fixed, np.where(movable[:, None], end, start))


def test_a_pair_launched_closer_than_the_separation_may_fan_out_but_not_close_in() -> None:
    start = np.array([[0.0, 0.0], [7.5, 0.0]])
    apart = np.array([[-3.0, 50.0], [10.5, 50.0]])
    assert conflicts(start, apart, 10.0)[0].shape[0] == 0
    closer = np.array([[2.0, 50.0], [7.5, 50.0]])
    assert conflicts(start, closer, 10.0)[0].shape[0] == 1
    assert 0.0 < SLACK < 0.1


def test_closing_pairs_look_ahead_on_the_velocities() -> None:
    xyz = np.array([[0.0, 0.0, 30.0], [30.0, 0.0, 30.0], [0.0, 20.0, 30.0], [0.0, 20.0, 33.0]])
    velocity = np.array([[8.0, 0.0, 0.0], [-8.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    pairs, now, closest = closing_pairs(xyz, velocity, 5.0, 3.0)
    # Head-on at 16 m/s, 30 m apart: within 5 m in under 3 s. The other two are 3 m apart
    # one above the other: inside the limit now.
    assert sorted(map(tuple, pairs.tolist())) == [(0, 1), (2, 3)]
    assert closest.min() == 0.0 and now.max() == 30.0
    # Flying side by side 10 m apart is no conflict.
    side = np.array([[0.0, 0.0, 30.0], [0.0, 10.0, 30.0]])
    along = np.array([[8.0, 0.0, 0.0], [8.0, 0.0, 0.0]])
    assert closing_pairs(side, along, 5.0, 3.0)[0].shape[0] == 0


def test_escape_points_push_a_pair_apart_and_a_fixed_vehicle_stays() -> None:
    xy = np.array([[0.0, 0.0], [2.0, 0.0], [50.0, 50.0], [50.0, 50.0]])
    pairs = np.array([[0, 1], [2, 3]])
    out = escape_points(xy, pairs, np.array([True, True, True, False]), 6.0)
    assert out[0].tolist() == [-2.0, 0.0] and out[1].tolist() == [4.0, 0.0]
    assert np.array_equal(out[3], xy[3])  # not ours: never moved
    assert np.linalg.norm(out[2] - out[3]) == pytest.approx(6.0)


def spread_in_waves(
    pads: np.ndarray, movable: np.ndarray, sep: float, waves: int = 30
) -> list[np.ndarray]:
    """Every wave of moves the spread before the survey flies (flight/spread.py): from
    where the vehicles are to their spread points, one at a time, the outer ones first;
    the positions after each wave."""
    goals = spread_points(pads, movable, 2.0 * sep)
    at = [pads]
    for _ in range(waves):
        here = at[-1]
        if np.array_equal(here, goals):
            break
        moves = deconflict_outward(here, goals, movable, sep)
        # Each wave is clear as any move is: a pair already too close only moves apart.
        assert conflicts(here, moves, sep)[0].shape[0] == 0
        assert not np.array_equal(moves, here), "nobody could move"
        at.append(moves)
    return at


ROW = [np.column_stack([np.arange(n) * 2.0, np.zeros(n)]) for n in (2, 3, 5, 8, 12)]
GRID = np.array([[x, y] for x in range(4) for y in range(3)], dtype=np.float64) * 2.5


@pytest.mark.parametrize(
    "pads", [*ROW, GRID], ids=["row2", "row3", "row5", "row8", "row12", "grid"]
)
def test_pads_closer_than_the_separation_spread_apart_in_clear_waves(pads: np.ndarray) -> None:
    # A team's launch pads 2 m apart in a row (or a 2.5 m grid), the separation 5 m:
    # held, every pair would stay too close (the survey stalled); spread, the outer ones
    # first, each pair only moves apart.
    n = pads.shape[0]
    movable = np.ones(n, dtype=np.bool_)
    at = spread_in_waves(pads, movable, 5.0)
    assert close_pairs(at[-1], 10.0)[0].shape[0] == 0, f"still too close after {len(at) - 1} waves"
    assert len(at) - 1 <= n  # the outer ones first, then the next ones in
    start = np.linalg.norm(pads[:, None] - pads[None], axis=2)
    i, j = np.triu_indices(n, 1)
    for before, after in itertools.pairwise(at):
        gap = segment_distances(before[i], after[i], before[j], after[j])
        assert (gap >= np.minimum(start[i, j], 5.0) - SLACK * 5.0 - 1e-9).all()


def test_one_pair_at_a_time_holds_a_row_that_moving_out_in_turn_spreads() -> None:
    # Why the spread has its own order: `deconflict` fixes the closest pair first and,
    # with every vehicle of a row too close to the next, ends holding them all.
    pads = ROW[3]
    goals = spread_points(pads, np.ones(8, dtype=np.bool_), 10.0)
    assert np.all(np.diff(goals[:, 0]) > 0)  # still in their order along the row
    held = deconflict(pads, goals, np.ones(8, dtype=np.bool_), 5.0)
    moved = deconflict_outward(pads, goals, np.ones(8, dtype=np.bool_), 5.0)
    assert (held != pads).any(axis=1).sum() < (moved != pads).any(axis=1).sum()


def test_a_vehicle_not_ours_beside_the_pads_stays_and_ours_spread_away_from_it() -> None:
    pads = np.array([[0.0, 0.0], [2.0, 0.0], [4.0, 0.0]])
    movable = np.array([True, False, True])  # the middle one is a pilot's
    at = spread_in_waves(pads, movable, 5.0)
    assert np.array_equal(at[-1][1], pads[1])
    assert close_pairs(at[-1], 10.0)[0].shape[0] == 0


@settings(max_examples=100, deadline=None)
@given(st.integers(2, 12), st.integers(0, 2**32 - 1))
def test_spread_points_leave_every_pair_apart_and_fixed_points_where_they_are(
    n: int, seed: int
) -> None:
    rng = np.random.default_rng(seed)
    xy = rng.uniform(0.0, 6.0, (n, 2))
    movable = rng.random(n) < 0.8
    movable[0] = True
    out = spread_points(xy, movable, 5.0)
    assert np.array_equal(out[~movable], xy[~movable])
    pairs, _ = close_pairs(out, 5.0)
    assert not movable[pairs].any(axis=1).any()  # only two fixed points may stay close
