"""`abc-levy-assign`, the default planner: an artificial bee colony over visiting orders.

With the hotspots known, the problem is min-max multi-vehicle open-path routing:
cover every hotspot (pass within `cover_radius`) as early as possible, i.e.
minimise the longest vehicle path. Here a *food source* is a whole plan (one
visiting order per vehicle); *employed* bees mutate their own source with a
neighbourhood move whose size is a Levy step (or-opt relocation, 2-opt, segment
exchange between vehicles, ruin-and-recreate), *onlookers* pick sources with
probability proportional to fitness 1 / (1 + cost) and mutate them too, and a
source not improved for `abandon_limit` trials is abandoned: a *scout*
replaces it by a Levy-sized ruin-and-recreate of the best plan. Acceptance is
greedy, as in ABC.

The paper's future work, a LevyWeight adapted to the hotspot configuration:
the mission's `levy_weight` (the paper's best is 3) is scaled by how clustered
the open hotspots are, c = (RMS distance to their centroid / mean
nearest-neighbour distance) / (0.82 sqrt(k)), which is about 1 for uniformly
scattered hotspots and grows for clusters and lines, where moving whole runs
of hotspots between vehicles pays. lambda = levy_weight / 3 * clip(c, 0.5, 3).

The colony re-plans when the plan's inputs change, warm-started from the
previous population: on an *event* (a hotspot added, a vehicle leaving or
rejoining the plan, a vehicle more than `off_track_steps` max steps from its last
setpoint) new hotspots and the share of a vehicle that left are inserted where
they cost least and `event_cycles` ABC cycles run; otherwise the current plan is
flown and the colony only gets `step_cycles` background cycles every
`cycle_every` steps (covered hotspots simply leave the flown routes; the
population is repaired lazily when it next runs). That keeps quality at a
fraction of the cost: the plan barely changes between events. The flown plan
only changes when a better one is better by `switch_margin_cells`, so commands
are stable step to step. A
vehicle flies toward the point of its next hotspot's disk on the bisector of
the directions to itself and to the hotspot after (`fly_plan`), and on the
step it covers one it turns toward the next as far as still covering it allows.

Above `large_size` (active vehicles x open hotspots), or with more hotspots
than its dense distance table allows, the colony would not keep 20 steps/s and
the planner runs a cheaper mode: persistent nearest claims through a KD-tree
(as `greedy`) with the same disk-aware flight.
"""

from __future__ import annotations

import itertools
import math
import random
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import linear_sum_assignment
from scipy.spatial import cKDTree

from bee_gcs.coverage import CoverageState
from bee_gcs.errors import present
from bee_gcs.mission import Mission
from bee_gcs.optimiser.avoidance import FinalStage
from bee_gcs.optimiser.greedy import HotspotTable, claim_nearest, member
from bee_gcs.optimiser.levy import BETA_MAX, BETA_MIN, levy_steps
from bee_gcs.optimiser.params import build_params, knob
from bee_gcs.optimiser.spatial import nearest

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
IntArray = NDArray[np.int64]
ComplexArray = NDArray[np.complex128]

NAME = "abc-levy-assign"

# Weight of the summed path length next to the longest one: breaks ties between
# plans of equal makespan in favour of the one that wastes less flying.
_TOTAL_WEIGHT = 0.01
# A path between two hotspots saves some of each cover radius at the turns, none on a
# straight run: hotspot-to-hotspot legs are counted as max(0, d - LEG_DISCOUNT * r).
LEG_DISCOUNT = 0.5
# The paper's best LevyWeight; the mission's levy_weight is read relative to it.
_PAPER_LEVY_WEIGHT = 3.0
_ADAPT_MIN, _ADAPT_MAX = 0.5, 3.0
# Directions tried, between "at the disk" and "at the next hotspot", on the step
# a vehicle covers a hotspot.
_TURN_FRACTIONS = np.linspace(1.0, 0.0, 9)  # the last (0) is straight at the disk
_TURN_KEEP = 1.0 - _TURN_FRACTIONS
# 2-opt of the initial giant tour is O(k^2) per pass in Python: above this the
# colony's own 2-opt moves do the work.
_TOUR_2OPT_MAX = 150
# The balanced split of the first tour bisects its longest run down to this (cells).
_SPLIT_TOL_CELLS = 1e-3
# The colony keeps a dense table of path lengths between every hotspot seen.
_COLONY_MAX_HOTSPOTS = 600


