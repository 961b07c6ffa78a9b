"""Neighbour queries and step limits shared by every planner. Pure numpy and scipy.

Small problems (the paper's 5 vehicles x 20 hotspots) are answered by dense
numpy arithmetic, which beats building a KD-tree; large ones by scipy's
cKDTree, so nothing is quadratic in Python or in memory.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

# Above this many point pairs, use a KD-tree instead of a dense distance matrix.
_DENSE_PAIRS = 4096
_TINY = 1e-12


def _dense_sq(points: FloatArray, targets: FloatArray) -> FloatArray:
    """Squared distances (n, k) between every point and every target."""
    d = points[:, None, :] - targets[None, :, :]
    d *= d
    result: FloatArray = d[:, :, 0] + d[:, :, 1]
    return result


@lru_cache(maxsize=64)
def _upper_pairs(n: int) -> tuple[IntArray, IntArray]:
    """Every index pair (i < j) of n points, row by row (read-only, shared between calls)."""
    i, j = np.triu_indices(n, 1)
    i, j = i.astype(np.int64), j.astype(np.int64)
    i.flags.writeable = j.flags.writeable = False
    return i, j


def choose(rng: np.random.Generator, weights: FloatArray, count: int) -> IntArray:
    """`count` indices drawn with probability proportional to `weights` (uniform if all are 0).

    Inverse-CDF sampling: Generator.choice costs tens of microseconds more per call.
    """
    cdf = weights.cumsum()
    total = float(cdf[-1]) if cdf.size else 0.0
    if total <= 0.0:
        return rng.integers(0, weights.size, size=count).astype(np.int64, copy=False)
    idx = cdf.searchsorted(rng.random(count) * total, side="right")
    return np.minimum(idx, weights.size - 1).astype(np.int64, copy=False)


def nearest(points: FloatArray, targets: FloatArray) -> tuple[FloatArray, IntArray]:
    """Distance to and index of the nearest target of every point; (inf, -1) without targets."""
    n, k = points.shape[0], targets.shape[0]
    if k == 0:
        return np.full(n, np.inf), np.full(n, -1, dtype=np.int64)
    if n * k <= _DENSE_PAIRS:
        dist_sq = _dense_sq(points, targets)
        idx = dist_sq.argmin(axis=1).astype(np.int64, copy=False)
        return np.sqrt(np.minimum.reduce(dist_sq, axis=1)), idx
    dist, idx = cKDTree(targets).query(points, k=1)
    return np.asarray(dist, dtype=np.float64), np.asarray(idx, dtype=np.int64)


def weight_within(
    points: FloatArray, targets: FloatArray, weights: FloatArray, radius: float
) -> FloatArray:
    """For every point, the sum of the weights of the targets within `radius` (inclusive)."""
    n, k = points.shape[0], targets.shape[0]
    if n == 0 or k == 0:
        return np.zeros(n)
    if n * k <= _DENSE_PAIRS:
        result: FloatArray = (_dense_sq(points, targets) <= radius * radius) @ weights
        return result
    pairs = cKDTree(points).sparse_distance_matrix(cKDTree(targets), radius, output_type="ndarray")
    total = np.zeros(n)
    np.add.at(total, pairs["i"], weights[pairs["j"]])
    return total


def pairs_within(points: FloatArray, radius: float) -> IntArray:
    """Index pairs (i < j) of points closer than `radius` (strictly): shape (p, 2).

    The planners' query: horizontal, compared on squares, in the tree's order (their
    seeded plans depend on it); `close_pairs` is the watchdog's exact one.
    """
    n = points.shape[0]
    if n < 2 or radius <= 0.0:
        return np.zeros((0, 2), dtype=np.int64)
    if n * n <= _DENSE_PAIRS:
        i, j = _upper_pairs(n)
        d = points.take(i, axis=0) - points.take(j, axis=0)
        d *= d
        close = d[:, 0] + d[:, 1] < radius * radius
        if not np.count_nonzero(close):  # the usual case, answered cheaply
            return np.zeros((0, 2), dtype=np.int64)
        return np.stack([i[close], j[close]], axis=1)
    pairs = cKDTree(points).query_pairs(radius, output_type="ndarray")
    pairs = pairs.astype(np.int64).reshape(-1, 2)
    # query_pairs is inclusive of `radius`; keep the strict comparison of the dense path.
    d = points[pairs[:, 0]] - points[pairs[:, 1]]
    keep = np.einsum("pj,pj->p", d, d) < radius * radius
    result: IntArray = pairs[keep]
    return result


def close_pairs(points: FloatArray, radius: float) -> tuple[IntArray, FloatArray]:
    """Index pairs (i < j) of points closer than `radius` (strictly), and their distances.

    Any dimension. Row by row (by i, then j), as a dense distance matrix would
    list them; each distance is exactly the matrix's (the same subtraction, squares
    and square root), so the indexed answer is the dense one.
    """
    n = points.shape[0]
    if n < 2 or radius <= 0.0:
        return np.zeros((0, 2), dtype=np.int64), np.zeros(0)
    # Candidates a hair wider than `radius`: the tree's and our rounding may differ.
    wide = radius * (1.0 + 1e-9)
    if n * n <= _DENSE_PAIRS:
        i, j = _upper_pairs(n)
        sq = _pair_sq(points, i, j)
        close = sq < wide * wide
        if not np.count_nonzero(close):  # the usual case, answered cheaply
            return np.zeros((0, 2), dtype=np.int64), np.zeros(0)
        pairs = np.stack([i[close], j[close]], axis=1)
    else:
        pairs = cKDTree(points).query_pairs(wide, output_type="ndarray")
        pairs = pairs.astype(np.int64).reshape(-1, 2)
        pairs = pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))]
    dist = np.sqrt(_pair_sq(points, pairs[:, 0], pairs[:, 1]))
    keep = dist < radius
    return pairs[keep], dist[keep]


def closest_pair(points: FloatArray) -> tuple[int, int, float]:
    """The two nearest points (i < j; the first row by row of equally near pairs) and
    their distance, exactly as a dense distance matrix gives them; (-1, -1, inf) alone."""
    n = points.shape[0]
    if n < 2:
        return -1, -1, np.inf
    if n * n <= _DENSE_PAIRS:
        i, j = _upper_pairs(n)
        dist = np.sqrt(_pair_sq(points, i, j))
        k = int(np.argmin(dist))
        return int(i[k]), int(j[k]), float(dist[k])
    tree = cKDTree(points)
    nearest_m, _ = tree.query(points, k=2)
    # Every pair about as near as the tree's nearest, measured our way, and the first.
    reach = float(nearest_m[:, 1].min())
    pairs = tree.query_pairs(reach * (1.0 + 1e-9) + _TINY, output_type="ndarray")
    pairs = pairs.astype(np.int64).reshape(-1, 2)
    dist = np.sqrt(_pair_sq(points, pairs[:, 0], pairs[:, 1]))
    best = pairs[dist == dist.min()]
    a, b = best[np.lexsort((best[:, 1], best[:, 0]))[0]]
    return int(a), int(b), float(dist.min())


def _pair_sq(points: FloatArray, i: IntArray, j: IntArray) -> FloatArray:
    """Squared distances of the pairs (i[k], j[k]), coordinate by coordinate in order."""
    d = points.take(i, axis=0) - points.take(j, axis=0)
    d *= d
    sq: FloatArray = d[:, 0].copy()
    for axis in range(1, d.shape[1]):
        sq += d[:, axis]
    return sq


def unit(vectors: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Unit vectors and norms of the rows; a zero row stays zero."""
    norm = np.hypot(vectors[:, 0], vectors[:, 1])
    return vectors / np.maximum(norm, _TINY)[:, None], norm


