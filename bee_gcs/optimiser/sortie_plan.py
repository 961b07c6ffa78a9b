"""The multi-trip plan: which vehicle places which sensors, in which sortie, and what it costs.

A plan is the colony's (`routes.Plan`): one sequence of hotspot ids per vehicle,
cut into sorties by `SortieModel.split`; a route's cost is the time its last
sensor is released (drop holds, the ways home and the swaps included), the
plan's value its longest route plus a little of the sum. `SortieCosts` gives
the `abc-levy-assign` colony (`colony.Colony`) these costs and their cheapest
insertion, so the same employed/onlooker/scout cycle improves multi-trip plans.

The first plan is route-first split-second: a nearest-neighbour giant tour,
2-opt'd, cut into sorties from home by sensors and battery (the split), the
sorties dealt longest first to the vehicle that would finish them soonest.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
from numpy.typing import NDArray

from bee_gcs.optimiser.claims import HotspotTable
from bee_gcs.optimiser.initial_plan import two_opt_tour
from bee_gcs.optimiser.routes import Plan
from bee_gcs.optimiser.sorties import SortieModel, Start, Supply

FloatArray = NDArray[np.float64]

# An insertion is judged exactly (the whole route re-split) at this many of the positions
# cheapest by added path length only: the split is the expensive part.
_EXACT_POSITIONS = 3
# A route that cannot be flown (a hotspot beyond reach) costs this much per hotspot.
_UNFLYABLE_S = 1e7


class SortieCosts:
    """The colony's costs of multi-trip routes, for the vehicles as `refresh` last saw them."""

    def __init__(self, table: HotspotTable, model: SortieModel) -> None:
        self.table = table
        self.model = model
        self._version = -1
        self.dist: list[list[float]] = []  # centre to centre, cells
        self.near: list[list[int]] = []  # every hotspot's ids by distance (the colony's ruin)
        self.starts: list[Start] = []

    def refresh(self, positions: FloatArray, supply: Supply) -> None:
        xy = self.table.xy
        if self._version != self.table.version:
            d = np.linalg.norm(xy[:, None, :] - xy[None, :, :], axis=2)
            self.dist = d.tolist()
            self.near = np.argsort(d, axis=1, kind="stable").tolist()
            self._version = self.table.version
        here = np.linalg.norm(positions[:, None, :] - xy[None, :, :], axis=2).tolist()
        home = np.linalg.norm(supply.home[:, None, :] - xy[None, :, :], axis=2).tolist()
        back = np.linalg.norm(positions - supply.home, axis=1).tolist()
        model = self.model
        self.starts = [
            Start(
                from_here=here[i],
                from_home=home[i],
                now_home_s=model.leg_s(back[i]),
                energy_s=model.usable_s - float(supply.airborne_s[i]),
                sensors=int(supply.sensors_left[i]),
                on_ground=bool(supply.on_ground[i]),
                # Not told how long it has been down: half a swap, on average.
                wait_s=0.5 * model.swap_s,
            )
            for i in range(positions.shape[0])
        ]

    def reachable(self, hotspot: int) -> bool:
        """Whether some vehicle could place `hotspot` in a sortie of its own from home."""
        m = self.model
        return any(
            2.0 * m.leg_s(start.from_home[hotspot]) + m.hold_s <= m.usable_s
            for start in self.starts
        )

    def route_cost(self, vehicle: int, route: list[int]) -> float:
        done = self.model.split(route, self.starts[vehicle], self.dist).done_s
        return done if math.isfinite(done) else _UNFLYABLE_S * len(route)

    def first_sortie(self, vehicle: int, route: list[int]) -> int:
        """How many of `route` the vehicle's current sortie places (0: it should go home)."""
        return self.model.split(route, self.starts[vehicle], self.dist).first

    def insert(self, src: Plan, seg: list[int], vehicles: list[int]) -> None:
        """Insert the run `seg` (either way round) where the plan's value grows least."""
        d, costs = self.dist, src.costs
        top = max(vehicles, key=costs.__getitem__)
        second = max((costs[i] for i in vehicles if i != top), default=0.0)
        total = sum(costs)
        pieces = [seg, seg[::-1]] if len(seg) > 1 else [seg]
        best_value, best_route, best_b = math.inf, seg, vehicles[0]
        for b in vehicles:
            route = src.routes[b]
            here = self.starts[b].from_here
            rest_max = second if b == top else costs[top]
            tries: list[tuple[float, list[int]]] = []
            for piece in pieces:
                enter, leave = piece[0], piece[-1]
                for pos in range(len(route) + 1):
                    before = here[enter] if pos == 0 else d[route[pos - 1]][enter]
                    after = d[leave][route[pos]] if pos < len(route) else 0.0
                    was = (
                        0.0
                        if pos == len(route)
                        else (here[route[0]] if pos == 0 else d[route[pos - 1]][route[pos]])
                    )
                    tries.append((before + after - was, route[:pos] + piece + route[pos:]))
            tries.sort(key=lambda t: t[0])
            for _, new in tries[:_EXACT_POSITIONS]:
                cost = self.route_cost(b, new)
                value = max(rest_max, cost) + 0.01 * (total - costs[b] + cost)
                if value < best_value:
                    best_value, best_route, best_b = value, new, b
        src.routes[best_b] = best_route
        src.costs[best_b] = self.route_cost(best_b, best_route)

    def build(self, open_ids: list[int], vehicles: list[int], n: int, home: FloatArray) -> Plan:
        """Route first, split second (module docstring)."""
        src = Plan([[] for _ in range(n)], [0.0] * n)
        if not open_ids or not vehicles:
            return src
        xy = self.table.xy
        centre = home[vehicles].mean(axis=0)
        from_centre = np.linalg.norm(xy - centre, axis=1).tolist()
        d = self.dist
        left = set(open_ids)
        tour = [min(left, key=lambda h: (from_centre[h], h))]
        left.remove(tour[0])
        while left:
            nxt = min(left, key=lambda h: (d[tour[-1]][h], h))
            tour.append(nxt)
            left.remove(nxt)
        tour = two_opt_tour(tour, d, from_centre)
        finish = {i: 0.0 for i in vehicles}
        for trip in sorted(self._trips(tour, vehicles[0]), key=lambda t: -t[1]):
            # Longest first, each to the vehicle that would finish it soonest.
            run, length = trip
            b = min(vehicles, key=lambda i: (finish[i], i))
            src.routes[b] += run
            finish[b] += length + self.model.swap_s
        src.costs = [self.route_cost(i, r) for i, r in enumerate(src.routes)]
        return src

    def _trips(self, tour: list[int], vehicle: int) -> list[tuple[list[int], float]]:
        """`tour` cut into sorties from `vehicle`'s home minimising their summed time."""
        model = self.model
        home = self.starts[vehicle].from_home
        legs = [model.leg_s(self.dist[a][b]) for a, b in itertools.pairwise(tour)]
        best = [math.inf] * (len(tour) + 1)
        cut = [0] * (len(tour) + 1)
        best[0] = 0.0
        for i in range(len(tour)):
            t = 0.0
            for j in range(i, min(i + model.capacity, len(tour))):
                t += (model.leg_s(home[tour[j]]) if j == i else legs[j - 1]) + model.hold_s
                trip = t + model.leg_s(home[tour[j]])
                if trip > model.usable_s and j > i:
                    break
                if best[i] + trip < best[j + 1]:
                    best[j + 1], cut[j + 1] = best[i] + trip, i
        trips: list[tuple[list[int], float]] = []
        j = len(tour)
        while j > 0:
            i = cut[j]
            trips.append((tour[i:j], best[j] - best[i]))
            j = i
        return trips[::-1]
