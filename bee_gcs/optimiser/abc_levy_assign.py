"""`abc-levy-assign`: an artificial bee colony over visiting orders (exact estimates).

With the hotspots known, the problem is min-max multi-vehicle open-path routing:
cover every hotspot (pass within `cover_radius`) as early as possible, i.e.
minimise the longest vehicle path. Here a *food source* is a whole plan (one
visiting order per vehicle); *employed* bees mutate their own source with a
neighbourhood move whose size is a Levy step (or-opt relocation, 2-opt, segment
exchange between vehicles, ruin-and-recreate), *onlookers* pick sources with
probability proportional to fitness 1 / (1 + cost) and mutate them too, and a
source not improved for `abandon_limit` trials is abandoned: a *scout*
replaces it by a Levy-sized ruin-and-recreate of the best plan. Acceptance is
greedy, as in ABC. The rooms: `routes` (a plan, its cost, cheapest insertion),
`initial_plan` (route first, split second), `colony` (the cycles, the moves,
the adaptive LevyWeight), `approach` (`fly_plan`), `claims` (stable hotspot
ids, the cheap mode's nearest claims); this module re-plans on events and
holds the knobs. `abc-search`, the default, routes with it.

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
are stable step to step. A vehicle flies toward the point of its next
hotspot's disk on the bisector of the directions to itself and to the hotspot
after (`approach.fly_plan`), and on the step it covers one it turns toward the
next as far as still covering it allows.

Above `large_size` (active vehicles x open hotspots), or with more hotspots
than its dense distance table allows, the colony would not keep 20 steps/s and
the planner runs a cheaper mode: persistent nearest claims through a KD-tree
(`claims.NearestClaims`, as `greedy`) with the same disk-aware flight.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from bee_gcs.coverage import CoverageState
from bee_gcs.errors import present
from bee_gcs.mission import Mission
from bee_gcs.optimiser.approach import fly_plan
from bee_gcs.optimiser.avoidance import FinalStage
from bee_gcs.optimiser.claims import HotspotTable, NearestClaims
from bee_gcs.optimiser.colony import Colony
from bee_gcs.optimiser.initial_plan import build_plan
from bee_gcs.optimiser.levy import BETA_MAX, BETA_MIN
from bee_gcs.optimiser.params import build_params, knob
from bee_gcs.optimiser.routes import Plan, RouteCosts, repair

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
IntArray = NDArray[np.int64]

NAME = "abc-levy-assign"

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


class AssignPlanner:
    """The colony over visiting orders; nearest claims when too big (see the module docstring)."""

    name = NAME

    def __init__(
        self, mission: Mission, rng: np.random.Generator, *, levy_weight: float, p: AssignParams
    ) -> None:
        self._p = p
        self._final = FinalStage.for_mission(mission)
        self._r = float(mission.cover_radius)
        self._table = HotspotTable()
        self._costs = RouteCosts(self._table, self._r)
        self._colony = Colony(
            rng,
            self._costs,
            levy_weight=levy_weight,
            levy_beta=p.levy_beta,
            abandon_limit=p.abandon_limit,
        )
        self._active: tuple[bool, ...] = ()
        self._open: frozenset[int] = frozenset()  # open hotspots the population was repaired to
        self._quiet_steps = 0  # steps since the colony last ran
        self._setpoints: FloatArray | None = None  # the last commands, to spot an off-track vehicle
        self._plan: Plan | None = None
        self._claims = NearestClaims(self._table, mission.vehicles.count)  # the cheap mode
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
            self._colony.pop = []
            firsts = self._claims.targets(positions, open_ids, self._table.xy[open_ids], active)
            seconds = np.full(positions.shape[0], -1, dtype=np.int64)
        else:
            firsts, seconds = self._colony_step(positions, open_ids, active)
        self._setpoints = self._final(self._fly(positions, firsts, seconds), positions, active)
        return self._setpoints.copy()

    def _off_track(self, positions: FloatArray, active: BoolArray) -> bool:
        """Whether an active vehicle is far from where it was last sent (wind, a manual move)."""
        last = self._setpoints
        if last is None or last.shape != positions.shape:
            return True
        d = positions[active] - last[active]
        gap = np.hypot(d[..., 0], d[..., 1])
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
            # catches up in `routes.repair` when it next runs.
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
    ) -> Plan:
        """Repair the population to the current inputs, run the colony, pick the plan to fly."""
        n = positions.shape[0]
        self._costs.refresh(positions)
        vehicles = [i for i in range(n) if active_t[i]]
        plan = self._plan
        colony = self._colony
        open_ids = sorted(open_set)
        if changed:
            colony.adapt(self._table.xy[open_ids] if self._p.adaptive_levy else None)
        if plan is None or fresh:
            plan = build_plan(self._costs, positions, open_ids, vehicles, n)
            colony.seed(plan, vehicles, self._p.food_sources)
            cycles = self._p.initial_cycles
        else:
            for src in [plan, *colony.pop]:
                repair(self._costs, src, open_set, vehicles)
            if active_t != self._active:
                # Repair only moves a leaving vehicle's share; a scout with a plan built afresh
                # for the new set of vehicles gives one that rejoins a share at once.
                worst = max(range(len(colony.pop)), key=lambda j: colony.pop[j].value)
                colony.pop[worst] = build_plan(self._costs, positions, open_ids, vehicles, n)
            cycles = self._p.event_cycles if changed else self._p.step_cycles
        self._active = active_t
        self._open = open_set
        for _ in range(int(cycles)):
            colony.cycle(vehicles)
        best = min(colony.pop, key=lambda s: s.value)
        if best.value < plan.value - self._p.switch_margin_cells:
            plan = best.copy()
        self._plan = plan
        return plan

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
