"""Generated missions: seeded hotspot layouts of five families on the paper's grid. Pure numpy.

A layout seed gives the same mission on every machine. The default planner was
developed against other generators and seeds 0-9 of three families only
(uniform, clusters, adversarial); the optimiser benchmark uses seeds 1000 and up.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from bee_gcs.mission import Grid, Hotspot, Mission, Vehicles

FloatArray = NDArray[np.float64]
SIZE = 100  # cells a side
START = (50.0, 0.0)


def _uniform(rng: np.random.Generator, k: int) -> FloatArray:
    return rng.uniform(0, SIZE - 1, (k, 2))


def _clusters(rng: np.random.Generator, k: int) -> FloatArray:
    n_clusters = int(rng.integers(2, 6))
    centres = rng.uniform(12, SIZE - 13, (n_clusters, 2))
    sigma = rng.uniform(3, 8, n_clusters)
    which = rng.integers(0, n_clusters, k)
    xy: FloatArray = centres[which] + rng.normal(0, 1, (k, 2)) * sigma[which, None]
    return xy


def _adversarial(rng: np.random.Generator, k: int) -> FloatArray:
    """The paper's case: half near the start edge, half in one cluster on the far side."""
    near = np.column_stack([rng.uniform(3, SIZE - 4, k // 2), rng.uniform(2, 22, k // 2)])
    centre = np.array([rng.uniform(15, SIZE - 16), rng.uniform(80, 92)])
    far = centre + rng.normal(0, rng.uniform(3, 6), (k - k // 2, 2))
    return np.vstack([near, far])


def _far(rng: np.random.Generator, k: int) -> FloatArray:
    """Everything in the far 40 % of the grid."""
    return np.column_stack([rng.uniform(0, SIZE - 1, k), rng.uniform(0.6 * SIZE, SIZE - 1, k)])


def _line(rng: np.random.Generator, k: int) -> FloatArray:
    """Along a random straight line across the grid, with a little scatter."""
    a, b = rng.uniform(5, SIZE - 6, 2), rng.uniform(5, SIZE - 6, 2)
    while np.linalg.norm(b - a) < 50:
        b = rng.uniform(5, SIZE - 6, 2)
    t = rng.uniform(0, 1, (k, 1))
    xy: FloatArray = a + t * (b - a) + rng.normal(0, 1.0, (k, 2))
    return xy


FAMILIES: dict[str, Callable[[np.random.Generator, int], FloatArray]] = {
    "uniform": _uniform,
    "clusters": _clusters,
    "adversarial": _adversarial,
    "far": _far,
    "line": _line,
}


def family_mission(family: str, layout: int) -> Mission:
    """Layout `layout` of `family`: 3, 5 or 8 vehicles and 10, 20 or 40 hotspots, from (50, 0).

    Raises KeyError for an unknown family (the study loader checks names first).
    """
    rng = np.random.default_rng([layout, list(FAMILIES).index(family)])
    n_vehicles = int(rng.choice([3, 5, 5, 8]))
    k = int(rng.choice([10, 20, 20, 40]))
    xy = np.clip(FAMILIES[family](rng, k), 0, SIZE - 1)
    xy = np.unique(np.round(xy, 2), axis=0)
    return Mission(
        name=f"{family}-{layout}",
        path=f"<family {family}>",
        grid=Grid(SIZE, SIZE),
        start=START,
        hotspots=tuple(Hotspot(float(x), float(y)) for x, y in xy),
        vehicles=Vehicles(n_vehicles),
    )
