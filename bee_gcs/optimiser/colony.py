"""The `abc-levy-assign` colony: food sources are whole plans, moves are Levy-sized.

*Employed* bees try one neighbourhood move on their own source (or-opt
relocation, 2-opt, segment exchange between vehicles, ruin-and-recreate), a
run of 1 + |Levy step| hotspots long; *onlookers* pick sources with
probability proportional to fitness 1 / (1 + value) and do the same; a source
not improved for `abandon_limit` trials is abandoned and a *scout* replaces it
by a Levy-sized ruin-and-recreate of the best plan. Acceptance is greedy.

The Levy steps' scale is the paper's LevyWeight adapted to the open hotspots
(`adapt`, `adaptive_factor`): see `bee_gcs.optimiser.abc_levy_assign`.
"""

from __future__ import annotations

import math
import random

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from bee_gcs.optimiser.levy import levy_steps
from bee_gcs.optimiser.routes import Plan, PlanCosts

FloatArray = NDArray[np.float64]

# The paper's best LevyWeight; the mission's levy_weight is read relative to it.
_PAPER_LEVY_WEIGHT = 3.0
_ADAPT_MIN, _ADAPT_MAX = 0.5, 3.0


def adaptive_factor(hotspots_xy: FloatArray) -> float:
    """How clustered the hotspots are: ~1 uniformly scattered, larger for clusters and lines."""
    k = hotspots_xy.shape[0]
    if k < 3:
        return 1.0
    spread = float(np.sqrt(np.mean(np.sum((hotspots_xy - hotspots_xy.mean(0)) ** 2, axis=1))))
    dist, _ = cKDTree(hotspots_xy).query(hotspots_xy, k=2)
    nn = float(np.mean(dist[:, 1]))
    if nn <= 1e-9:
        return _ADAPT_MAX
    return float(np.clip(spread / nn / (0.816 * math.sqrt(k)), _ADAPT_MIN, _ADAPT_MAX))


