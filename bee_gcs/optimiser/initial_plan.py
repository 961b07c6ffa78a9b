"""The colony's first plan: route first, split second.

A nearest-neighbour tour over the open hotspots from the vehicles' centroid,
improved by 2-opt while it is small, is cut into at most one run per vehicle
minimising the longest (approach + run) path; each run then goes to the
vehicle that reaches it soonest overall (an assignment problem), flown from
its nearer end.
"""

from __future__ import annotations

import itertools

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import linear_sum_assignment

from bee_gcs.optimiser.routes import Plan, RouteCosts

FloatArray = NDArray[np.float64]

# 2-opt of the initial giant tour is O(k^2) per pass in Python: above this the
# colony's own 2-opt moves do the work.
_TOUR_2OPT_MAX = 150
# The balanced split of the first tour bisects its longest run down to this (cells).
_SPLIT_TOL_CELLS = 1e-3


def build_plan(
    costs: RouteCosts, positions: FloatArray, open_ids: list[int], vehicles: list[int], n: int
) -> Plan:
    """A plan for `n` vehicles over `open_ids`, routes for the active `vehicles` only."""
    d = costs.dist
    centre = positions[vehicles].mean(axis=0)
    xy = costs.table.xy
    from_centre = np.maximum(np.linalg.norm(xy - centre, axis=1) - costs.cover_radius, 0.0).tolist()
    left = set(open_ids)
    here = min(left, key=lambda h: (from_centre[h], h))
    tour = [here]
    left.remove(here)
    while left:
        here = min(left, key=lambda h: (d[tour[-1]][h], h))
        tour.append(here)
        left.remove(here)
    if len(tour) <= _TOUR_2OPT_MAX:
        tour = two_opt_tour(tour, d, from_centre)
    runs = _split(tour, d, from_centre, len(vehicles))
    src = Plan([[] for _ in range(n)], [0.0] * n)
    # Each run goes to the vehicle (and is flown from the end) that reaches it soonest overall.
    dv = costs.dv
    cost = np.zeros((len(vehicles), len(runs)))
    for j, run in enumerate(runs):
        inner = sum(d[a][b] for a, b in itertools.pairwise(run))
        for row, i in enumerate(vehicles):
            cost[row, j] = min(dv[i][run[0]], dv[i][run[-1]]) + inner
    rows, cols = linear_sum_assignment(cost)
    for row, j in zip(rows.tolist(), cols.tolist(), strict=True):
        i, run = vehicles[row], runs[j]
        if dv[i][run[-1]] < dv[i][run[0]]:
            run = run[::-1]
        src.routes[i] = list(run)
    src.costs = [costs.route_cost(i, r) for i, r in enumerate(src.routes)]
    return src


def two_opt_tour(tour: list[int], d: list[list[float]], from_start: list[float]) -> list[int]:
    """First-improvement 2-opt of an open tour that starts from a fixed point."""
    improved = True
    passes = 0
    while improved and passes < 20:
        improved, passes = False, passes + 1
        for i in range(len(tour) - 1):
            prev = from_start[tour[i]] if i == 0 else d[tour[i - 1]][tour[i]]
            for j in range(i + 1, len(tour)):
                a, b = tour[i], tour[j]
                new_prev = from_start[b] if i == 0 else d[tour[i - 1]][b]
                old_next = d[b][tour[j + 1]] if j + 1 < len(tour) else 0.0
                new_next = d[a][tour[j + 1]] if j + 1 < len(tour) else 0.0
                if new_prev + new_next < prev + old_next - 1e-9:
                    tour[i : j + 1] = tour[i : j + 1][::-1]
                    prev = new_prev
                    improved = True
    return tour


def _split(
    tour: list[int], d: list[list[float]], from_start: list[float], m: int
) -> list[list[int]]:
    """Cut `tour` into at most `m` runs minimising the longest (start + run) path, by bisection."""
    pref = [0.0]
    for a, b in itertools.pairwise(tour):
        pref.append(pref[-1] + d[a][b])

    def cut(limit: float) -> list[list[int]] | None:
        runs: list[list[int]] = []
        i = 0
        while i < len(tour):
            j = i
            while j + 1 < len(tour) and (
                min(from_start[tour[i]], from_start[tour[j + 1]]) + pref[j + 1] - pref[i] <= limit
            ):
                j += 1
            runs.append(tour[i : j + 1])
            if len(runs) > m:
                return None
            i = j + 1
        return runs

    lo, hi = 0.0, max(from_start[tour[0]], from_start[tour[-1]]) + pref[-1]
    best = cut(hi) or [tour]
    for _ in range(40):
        if hi - lo <= _SPLIT_TOL_CELLS:
            break
        mid = (lo + hi) / 2.0
        runs = cut(mid)
        if runs is None:
            lo = mid
        else:
            best, hi = runs, mid
    return best