@dataclass(frozen=True)
class AssignParams:
    """Knobs of `abc-levy-assign` (mission `algorithm.params`); not tuned per family."""

    food_sources: float = knob(
        4, lo=2, integer=True, doc="plans in the colony (employed bees; as many onlookers)"
    )
    abandon_limit: float = knob(
        15, lo=1, integer=True, doc="failed trials before a scout replaces a plan"
    )
    initial_cycles: float = knob(
        20, lo=0, integer=True, doc="ABC cycles when the first plan is built"
    )
    event_cycles: float = knob(
        5,
        lo=0,
        integer=True,
        doc="cycles after a hotspot appears or a vehicle leaves or rejoins the plan",
    )
    step_cycles: float = knob(
        1, lo=0, integer=True, doc="background cycles every `cycle_every` steps without an event"
    )
    cycle_every: float = knob(
        4, lo=1, integer=True, doc="steps between background cycles; between them the plan is flown"
    )
    off_track_steps: float = knob(
        1.0,
        lo=0,
        lo_open=True,
        doc="a vehicle this many max steps from its last setpoint is an event (re-plan)",
    )
    adaptive_levy: float = knob(
        1, lo=0, hi=1, integer=True, doc="1: scale levy_weight by the hotspot layout; 0: as given"
    )
    levy_beta: float = knob(1.5, lo=BETA_MIN, hi=BETA_MAX, doc="Levy stability index (Mantegna)")
    switch_margin_cells: float = knob(
        0.5, lo=0, doc="a new plan must be this much shorter (cells) to replace the flown one"
    )
    aim_fraction: float = knob(
        0.85, lo=0, hi=1, lo_open=True, doc="aim this far into a hotspot's cover radius"
    )
    large_size: float = knob(
        20000,
        lo=0,
        lo_open=True,
        doc="active vehicles x open hotspots above which the cheap nearest-claim mode runs",
    )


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


@dataclass
class _Source:
    """A food source: a visiting order per vehicle, its path costs and failed trials."""

    routes: list[list[int]]
    costs: list[float]
    trial: int = 0

    @property
    def value(self) -> float:
        return max(self.costs) + _TOTAL_WEIGHT * sum(self.costs)

    def copy(self) -> _Source:
        return _Source([list(r) for r in self.routes], list(self.costs), self.trial)


