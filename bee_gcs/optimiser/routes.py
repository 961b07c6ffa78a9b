"""Visiting orders: a plan (one order of hotspot ids per vehicle), what it costs, where to insert.

A route's cost is the path from the vehicle to its first hotspot's disk and on
from hotspot to hotspot, each leg shortened by the cover radii it need not fly
(`LEG_DISCOUNT`). A plan's value is its longest route plus a little of the
summed length (`_TOTAL_WEIGHT`): the makespan, ties broken toward less flying.
`RouteCosts` keeps the path-length tables the `abc-levy-assign` colony reads
and the edit every move ends in, cheapest insertion; `repair` fits any plan to new inputs.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from bee_gcs.optimiser.claims import HotspotTable

FloatArray = NDArray[np.float64]

# Weight of the summed path length next to the longest one: breaks ties between
# plans of equal makespan in favour of the one that wastes less flying.
_TOTAL_WEIGHT = 0.01
# A path between two hotspots saves some of each cover radius at the turns, none on a
# straight run: hotspot-to-hotspot legs are counted as max(0, d - LEG_DISCOUNT * r).
LEG_DISCOUNT = 0.5


@dataclass
class Plan:
    """A food source of the colony: a visiting order per vehicle, its path costs, failed trials."""

    routes: list[list[int]]
    costs: list[float]
    trial: int = 0

    @property
    def value(self) -> float:
        return max(self.costs) + _TOTAL_WEIGHT * sum(self.costs)

    def copy(self) -> Plan:
        return Plan([list(r) for r in self.routes], list(self.costs), self.trial)


class PlanCosts(Protocol):
    """What the colony reads of a plan's costs: path lengths (`RouteCosts`) or multi-trip
    times (`sortie_plan.SortieCosts`)."""

    @property
    def near(self) -> list[list[int]]: ...  # every hotspot's ids by distance

    def route_cost(self, vehicle: int, route: list[int]) -> float: ...

    def insert(self, src: Plan, seg: list[int], vehicles: list[int]) -> None: ...


def repair(costs: PlanCosts, src: Plan, open_set: frozenset[int], vehicles: list[int]) -> None:
    """Drop covered and removed hotspots; re-insert new ones and those of departed vehicles."""
    placed: set[int] = set()
    active = set(vehicles)
    for i, route in enumerate(src.routes):
        src.routes[i] = [h for h in route if h in open_set] if i in active else []
        placed.update(src.routes[i])
    src.costs = [costs.route_cost(i, r) for i, r in enumerate(src.routes)]
    for h in sorted(open_set - placed):
        costs.insert(src, [h], vehicles)


class RouteCosts:
    """Effective path lengths between the hotspots of `table` and from the vehicles to them."""

    def __init__(self, table: HotspotTable, cover_radius: float) -> None:
        self.table = table
        self.cover_radius = cover_radius
        self._version = -1
        self.dist: list[list[float]] = []  # effective hotspot-to-hotspot path lengths
        self.near: list[list[int]] = []  # every hotspot's ids by distance
        self.dv: list[list[float]] = []  # effective vehicle-to-hotspot lengths, this step

    def refresh(self, positions: FloatArray) -> None:
        """Lengths for the hotspots seen so far and for the vehicles at `positions`."""
        xy = self.table.xy
        if self._version != self.table.version:
            d = np.linalg.norm(xy[:, None, :] - xy[None, :, :], axis=2)
            self.dist = np.maximum(d - LEG_DISCOUNT * self.cover_radius, 0.0).tolist()
            self.near = np.argsort(d, axis=1, kind="stable").tolist()
            self._version = self.table.version
        gap = positions[:, None, :] - xy[None, :, :]
        eff = np.hypot(gap[..., 0], gap[..., 1]) - self.cover_radius
        self.dv = np.maximum(eff, 0.0).tolist()

    def route_cost(self, vehicle: int, route: list[int]) -> float:
        if not route:
            return 0.0
        d = self.dist
        total = self.dv[vehicle][route[0]]
        for a, b in itertools.pairwise(route):
            total += d[a][b]
        return total

    def insert(self, src: Plan, seg: list[int], vehicles: list[int]) -> None:
        """Insert the run `seg` (either way round) where the plan's value grows least."""
        d, dv, costs = self.dist, self.dv, src.costs
        inner = 0.0
        for a, b in itertools.pairwise(seg):
            inner += d[a][b]
        ends = [(seg[0], seg[-1]), (seg[-1], seg[0])] if len(seg) > 1 else [(seg[0], seg[0])]
        top = max(vehicles, key=costs.__getitem__)
        second = max((costs[i] for i in vehicles if i != top), default=0.0)
        total = sum(costs)
        best_value, best_at = math.inf, (vehicles[0], 0, False)
        for b in vehicles:
            route = src.routes[b]
            dvb = dv[b]
            rest_max = second if b == top else costs[top]
            for flip, (enter, leave) in enumerate(ends):
                # The plan's value only grows with the delta: the best place in a route is its
                # smallest delta.
                if not route:
                    delta, pos = dvb[enter], 0
                else:
                    # `d` is symmetric: d[x][enter] is row_in[x].
                    row_in, row_out = d[enter], d[leave]
                    deltas = [dvb[enter] + row_out[route[0]] - dvb[route[0]]]
                    deltas += [
                        row_in[x] + row_out[y] - d[x][y] for x, y in itertools.pairwise(route)
                    ]
                    deltas.append(row_in[route[-1]])
                    delta = min(deltas)
                    pos = deltas.index(delta)
                delta += inner
                value = max(rest_max, costs[b] + delta) + _TOTAL_WEIGHT * (total + delta)
                if value < best_value:
                    best_value, best_at = value, (b, pos, bool(flip))
        b, pos, flip = best_at
        piece = seg[::-1] if flip else seg
        src.routes[b] = src.routes[b][:pos] + piece + src.routes[b][pos:]
        src.costs[b] = self.route_cost(b, src.routes[b])