class Colony:
    """The population of plans and the ABC cycle over it, on the lengths of `costs`."""

    def __init__(
        self,
        rng: np.random.Generator,
        costs: PlanCosts,
        *,
        levy_weight: float,
        levy_beta: float,
        abandon_limit: float,
    ) -> None:
        self._rng = rng
        self._py = random.Random(int(rng.integers(2**62)))
        self._costs = costs
        self._levy_weight = float(levy_weight)
        self._beta = levy_beta
        self._abandon_limit = abandon_limit
        self._lambda = self._levy_weight / _PAPER_LEVY_WEIGHT
        self._levy: list[float] = []
        self.pop: list[Plan] = []  # the food sources

    def adapt(self, open_xy: FloatArray | None) -> None:
        """Scale LevyWeight by the layout of the open hotspots at `open_xy` (None: as given)."""
        self._lambda = self._levy_weight / _PAPER_LEVY_WEIGHT
        if open_xy is not None:
            self._lambda *= adaptive_factor(open_xy)

    def seed(self, plan: Plan, vehicles: list[int], size: float) -> None:
        """A population of `size` plans: `plan` and Levy-sized ruins of it."""
        self.pop = [plan.copy()]
        while len(self.pop) < size:
            self.pop.append(self._ruin(plan, vehicles))

    def cycle(self, vehicles: list[int]) -> None:
        """One ABC cycle: employed bees, onlookers, scouts."""
        pop = self.pop
        for src in pop:
            self._forage(src, vehicles)
        fitness = [1.0 / (1.0 + s.value) for s in pop]
        for src in self._py.choices(pop, weights=fitness, k=len(pop)):
            self._forage(src, vehicles)
        best = min(pop, key=lambda s: s.value)
        for i, src in enumerate(pop):
            if src.trial > self._abandon_limit and src is not best:
                pop[i] = self._ruin(best, vehicles)

    def _forage(self, src: Plan, vehicles: list[int]) -> None:
        """Try one Levy-sized neighbourhood move on `src`; keep it if the plan gets shorter."""
        cand = self._neighbour(src, vehicles)
        if cand is not None and cand.value < src.value - 1e-9:
            src.routes, src.costs, src.trial = cand.routes, cand.costs, 0
        else:
            src.trial += 1

    def _levy_size(self, cap: int) -> int:
        """1 + |Levy step| hotspots, at most `cap`."""
        if not self._levy:
            steps = levy_steps(self._rng, 256, weight=self._lambda, beta=self._beta, dims=1)
            self._levy = np.minimum(np.abs(steps[:, 0]), 1e6).tolist()
        return max(1, min(cap, 1 + int(self._levy.pop())))

    # -- the neighbourhood moves -------------------------------------------------------------

    def _neighbour(self, src: Plan, vehicles: list[int]) -> Plan | None:
        move = self._py.random()
        busy = [i for i in vehicles if src.routes[i]]
        if not busy:
            return None
        if move < 0.4:
            return self._relocate(src, vehicles, busy)
        if move < 0.6:
            return self._two_opt(src, busy)
        if move < 0.8 and len(vehicles) > 1:
            return self._exchange(src, vehicles, busy)
        return self._ruin(src, vehicles)

    def _pick_route(self, src: Plan, busy: list[int]) -> int:
        """The longest route half the time (that is where the makespan is), else any busy one."""
        if self._py.random() < 0.5:
            return max(busy, key=lambda i: src.costs[i])
        return self._py.choice(busy)

    def _relocate(self, src: Plan, vehicles: list[int], busy: list[int]) -> Plan:
        """Or-opt: move a Levy-sized run of one route to its cheapest place in any route."""
        a = self._pick_route(src, busy)
        route = src.routes[a]
        size = self._levy_size(len(route))
        start = self._py.randrange(len(route) - size + 1)
        seg = route[start : start + size]
        cand = src.copy()
        cand.routes[a] = route[:start] + route[start + size :]
        cand.costs[a] = self._costs.route_cost(a, cand.routes[a])
        self._costs.insert(cand, seg, vehicles)
        return cand

    def _two_opt(self, src: Plan, busy: list[int]) -> Plan | None:
        a = self._pick_route(src, busy)
        route = src.routes[a]
        if len(route) < 2:
            return None
        size = self._levy_size(len(route) - 1)
        i = self._py.randrange(len(route) - size)
        new = route[:i] + route[i : i + size + 1][::-1] + route[i + size + 1 :]
        cand = src.copy()
        cand.routes[a] = new
        cand.costs[a] = self._costs.route_cost(a, new)
        return cand

    def _exchange(self, src: Plan, vehicles: list[int], busy: list[int]) -> Plan:
        """Swap a Levy-sized run of one route with one of another (either may be empty)."""
        a = self._pick_route(src, busy)
        b = self._py.choice([v for v in vehicles if v != a])
        ra, rb = src.routes[a], src.routes[b]
        sa = self._levy_size(len(ra))
        sb = self._levy_size(len(rb)) if rb else 0
        ia = self._py.randrange(len(ra) - sa + 1)
        ib = self._py.randrange(len(rb) - sb + 1) if rb else 0
        cand = src.copy()
        cand.routes[a] = ra[:ia] + rb[ib : ib + sb] + ra[ia + sa :]
        cand.routes[b] = rb[:ib] + ra[ia : ia + sa] + rb[ib + sb :]
        cand.costs[a] = self._costs.route_cost(a, cand.routes[a])
        cand.costs[b] = self._costs.route_cost(b, cand.routes[b])
        return cand

    def _ruin(self, src: Plan, vehicles: list[int]) -> Plan:
        """Remove a Levy-sized neighbourhood of hotspots; re-insert each where it costs least."""
        planned = [h for i in vehicles for h in src.routes[i]]
        cand = src.copy()
        cand.trial = 0
        if not planned:
            return cand
        size = self._levy_size(len(planned))
        seed = self._py.choice(planned)
        in_plan = set(planned)
        removed: list[int] = []
        for h in self._costs.near[seed]:
            if h in in_plan:
                removed.append(h)
                if len(removed) == size:
                    break
        gone = set(removed)
        for i in vehicles:
            if gone.intersection(cand.routes[i]):
                cand.routes[i] = [h for h in cand.routes[i] if h not in gone]
                cand.costs[i] = self._costs.route_cost(i, cand.routes[i])
        self._py.shuffle(removed)
        for h in removed:
            self._costs.insert(cand, [h], vehicles)
        return cand