class AssignPlanner:
    """The default planner (see the module docstring)."""

    name = NAME

    def __init__(
        self, mission: Mission, rng: np.random.Generator, *, levy_weight: float, p: AssignParams
    ) -> None:
        self._p = p
        self._rng = rng
        self._py = random.Random(int(rng.integers(2**62)))
        self._levy_weight = float(levy_weight)
        self._final = FinalStage.for_mission(mission)
        self._r = float(mission.cover_radius)
        self._table = HotspotTable()
        self._table_version = -1
        self._dist: list[list[float]] = []  # effective hotspot-to-hotspot path lengths
        self._near: list[list[int]] = []  # every hotspot's ids by distance
        self._dv: list[list[float]] = []  # effective vehicle-to-hotspot lengths, this step
        self._active: tuple[bool, ...] = ()
        self._open: frozenset[int] = frozenset()  # open hotspots the population was repaired to
        self._quiet_steps = 0  # steps since the colony last ran
        self._setpoints: FloatArray | None = None  # the last commands, to spot an off-track vehicle
        self._pop: list[_Source] = []
        self._plan: _Source | None = None
        self._levy: list[float] = []
        self._lambda = self._levy_weight / _PAPER_LEVY_WEIGHT
        self._claims = np.full(mission.vehicles.count, -1, dtype=np.int64)  # cheap mode
        self._xy_nan: FloatArray = np.zeros((0, 2))

    # -- the step ---------------------------------------------------------------------------

    def step(self, positions: FloatArray, coverage: CoverageState, active: BoolArray) -> FloatArray:
        positions = np.asarray(positions, dtype=np.float64).reshape(-1, 2)
        active = np.asarray(active, dtype=np.bool_).reshape(-1)
        ids = self._table.ids(coverage.hotspots_xy)
        open_ids = ids[~coverage.covered]
        n_active = int(active.sum())
        if open_ids.size == 0 or n_active == 0:
            return positions.copy()
        if n_active * open_ids.size > self._p.large_size or self._table.size > _COLONY_MAX_HOTSPOTS:
            self._plan = None
            self._pop = []
            firsts, seconds = self._claim_step(positions, open_ids, active)
        else:
            firsts, seconds = self._colony_step(positions, open_ids, active)
        self._setpoints = self._final(self._fly(positions, firsts, seconds), positions, active)
        return self._setpoints.copy()

    def _off_track(self, positions: FloatArray, active: BoolArray) -> bool:
        """Whether an active vehicle is far from where it was last sent (wind, a manual move)."""
        last = self._setpoints
        if last is None or last.shape != positions.shape:
            return True
        gap = _norm(positions[active] - last[active])
        return bool(np.any(gap > self._p.off_track_steps * self._final.max_step))

    def _colony_step(
        self, positions: FloatArray, open_ids: IntArray, active: BoolArray
    ) -> tuple[IntArray, IntArray]:
        n = positions.shape[0]
        open_set = frozenset(open_ids.tolist())
        active_t = tuple(bool(a) for a in active)
        plan = self._plan
        fresh = plan is None or len(plan.routes) != n
        changed = (
            fresh
            or active_t != self._active
            or not open_set <= self._open
            or self._off_track(positions, active)
        )
        self._quiet_steps += 1
        if changed or self._quiet_steps >= self._p.cycle_every:
            self._quiet_steps = 0
            plan = self._optimise(positions, open_set, active_t, fresh=fresh, changed=changed)
        else:
            plan = present(plan, "the last plan")  # not fresh: one was made before
            # Between colony runs only covered hotspots leave the flown routes; the population
            # catches up in `_repair` when it next runs.
            plan.routes = [[h for h in route if h in open_set] for route in plan.routes]
            self._open = open_set
        firsts = np.full(n, -1, dtype=np.int64)
        seconds = np.full(n, -1, dtype=np.int64)
        for i, route in enumerate(plan.routes):
            if route:
                firsts[i] = route[0]
                seconds[i] = route[1] if len(route) > 1 else -1
        return firsts, seconds

    def _optimise(
        self,
        positions: FloatArray,
        open_set: frozenset[int],
        active_t: tuple[bool, ...],
        *,
        fresh: bool,
        changed: bool,
    ) -> _Source:
        """Repair the population to the current inputs, run the colony, pick the plan to fly."""
        n = positions.shape[0]
        self._refresh_table()
        xy = self._table.xy
        eff = _norm(positions[:, None, :] - xy[None, :, :]) - self._r
        self._dv = np.maximum(eff, 0.0).tolist()
        vehicles = [i for i in range(n) if active_t[i]]
        plan = self._plan
        if changed:
            self._lambda = self._levy_weight / _PAPER_LEVY_WEIGHT
            if self._p.adaptive_levy:
                self._lambda *= adaptive_factor(xy[sorted(open_set)])
        if plan is None or fresh:
            plan = self._construct(positions, sorted(open_set), vehicles, n)
            self._pop = [plan.copy()]
            while len(self._pop) < self._p.food_sources:
                self._pop.append(self._ruin(plan, vehicles))
            cycles = self._p.initial_cycles
        else:
            for src in [plan, *self._pop]:
                self._repair(src, open_set, vehicles)
            if active_t != self._active:
                # Repair only moves a leaving vehicle's share; a scout with a plan built afresh
                # for the new set of vehicles gives one that rejoins a share at once.
                worst = max(range(len(self._pop)), key=lambda j: self._pop[j].value)
                self._pop[worst] = self._construct(positions, sorted(open_set), vehicles, n)
            cycles = self._p.event_cycles if changed else self._p.step_cycles
        self._active = active_t
        self._open = open_set
        for _ in range(int(cycles)):
            self._cycle(vehicles)
        best = min(self._pop, key=lambda s: s.value)
        if best.value < plan.value - self._p.switch_margin_cells:
            plan = best.copy()
        self._plan = plan
        return plan

    def _refresh_table(self) -> None:
        if self._table_version == self._table.version:
            return
        xy = self._table.xy
        d = np.linalg.norm(xy[:, None, :] - xy[None, :, :], axis=2)
        self._dist = np.maximum(d - LEG_DISCOUNT * self._r, 0.0).tolist()
        self._near = np.argsort(d, axis=1, kind="stable").tolist()
        self._table_version = self._table.version

    # -- the colony -------------------------------------------------------------------------

    def _cycle(self, vehicles: list[int]) -> None:
        """One ABC cycle: employed bees, onlookers, scouts."""
        pop = self._pop
        for src in pop:
            self._forage(src, vehicles)
        fitness = [1.0 / (1.0 + s.value) for s in pop]
        for src in self._py.choices(pop, weights=fitness, k=len(pop)):
            self._forage(src, vehicles)
        best = min(pop, key=lambda s: s.value)
        for i, src in enumerate(pop):
            if src.trial > self._p.abandon_limit and src is not best:
                pop[i] = self._ruin(best, vehicles)

    def _forage(self, src: _Source, vehicles: list[int]) -> None:
        """Try one Levy-sized neighbourhood move on `src`; keep it if the plan gets shorter."""
        cand = self._neighbour(src, vehicles)
        if cand is not None and cand.value < src.value - 1e-9:
            src.routes, src.costs, src.trial = cand.routes, cand.costs, 0
        else:
            src.trial += 1

    def _levy_size(self, cap: int) -> int:
        """1 + |Levy step| hotspots, at most `cap`."""
        if not self._levy:
            steps = levy_steps(self._rng, 256, weight=self._lambda, beta=self._p.levy_beta, dims=1)
            self._levy = np.minimum(np.abs(steps[:, 0]), 1e6).tolist()
        return max(1, min(cap, 1 + int(self._levy.pop())))

    def _neighbour(self, src: _Source, vehicles: list[int]) -> _Source | None:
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

    def _route_cost(self, vehicle: int, route: list[int]) -> float:
        if not route:
            return 0.0
        d = self._dist
        total = self._dv[vehicle][route[0]]
        for a, b in itertools.pairwise(route):
            total += d[a][b]
        return total

    def _pick_route(self, src: _Source, busy: list[int]) -> int:
        """The longest route half the time (that is where the makespan is), else any busy one."""
        if self._py.random() < 0.5:
            return max(busy, key=lambda i: src.costs[i])
        return self._py.choice(busy)

    def _relocate(self, src: _Source, vehicles: list[int], busy: list[int]) -> _Source:
        """Or-opt: move a Levy-sized run of one route to its cheapest place in any route."""
        a = self._pick_route(src, busy)
        route = src.routes[a]
        size = self._levy_size(len(route))
        start = self._py.randrange(len(route) - size + 1)
        seg = route[start : start + size]
        cand = src.copy()
        cand.routes[a] = route[:start] + route[start + size :]
        cand.costs[a] = self._route_cost(a, cand.routes[a])
        self._insert(cand, seg, vehicles)
        return cand

    def _two_opt(self, src: _Source, busy: list[int]) -> _Source | None:
        a = self._pick_route(src, busy)
        route = src.routes[a]
        if len(route) < 2:
            return None
        size = self._levy_size(len(route) - 1)
        i = self._py.randrange(len(route) - size)
        new = route[:i] + route[i : i + size + 1][::-1] + route[i + size + 1 :]
        cand = src.copy()
        cand.routes[a] = new
        cand.costs[a] = self._route_cost(a, new)
        return cand

    def _exchange(self, src: _Source, vehicles: list[int], busy: list[int]) -> _Source:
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
        cand.costs[a] = self._route_cost(a, cand.routes[a])
        cand.costs[b] = self._route_cost(b, cand.routes[b])
        return cand

    def _ruin(self, src: _Source, vehicles: list[int]) -> _Source:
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
        for h in self._near[seed]:
            if h in in_plan:
                removed.append(h)
                if len(removed) == size:
                    break
        gone = set(removed)
        for i in vehicles:
            if gone.intersection(cand.routes[i]):
                cand.routes[i] = [h for h in cand.routes[i] if h not in gone]
                cand.costs[i] = self._route_cost(i, cand.routes[i])
        self._py.shuffle(removed)
        for h in removed:
            self._insert(cand, [h], vehicles)
        return cand

    def _insert(self, src: _Source, seg: list[int], vehicles: list[int]) -> None:
        """Insert the run `seg` (either way round) where the plan's value grows least."""
        d, dv, costs = self._dist, self._dv, src.costs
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
        src.costs[b] = self._route_cost(b, src.routes[b])

    def _repair(self, src: _Source, open_set: frozenset[int], vehicles: list[int]) -> None:
        """Drop covered and removed hotspots; re-insert new ones and those of departed vehicles."""
        placed: set[int] = set()
        active = set(vehicles)
        for i, route in enumerate(src.routes):
            src.routes[i] = [h for h in route if h in open_set] if i in active else []
            placed.update(src.routes[i])
        src.costs = [self._route_cost(i, r) for i, r in enumerate(src.routes)]
        for h in sorted(open_set - placed):
            self._insert(src, [h], vehicles)

    def _construct(
        self, positions: FloatArray, open_ids: list[int], vehicles: list[int], n: int
    ) -> _Source:
        """Route first, split second: one tour over the hotspots cut into balanced runs."""
        d = self._dist
        centre = positions[vehicles].mean(axis=0)
        xy = self._table.xy
        from_centre = np.maximum(np.linalg.norm(xy - centre, axis=1) - self._r, 0.0).tolist()
        left = set(open_ids)
        here = min(left, key=lambda h: (from_centre[h], h))
        tour = [here]
        left.remove(here)
        while left:
            here = min(left, key=lambda h: (d[tour[-1]][h], h))
            tour.append(here)
            left.remove(here)
        if len(tour) <= _TOUR_2OPT_MAX:
            tour = _two_opt_tour(tour, d, from_centre)
        runs = _split(tour, d, from_centre, len(vehicles))
        src = _Source([[] for _ in range(n)], [0.0] * n)
        # Each run goes to the vehicle (and is flown from the end) that reaches it soonest overall.
        cost = np.zeros((len(vehicles), len(runs)))
        for j, run in enumerate(runs):
            inner = sum(d[a][b] for a, b in itertools.pairwise(run))
            for row, i in enumerate(vehicles):
                cost[row, j] = min(self._dv[i][run[0]], self._dv[i][run[-1]]) + inner
        rows, cols = linear_sum_assignment(cost)
        for row, j in zip(rows.tolist(), cols.tolist(), strict=True):
            i, run = vehicles[row], runs[j]
            if self._dv[i][run[-1]] < self._dv[i][run[0]]:
                run = run[::-1]
            src.routes[i] = list(run)
        src.costs = [self._route_cost(i, r) for i, r in enumerate(src.routes)]
        return src

    # -- the cheap mode ---------------------------------------------------------------------

    def _claim_step(
        self, positions: FloatArray, open_ids: IntArray, active: BoolArray
    ) -> tuple[IntArray, IntArray]:
        n = positions.shape[0]
        if self._claims.size != n:
            grown = np.full(n, -1, dtype=np.int64)
            grown[: min(n, self._claims.size)] = self._claims[:n]
            self._claims = grown
        self._claims[~active | ~member(self._claims, open_ids, self._table.size)] = -1
        xy = self._table.xy
        free = np.flatnonzero(active & (self._claims < 0))
        if free.size:
            unclaimed = open_ids[~member(open_ids, self._claims, self._table.size)]
            got = claim_nearest(positions[free], xy[unclaimed])
            ok = got >= 0
            self._claims[free[ok]] = unclaimed[got[ok]]
        spare = np.flatnonzero(active & (self._claims < 0))
        firsts = self._claims.copy()
        if spare.size:
            _, idx = nearest(positions[spare], xy[open_ids])
            firsts[spare] = open_ids[idx]
        firsts[~active] = -1
        return firsts, np.full(n, -1, dtype=np.int64)

    # -- flying the plan --------------------------------------------------------------------

    def _fly(self, positions: FloatArray, firsts: IntArray, seconds: IntArray) -> FloatArray:
        if self._xy_nan.shape[0] != self._table.size + 1:
            # Hotspot positions by id with a nan row last, so that id -1 (none) reads as nan.
            self._xy_nan = np.vstack((self._table.xy, np.full((1, 2), np.nan)))
        return fly_plan(
            positions,
            self._xy_nan[firsts],
            self._xy_nan[seconds],
            max_step=self._final.max_step,
            aim_radius=self._p.aim_fraction * self._r,
        )


