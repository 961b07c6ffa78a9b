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
import sys
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from ortools.constraint_solver import pywrapcp, routing_enums_pb2

from bee_gcs.coverage import CoverageState
from bee_gcs.mission import Mission
from bee_gcs.optimiser.approach import fly_plan
from bee_gcs.optimiser.avoidance import finalise
from bee_gcs.optimiser.routes import LEG_DISCOUNT
from bee_gcs.optimiser.sorties import SortieModel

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


# -- issue 20: the capacitated, energy-constrained multi-trip oracle ----------------------------


@dataclass(frozen=True)
class SortieSolution:
    routes: tuple[tuple[int, ...], ...]  # hotspot indices per vehicle, every sortie in turn
    makespan_s: float  # the model's time the last sensor is released


def solve_sorties(
    home: tuple[float, float],
    hotspots_xy: FloatArray,
    *,
    n_vehicles: int,
    model: SortieModel,
    time_limit_s: float = 5.0,
    hint: tuple[tuple[tuple[int, ...], ...], ...] | None = None,
) -> SortieSolution:
    """Multi-trip capacitated routing of `n_vehicles` from `home`, minimising the time the
    last sensor is released, on `model`'s times (the planner's: drop holds, legs in whole
    steps, swaps).

    Every sortie ends at a *reload* node at home (optional, as many as the job could
    use): its service is the swap, and there the load and the battery time reset (a
    negative transit with slack, the OR-tools idiom for multiple trips). The load
    dimension counts sensors up to the capacity, the battery dimension the time since
    take-off up to the usable time including the way home, the time dimension the
    release times; its global span is the objective. A vehicle ends its job at a free
    dummy end (its battery still has to get it home). With `hint` (per vehicle, its sorties'
    hotspots), the search also starts from it, for half the time; the solution that
    releases the last sensor sooner is returned.
    """
    k = hotspots_xy.shape[0]
    cap = min(model.capacity, k)
    # Sorties short of the capacity (the battery) need more reloads than k / cap.
    n_reload = 2 * math.ceil(k / cap) + n_vehicles
    pts = np.vstack([np.asarray(home, dtype=np.float64)[None, :], hotspots_xy])
    pts = np.vstack([pts, np.repeat(pts[:1], n_reload, axis=0)])
    depot, end = 0, pts.shape[0]
    reload = set(range(k + 1, k + 1 + n_reload))
    gap = np.linalg.norm(pts[:, None] - pts[None, :], axis=2)
    leg = gap / model.speed + model.margin_s
    leg[gap == 0.0] = 0.0
    scale = 100  # centiseconds
    manager = pywrapcp.RoutingIndexManager(
        end + 1, n_vehicles, [depot] * n_vehicles, [end] * n_vehicles
    )
    routing = pywrapcp.RoutingModel(manager)
    hold = round(model.hold_s * scale)
    usable = int(model.usable_s * scale)

    def nodes(i: int, j: int) -> tuple[int, int]:
        return manager.IndexToNode(i), manager.IndexToNode(j)

    def clock(i: int, j: int) -> int:
        a, b = nodes(i, j)
        service = hold if 1 <= a <= k else (round(model.swap_s * scale) if a in reload else 0)
        return service + (0 if end in (a, b) else round(leg[a, b] * scale))

    def battery(i: int, j: int) -> int:
        a, b = nodes(i, j)
        if a == end:
            return 0
        to = depot if b == end else b
        fly = round(leg[a, to] * scale) + (hold if 1 <= a <= k else 0)
        return fly - usable if a in reload else fly

    def load(i: int) -> int:
        a = manager.IndexToNode(i)
        return 1 if 1 <= a <= k else (-cap if a in reload else 0)

    time_cb = routing.RegisterTransitCallback(clock)
    routing.SetArcCostEvaluatorOfAllVehicles(time_cb)
    routing.AddDimension(time_cb, 0, 10**9, True, "time")
    routing.GetDimensionOrDie("time").SetGlobalSpanCostCoefficient(100)
    battery_cb = routing.RegisterTransitCallback(battery)
    routing.AddDimension(battery_cb, usable, usable, True, "battery")
    load_cb = routing.RegisterUnaryTransitCallback(load)
    routing.AddDimension(load_cb, cap, cap, True, "load")
    for name in ("battery", "load"):
        dim = routing.GetDimensionOrDie(name)
        for node in range(1, end):
            if node not in reload:
                dim.SlackVar(manager.NodeToIndex(node)).SetValue(0)
    for r in sorted(reload):
        routing.AddDisjunction([manager.NodeToIndex(r)], 0)
    search = pywrapcp.DefaultRoutingSearchParameters()
    search.first_solution_strategy = (
        routing_enums_pb2.FirstSolutionStrategy.PARALLEL_CHEAPEST_INSERTION
    )
    search.local_search_metaheuristic = (
        routing_enums_pb2.LocalSearchMetaheuristic.GUIDED_LOCAL_SEARCH
    )
    search.time_limit.FromMilliseconds(int(time_limit_s * 1000 / (1 if hint is None else 2)))
    time_dim = routing.GetDimensionOrDie("time")

    def solution(found: Any) -> SortieSolution:
        routes = []
        last = 0.0
        for v in range(n_vehicles):
            node = routing.Start(v)
            route: list[int] = []
            while not routing.IsEnd(node):
                here = manager.IndexToNode(node)
                if 1 <= here <= k:
                    route.append(here - 1)
                    last = max(last, (found.Value(time_dim.CumulVar(node)) + hold) / scale)
                node = found.Value(routing.NextVar(node))
            routes.append(tuple(route))
        return SortieSolution(routes=tuple(routes), makespan_s=last)

    own = routing.SolveWithParameters(search)
    found = [] if own is None else [solution(own)]
    if hint is not None:
        try:
            start = routing.ReadAssignmentFromRoutes(_with_reloads(hint, leg, model, k), True)
        except StopIteration:  # the hint needs more sorties than the model has reloads
            start = None
        hinted = None if start is None else routing.SolveFromAssignmentWithParameters(start, search)
        if hinted is None:
            print("oracle: the hint gave no solution", file=sys.stderr)
        else:
            found.append(solution(hinted))
    if not found:
        raise RuntimeError("OR-tools found no multi-trip routing")
    # The release time of the last sensor decides, not OR-tools' objective (which adds the sum).
    return min(found, key=lambda sol: sol.makespan_s)


def _with_reloads(
    hint: tuple[tuple[tuple[int, ...], ...], ...], leg: FloatArray, model: SortieModel, k: int
) -> list[list[int]]:
    """Node sequences of `hint` (per vehicle, its sorties) with a reload node between its
    sorties and wherever else the next drop would not fit (sensors or battery, the way
    home included), so that it is feasible in this model whatever flew it."""
    reload = iter(range(k + 1, leg.shape[0]))
    out = []
    for sorties in hint:
        nodes: list[int] = []
        here, load, used = 0, 0, 0.0
        for j, sortie in enumerate(sorties):
            for i, h in enumerate(sortie):
                node = h + 1
                step = leg[here, node] + model.hold_s
                full = load == model.capacity or used + step + leg[node, 0] > model.usable_s
                if (i == 0 and j > 0) or full:
                    r = next(reload)
                    nodes.append(r)
                    here, load, used = r, 0, 0.0
                    step = leg[here, node] + model.hold_s
                nodes.append(node)
                here, load, used = node, load + 1, used + step
        out.append(nodes)
    return out
