"""Coverage: segments reaching hotspots, visit counts, placements."""

from __future__ import annotations

import numpy as np

from bee_gcs import coverage as cov


def _state(hotspots: list[list[float]], n: int = 2) -> cov.CoverageState:
    return cov.initial(
        np.array(hotspots),
        np.ones(len(hotspots)),
        grid_size=(20, 20),
        cover_radius=1.0,
        n_vehicles=n,
    )


def test_a_segment_passing_within_the_radius_covers_a_hotspot() -> None:
    state = _state([[5.0, 5.5], [5.0, 8.0]])
    after = cov.advance(state, np.array([[0.0, 5.0]]), np.array([[10.0, 5.0]]), t_s=6.0, step=1)
    assert after.covered.tolist() == [True, False]
    assert after.covered_by[0] == 0
    assert after.covered_step[0] == 1
    assert after.covered_t_s[0] == 6.0
    np.testing.assert_allclose(after.closest_xy[0], [5.0, 5.0])


def test_the_endpoints_alone_would_miss_what_the_segment_covers() -> None:
    state = _state([[5.0, 5.0]])
    after = cov.advance(state, np.array([[0.0, 5.0]]), np.array([[10.0, 5.0]]), t_s=1, step=1)
    assert after.all_covered


def test_the_closest_vehicle_gets_the_placement_and_state_is_not_mutated() -> None:
    state = _state([[5.0, 5.0]])
    starts = np.array([[4.0, 0.0], [5.0, 4.5]])
    ends = np.array([[4.0, 10.0], [5.0, 4.5]])
    after = cov.advance(state, starts, ends, t_s=1, step=1)
    assert after.covered_by[0] == 1
    assert not state.covered[0]


def test_inactive_vehicles_cover_nothing() -> None:
    state = _state([[5.0, 5.0]])
    after = cov.advance(
        state,
        np.array([[5.0, 5.0]]),
        np.array([[5.0, 5.0]]),
        t_s=1,
        step=1,
        active=np.array([False]),
    )
    assert not after.covered.any()


def test_visits_count_entries_not_hovering() -> None:
    state = _state([[19.0, 19.0]], n=1)
    here = np.array([[3.0, 3.0]])
    state = cov.advance(state, here, here, t_s=1, step=1)
    state = cov.advance(state, here, here, t_s=2, step=2)
    assert state.visits[3, 3] == 1
    state = cov.advance(state, here, np.array([[6.0, 3.0]]), t_s=3, step=3)
    assert state.visits[3, 3:7].tolist() == [1, 1, 1, 1]
    assert state.visits.sum() == 4


def test_hotspots_can_be_added_and_removed() -> None:
    state = cov.with_hotspot(_state([[1.0, 1.0]]), 10.0, 10.0, 2.0)
    assert state.n_hotspots == 2 and state.weights[1] == 2.0
    state = cov.advance(state, np.array([[10.0, 9.5]]), np.array([[10.0, 9.5]]), t_s=1, step=1)
    assert state.covered.tolist() == [False, True]
    state = cov.without_hotspot(state, 0)
    assert state.all_covered and state.weighted_covered == 2.0
