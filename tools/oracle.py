"""A near-optimal routing oracle for the benchmarks (bench-only: needs OR-tools).

Min-max open-path multi-vehicle routing from the common start: every vehicle
leaves the start, visits its hotspots and stops anywhere (a free dummy end).
Arc lengths are in cells and account for the cover radius the way the planner
does: max(0, |h - start| - r) for the first leg, max(0, |a - b| - r/2) between
hotspots (a path saves some of each radius at its turns). The makespan is
minimised through OR-tools' global span cost, with the summed length as a
tie-break, by guided local search.

The oracle's figure is then *flown*: the routes are followed step by step by
the same disk-aware flight as `abc-levy-assign` (`fly_plan`), with coverage
checked by `bee_gcs.coverage` exactly as any planner's, so it is an
achievable number of steps (an upper bound on the optimum, in the same units).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from ortools.constraint_solver import pywrapcp, routing_enums_pb2

from bee_gcs.coverage import CoverageState
from bee_gcs.mission import Mission
from bee_gcs.optimiser.approach import fly_plan
from bee_gcs.optimiser.avoidance import finalise
from bee_gcs.optimiser.routes import LEG_DISCOUNT

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

_SCALE = 1000  # OR-tools wants integer arc costs: millicells
_SPAN_WEIGHT = 100  # makespan weight against the summed length


@dataclass(frozen=True)
class OracleSolution:
    routes: tuple[tuple[int, ...], ...]  # hotspot indices per vehicle, in visiting order
    makespan_cells: float  # longest route under the arc model above


def solve(
    start: tuple[float, float],
    hotspots_xy: FloatArray,
    *,
    n_vehicles: int,
    cover_radius: float,
    time_limit_s: float = 2.0,
) -> OracleSolution:
    """Min-max open-path routes of `n_vehicles` from `start` through every hotspot."""
    k = hotspots_xy.shape[0]
    pts = np.vstack([np.asarray(start, dtype=np.float64)[None, :], hotspots_xy])
    gap = np.linalg.norm(pts[:, None] - pts[None, :], axis=2)
    dist = np.maximum(gap - LEG_DISCOUNT * cover_radius, 0.0)
    dist[0] = np.maximum(gap[0] - cover_radius, 0.0)  # from the start: straight into the disk
    cost = np.rint(dist * _SCALE).astype(np.int64)
    end = k + 1  # the free dummy end: 0 from anywhere
    manager = pywrapcp.RoutingIndexManager(k + 2, n_vehicles, [0] * n_vehicles, [end] * n_vehicles)
    routing = pywrapcp.RoutingModel(manager)

    def arc(i: int, j: int) -> int:
        a, b = manager.IndexToNode(i), manager.IndexToNode(j)
        if end in (b, a):
            return 0
        return int(cost[a, b])

    transit = routing.RegisterTransitCallback(arc)
    routing.SetArcCostEvaluatorOfAllVehicles(transit)
    routing.AddDimension(transit, 0, int(cost.max()) * (k + 1) + 1, True, "length")
    routing.GetDimensionOrDie("length").SetGlobalSpanCostCoefficient(_SPAN_WEIGHT)
    search = pywrapcp.DefaultRoutingSearchParameters()
    search.first_solution_strategy = (
        routing_enums_pb2.FirstSolutionStrategy.PARALLEL_CHEAPEST_INSERTION
    )
    search.local_search_metaheuristic = (
        routing_enums_pb2.LocalSearchMetaheuristic.GUIDED_LOCAL_SEARCH
    )
    search.time_limit.FromMilliseconds(int(time_limit_s * 1000))
    found = routing.SolveWithParameters(search)
    if found is None:
        raise RuntimeError("OR-tools found no routing")
    routes = []
    longest = 0.0
    for v in range(n_vehicles):
        node = routing.Start(v)
        route: list[int] = []
        length = 0.0
        prev = 0
        while not routing.IsEnd(node):
            here = manager.IndexToNode(node)
            if here not in (0, end):
                route.append(here - 1)
                length += float(dist[prev, here])
                prev = here
            node = found.Value(routing.NextVar(node))
        longest = max(longest, length)
        routes.append(tuple(route))
    return OracleSolution(routes=tuple(routes), makespan_cells=longest)


class RoutePlanner:
    """Flies fixed routes (the oracle's) with `fly_plan`; a planner for the bench's loop."""

    name = "oracle"

    def __init__(self, mission: Mission, routes: tuple[tuple[int, ...], ...]) -> None:
        self._mission = mission
        self._routes = [list(r) for r in routes]

    def step(self, positions: FloatArray, coverage: CoverageState, active: BoolArray) -> FloatArray:
        n = positions.shape[0]
        firsts = np.full((n, 2), np.nan)
        seconds = np.full((n, 2), np.nan)
        for i, route in enumerate(self._routes):
            while route and coverage.covered[route[0]]:
                route.pop(0)
            if route:
                firsts[i] = coverage.hotspots_xy[route[0]]
            if len(route) > 1:
                seconds[i] = coverage.hotspots_xy[route[1]]
        m = self._mission
        setpoints = fly_plan(
            positions, firsts, seconds, max_step=m.max_step, aim_radius=0.85 * m.cover_radius
        )
        return finalise(
            setpoints,
            positions,
            active,
            max_step=m.max_step,
            grid_shape=(m.grid.size_x, m.grid.size_y),
            min_separation=m.safety.min_separation_m / m.grid.cell_m,
        )


def model_steps(solution: OracleSolution, max_step: float) -> int:
    """Steps the arc model alone predicts for the routes (before flying them)."""
    return math.ceil(solution.makespan_cells / max_step - 1e-9)