def fly_plan(
    positions: FloatArray,
    firsts_xy: FloatArray,
    seconds_xy: FloatArray,
    *,
    max_step: float,
    aim_radius: float,
) -> FloatArray:
    """Setpoints that reach each vehicle's next hotspot disk, bending toward the one after.

    `firsts_xy[i]` is vehicle i's next hotspot (nan: hold position), `seconds_xy[i]`
    the one after (nan: none). The vehicle aims at the point `aim_radius` from
    the next hotspot on the bisector toward itself and the one after; on the step
    it reaches that disk it turns toward the one after as far as still passing
    within `aim_radius` allows. Used by `abc-levy-assign` and the bench's oracle.
    """
    setpoints = positions.copy()
    busy = np.flatnonzero(~np.isnan(firsts_xy[:, 0]))
    if busy.size == 0:
        return setpoints
    # Points as complex numbers: a 2-D vector operation is one numpy call, not two or three,
    # which is most of the cost at a few vehicles (this runs every step).
    p, h1, h2 = _complex(positions[busy]), _complex(firsts_xy[busy]), _complex(seconds_xy[busy])
    has2 = ~np.isnan(h2.real)
    h2 = np.where(has2, h2, h1)
    back = _unit(p - h1)
    bend = back + _unit(h2 - h1)  # without a second hotspot h2 - h1 is zero, so is its unit
    bend = np.where(np.abs(bend) > 1e-9, bend, back)
    to_aim_v = h1 + aim_radius * _unit(bend) - p
    to_aim = np.abs(to_aim_v)
    out = p + to_aim_v * (np.minimum(to_aim, max_step) / np.maximum(to_aim, 1e-12))
    near = has2 & (to_aim < max_step)
    if near.any():
        # Candidate directions from "at the disk" (always covers) to "at the one after";
        # take the one nearest the latter that still passes within aim_radius.
        pn = p[near, None]
        u1 = _unit(to_aim_v[near])[:, None]
        u2 = _unit(h2[near, None] - pn)
        ab = _unit(_TURN_KEEP * u1 + _TURN_FRACTIONS * u2 + 1e-9 * u1) * max_step
        rel = h1[near, None] - pn
        t = np.minimum(
            np.maximum((rel * ab.conj()).real / np.maximum(ab.real**2 + ab.imag**2, 1e-12), 0.0),
            1.0,
        )
        ok = np.abs(rel - t * ab) <= aim_radius
        ok[:, -1] = True
        out[near] = (pn + ab)[np.arange(ok.shape[0]), np.argmax(ok, axis=1)]
    setpoints[busy] = np.column_stack((out.real, out.imag))
    return setpoints


def _complex(xy: FloatArray) -> ComplexArray:
    """(m, 2) points as m complex numbers x + iy."""
    result: ComplexArray = np.ascontiguousarray(xy, dtype=np.float64).view(np.complex128)[:, 0]
    return result


def _unit(v: ComplexArray) -> ComplexArray:
    """Unit vectors; a zero vector stays zero."""
    result: ComplexArray = v / np.maximum(np.abs(v), 1e-12)
    return result


def _norm(v: FloatArray) -> FloatArray:
    result: FloatArray = np.hypot(v[..., 0], v[..., 1])
    return result


def _two_opt_tour(tour: list[int], d: list[list[float]], from_start: list[float]) -> list[int]:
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


def make(
    mission: Mission,
    rng: np.random.Generator,
    *,
    levy_weight: float,
    params: Mapping[str, float],
) -> AssignPlanner:
    """The `abc-levy-assign` planner; `params` are `AssignParams` knobs."""
    return AssignPlanner(
        mission, rng, levy_weight=levy_weight, p=build_params(AssignParams, params)
    )
