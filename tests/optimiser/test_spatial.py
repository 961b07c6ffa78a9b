"""The separation watchdog's neighbour queries: from a spatial index, the dense answer.

Issue 24: the watchdog built a distance matrix of every airborne pair on every
tick (43 ms at 1,000 vehicles). The indexed queries must give exactly what that
matrix gave: the same nearest pair at the same distance, the same close pairs in
the same order at the same distances, on any layout, on both sides of the size
where the dense arithmetic hands over to the KD-tree.
"""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from bee_gcs.optimiser.spatial import close_pairs, closest_pair


def dense(points: np.ndarray) -> np.ndarray:
    """The watchdog's old distance matrix, the diagonal excluded."""
    gaps = np.linalg.norm(points[:, None, :] - points[None, :, :], axis=2)
    np.fill_diagonal(gaps, np.inf)
    return gaps


@st.composite
def layouts(draw: st.DrawFn) -> np.ndarray:
    """Up to 150 vehicles in 2D or 3D: scattered, or on a lattice (equal distances, ties)."""
    n = draw(st.integers(0, 150))
    dim = draw(st.sampled_from([2, 3]))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    span = draw(st.sampled_from([5.0, 50.0, 500.0]))
    if draw(st.booleans()):
        return rng.integers(0, 8, (n, dim)).astype(np.float64) * 2.5
    return rng.uniform(0.0, span, (n, dim))


@settings(max_examples=300, deadline=None)
@given(layouts())
def test_the_nearest_pair_is_the_dense_matrix_s_first_nearest(points: np.ndarray) -> None:
    i, j, d = closest_pair(points)
    if points.shape[0] < 2:
        assert (i, j, d) == (-1, -1, np.inf)
        return
    gaps = dense(points)
    a, b = np.unravel_index(int(np.argmin(gaps)), gaps.shape)
    assert (i, j) == (int(a), int(b))
    assert d == gaps[a, b]


@settings(max_examples=300, deadline=None)
@given(layouts(), st.sampled_from([0.0, 1.0, 2.5, 5.0, 5.5, 40.0]))
def test_the_close_pairs_are_the_dense_matrix_s_row_by_row(
    points: np.ndarray, radius: float
) -> None:
    pairs, dist = close_pairs(points, radius)
    if points.shape[0] < 2:
        assert pairs.shape == (0, 2) and dist.shape == (0,)
        return
    gaps = dense(points)
    i, j = np.nonzero(np.triu(gaps < radius, 1))
    assert pairs.tolist() == np.stack([i, j], axis=1).tolist()
    assert dist.tolist() == gaps[i, j].tolist()
