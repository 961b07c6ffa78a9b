"""The sortie planner: any planner made a `SortiePlanner` for a job of many sorties.

Made by `make_planner` when the mission sets `vehicles.payload` or
`vehicles.battery`. The hotspots a sensor may be released at (every row with
exact estimates; only the detection rows, the FOUND hotspots, when searching)
are planned as capacitated, energy-constrained multi-trip routes
(`sortie_plan`): each vehicle flies the first sortie of its route, a drop at a
time, and goes home when that sortie is done (no sensors left, or the next drop
could not be finished with the way home and the reserve still in the battery).
A vehicle with nothing to place in this sortie searches with the wrapped
planner while the battery allows (searching), or goes home (exact estimates).

Re-planned on every event, warm-started: a hotspot appearing, a vehicle leaving
or rejoining the plan, a landing or a take-off, a vehicle left without sensors
(its last drop; or, in `fly`, a release that failed twice: the caller sets its
sensors to 0 and it comes home; its share stays its own unless the colony
finds it better elsewhere) (the previous plan repaired by
cheapest insertion, then `sortie_event_cycles` ABC cycles of the
`abc-levy-assign` colony over multi-trip costs; `sortie_initial_cycles` for the
first plan). A failed release is no event: the vehicle is still over the
hotspot and is told DROP again. `colony` 0 is the ablation: the route-first
split-second plan and its repairs only.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from bee_gcs.coverage import CoverageState
from bee_gcs.mission import Mission
from bee_gcs.optimiser.avoidance import FinalStage
from bee_gcs.optimiser.claims import HotspotTable
from bee_gcs.optimiser.colony import Colony
from bee_gcs.optimiser.levy import BETA_MAX, BETA_MIN
from bee_gcs.optimiser.params import build_params, knob
from bee_gcs.optimiser.planner import Planner
from bee_gcs.optimiser.routes import Plan, repair
from bee_gcs.optimiser.sortie_plan import SortieCosts
from bee_gcs.optimiser.sorties import Intent, Orders, SortieModel, Supply

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
IntArray = NDArray[np.int64]

# Knobs of this planner; every other knob goes to the wrapped one (`colony` to both).
KNOB_PREFIX = "sortie_"


@dataclass(frozen=True)
class SortieParams:
    """Knobs of the sortie planner (mission `algorithm.params`)."""

    colony: float = knob(1, lo=0, hi=1, integer=True, doc="0: the colony-off ablation")
    sortie_food_sources: float = knob(4, lo=2, integer=True, doc="plans in the colony")
    sortie_abandon_limit: float = knob(
        15, lo=1, integer=True, doc="failed trials before a scout replaces a plan"
    )
    sortie_initial_cycles: float = knob(
        60, lo=0, integer=True, doc="ABC cycles when the first plan is built"
    )
    sortie_event_cycles: float = knob(
        10, lo=0, integer=True, doc="ABC cycles after an event (a find, a landing, a loss)"
    )
    sortie_levy_beta: float = knob(1.5, lo=BETA_MIN, hi=BETA_MAX, doc="Levy stability index")
    sortie_switch_margin_s: float = knob(
        1.0, lo=0, doc="a new plan must place all this much sooner to replace the flown one"
    )


class SortiesPlanner:
    """See the module docstring."""

    def __init__(
        self,
        mission: Mission,
        inner: Planner,
        rng: np.random.Generator,
        *,
        levy_weight: float,
        p: SortieParams,
    ) -> None:
        self.name = inner.name
        self._inner = inner
        self._p = p
        self.model = SortieModel.for_mission(mission)
        self._final = FinalStage.for_mission(mission)
        self._table = HotspotTable()
        self._costs = SortieCosts(self._table, self.model)
        self._colony = Colony(
            rng,
            self._costs,
            levy_weight=levy_weight,
            levy_beta=p.sortie_levy_beta,
            abandon_limit=p.sortie_abandon_limit,
        )
        self._plan: Plan | None = None
        self._inputs: tuple[tuple[bool, ...], ...] = ()
        self._open: frozenset[int] = frozenset()
        self._home = np.tile(
            np.asarray(mission.start, dtype=np.float64), (mission.vehicles.count, 1)
        )
        self._supply: Supply | None = None
        self._given: list[list[int]] | None = None

    def fly_routes(self, routes: list[list[int]]) -> None:
        """Fly these sequences (hotspot rows per vehicle) instead of a plan of its own: the
        bench's oracle, flown on the same kinematics. Call before the first step, with
        `colony` 0 so the colony leaves them be; the sorties are still cut by `split`."""
        self._given = [list(r) for r in routes]

    def step(self, positions: FloatArray, coverage: CoverageState, active: BoolArray) -> FloatArray:
        """`orders` with the last supply told (at first: everyone just taken off from the start)."""
        positions = np.asarray(positions, dtype=np.float64).reshape(-1, 2)
        supply = self._supply
        if supply is None or supply.home.shape[0] != positions.shape[0]:
            supply = Supply.fresh(self.model, self._home[: positions.shape[0]])
        return self.orders(positions, coverage, active, supply).setpoints

    def orders(
        self, positions: FloatArray, coverage: CoverageState, active: BoolArray, supply: Supply
    ) -> Orders:
        positions = np.asarray(positions, dtype=np.float64).reshape(-1, 2)
        active = np.asarray(active, dtype=np.bool_).reshape(-1)
        self._supply = supply
        n = positions.shape[0]
        ids = self._table.ids(coverage.hotspots_xy)
        droppable = ~coverage.covered
        if coverage.search is not None:
            droppable &= coverage.search.row_detection
        rows = np.flatnonzero(droppable)
        row_of = dict(zip(ids[rows].tolist(), rows.tolist(), strict=True))
        airborne = active & ~supply.on_ground
        self._costs.refresh(positions, supply)
        # A hotspot no sortie could reach would hold up the vehicle it was given to.
        plan = self._replan(frozenset(filter(self._costs.reachable, row_of)), active, supply, n)

        setpoints = positions.copy()
        goals = positions.copy()
        intent = np.full(n, int(Intent.HOME), dtype=np.int64)
        intent[~active] = int(Intent.SURVEY)
        drop = np.full(n, -1, dtype=np.int64)
        searchers = np.zeros(n, dtype=np.bool_)
        for i in np.flatnonzero(airborne).tolist():
            route = plan.routes[i]
            first = self._costs.first_sortie(i, route) if route else 0
            if first > 0:
                target = self._table.xy[route[0]]
                if self.model.releases and np.hypot(*(positions[i] - target)) <= (
                    self.model.drop_radius
                ):
                    intent[i], drop[i] = int(Intent.DROP), row_of[route[0]]
                else:
                    intent[i], goals[i] = int(Intent.SURVEY), target
            elif coverage.search is not None and supply.sensors_left[i] > 0:
                searchers[i] = True
            else:
                goals[i] = supply.home[i]
        flying = airborne & (intent != int(Intent.DROP)) & ~searchers
        if np.any(flying):
            setpoints = self._final(
                _toward(positions, goals, self._final.max_step), positions, flying
            )
            setpoints[~flying] = positions[~flying]
        if np.any(searchers):
            searched = self._inner.step(positions, coverage, searchers)
            back = np.hypot(*(searched - supply.home).T)
            step_s = self._final.max_step / self.model.speed
            after = supply.airborne_s + step_s + back / self.model.speed + self.model.margin_s
            ok = searchers & (after <= self.model.usable_s)
            intent[ok] = int(Intent.SURVEY)
            setpoints[ok] = searched[ok]
            spent = searchers & ~ok
            setpoints[spent] = _toward(positions, supply.home, self._final.max_step)[spent]
        return Orders(setpoints=setpoints, intent=intent, drop_hotspot=drop)

    def _replan(self, open_set: frozenset[int], active: BoolArray, supply: Supply, n: int) -> Plan:
        """The plan to fly: built, repaired and improved on events, else the last one."""
        vehicles = np.flatnonzero(active).tolist()
        inputs = (
            tuple(active.tolist()),
            tuple(supply.on_ground.tolist()),
            tuple((supply.sensors_left <= 0).tolist()),
        )
        plan = self._plan
        colony = self._colony
        cycles = 0.0
        if plan is None and self._given is not None:
            plan = Plan(self._given, [0.0] * n)
            plan.costs = [self._costs.route_cost(i, r) for i, r in enumerate(plan.routes)]
        elif plan is None or len(plan.routes) != n:
            plan = self._costs.build(sorted(open_set), vehicles, n, supply.home)
            if self._p.colony:
                colony.adapt(None)
                colony.seed(plan, vehicles, self._p.sortie_food_sources)
            cycles = self._p.sortie_initial_cycles
        elif inputs != self._inputs or not open_set <= self._open:
            for src in [plan, *colony.pop]:
                repair(self._costs, src, open_set, vehicles)
            cycles = self._p.sortie_event_cycles
        else:
            plan.routes = [[h for h in route if h in open_set] for route in plan.routes]
        self._inputs, self._open = inputs, open_set
        if self._p.colony and vehicles and cycles:
            for _ in range(int(cycles)):
                colony.cycle(vehicles)
            best = min(colony.pop, key=lambda s: s.value)
            if best.value < plan.value - self._p.sortie_switch_margin_s:
                plan = best.copy()
        self._plan = plan
        return plan


def _toward(positions: FloatArray, goals: FloatArray, max_step: float) -> FloatArray:
    """At most `max_step` from each position straight towards its goal."""
    gap = goals - positions
    length = np.hypot(gap[:, 0], gap[:, 1])
    scale = np.where(length > max_step, max_step / np.maximum(length, 1e-12), 1.0)
    out: FloatArray = positions + gap * scale[:, None]
    return out


def knobs_of(params: Mapping[str, float]) -> tuple[dict[str, float], dict[str, float]]:
    """`params` split into this planner's knobs and the wrapped planner's (`colony` in both)."""
    mine = {k: v for k, v in params.items() if k.startswith(KNOB_PREFIX) or k == "colony"}
    theirs = {k: v for k, v in params.items() if not k.startswith(KNOB_PREFIX)}
    return mine, theirs


def make(
    mission: Mission,
    inner: Planner,
    rng: np.random.Generator,
    *,
    levy_weight: float,
    params: Mapping[str, float],
) -> SortiesPlanner:
    return SortiesPlanner(
        mission, inner, rng, levy_weight=levy_weight, p=build_params(SortieParams, params)
    )