def limit_step(targets: FloatArray, positions: FloatArray, max_step: float) -> FloatArray:
    """Each target pulled into the disc of radius `max_step` about its position (same direction)."""
    d = targets - positions
    scale = max_step / np.maximum(np.hypot(d[:, 0], d[:, 1]), _TINY)
    np.minimum(scale, 1.0, out=scale)
    d *= scale[:, None]
    d += positions
    return d


def clip_grid(points: FloatArray, grid_shape: tuple[int, int]) -> FloatArray:
    """Points projected onto the grid [0, size_x - 1] x [0, size_y - 1]."""
    # np.minimum/np.maximum: np.clip's dispatch costs more than the work at swarm sizes.
    result: FloatArray = np.minimum(np.maximum(points, 0.0), _grid_max(grid_shape))
    return result


@lru_cache(maxsize=64)
def _grid_max(grid_shape: tuple[int, int]) -> FloatArray:
    hi: FloatArray = np.array([grid_shape[0] - 1, grid_shape[1] - 1], dtype=np.float64)
    hi.flags.writeable = False  # shared between calls
    return hi


def nearest_other(points: FloatArray) -> tuple[FloatArray, IntArray]:
    """Distance to and index of every point's nearest other point; (inf, -1) when alone."""
    n = points.shape[0]
    if n < 2:
        return np.full(n, np.inf), np.full(n, -1, dtype=np.int64)
    if n * n <= _DENSE_PAIRS:
        dist_sq = _dense_sq(points, points)
        dist_sq.ravel()[:: n + 1] = np.inf  # the diagonal; np.fill_diagonal costs more here
        idx = dist_sq.argmin(axis=1).astype(np.int64, copy=False)
        return np.sqrt(np.minimum.reduce(dist_sq, axis=1)), idx
    dist, idx = cKDTree(points).query(points, k=2)
    return np.asarray(dist[:, 1], dtype=np.float64), np.asarray(idx[:, 1], dtype=np.int64)
