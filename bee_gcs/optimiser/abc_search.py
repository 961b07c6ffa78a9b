"""`abc-search`, the default planner: a bee colony searching for hotspots roughly estimated.

With exact estimates (every sigma 0, p_exists 1, a perfect camera, no truth)
there is nothing to search: it is `abc-levy-assign`, step for step and byte
for byte. Otherwise (`coverage.search` is set) the colony forages:

- *Food sources* are the listed estimates not yet resolved by a detection.
  A source's nectar is weight x P(real and still unfound | where we looked),
  the posterior of `bee_gcs.posterior`; a source is *abandoned* when that
  posterior drops below `abandon_p`. Detections not yet given a sensor are
  sources of certain nectar.
- Vehicles not at a source are routed over the unworked sources by the
  `abc-levy-assign` colony (food sources there are whole visiting orders).
- *Employed bees*: a vehicle that reaches an unworked source works it: every
  step it flies to the support point of the source's posterior that promises
  the most mass under its footprint per step of flight, until the source is
  resolved or abandoned.
- *Onlookers*: a vehicle the routing leaves idle joins a source with
  probability proportional to its nectar times (1 + recent finds nearby:
  detections within `cluster_radius`, discounted by age with half-life
  `recent_steps`) over (1 + the steps to get there). Bees on one source pick
  their points in turn, each discounting the mass the earlier ones will see.
- *Scouts*: with no source left, idle vehicles search the rest of the area for
  hotspots nobody listed: each draws `scout_draws` Levy flights from where it is
  and flies to the end whose footprint holds the most never-seen cells per
  step of flight.

The bee parts above (onlookers by nectar and finds, Levy scouts, the routing
colony's cycles while searching) are `colony = 1`. The default is `colony = 0`
since issue 19: measured against it on every search family, the colony was
better by a paired median of 3 % on some and worse on others
(docs/BENCHMARKS_SEARCH.md), so it did not earn its place. With `colony = 0`
the routing runs no cycles while searching (its constructed plan is flown),
idle vehicles join the nearest source, and scouts fly to the nearest
never-passed cell or the richest remainder; exact estimates are routed by
`abc-levy-assign` with its colony either way.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray
from scipy.sparse import csr_matrix
from scipy.spatial import cKDTree

from bee_gcs.coverage import CoverageState
from bee_gcs.errors import present
from bee_gcs.mission import Mission
from bee_gcs.optimiser.abc_levy_assign import AssignParams, AssignPlanner
from bee_gcs.optimiser.avoidance import FinalStage
from bee_gcs.optimiser.lawnmower import LawnmowerParams, LawnmowerPlanner
from bee_gcs.optimiser.levy import BETA_MAX, BETA_MIN, levy_steps
from bee_gcs.optimiser.params import build_params, knob
from bee_gcs.search_state import ABANDON_BELOW, SearchState, detect_radius_m, is_uncertain

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
IntArray = NDArray[np.int64]

NAME = "abc-search"

_ROUTE, _WORK, _SCOUT = 0, 1, 2
_IDLE_MOVE = 1e-9


@dataclass(frozen=True)
class SearchParams:
    """Knobs of `abc-search` itself; the others go to its routing colony (`abc-levy-assign`)."""

    colony: float = knob(
        0, lo=0, hi=1, integer=True, doc="1: onlookers, Levy scouts, routing cycles while searching"
    )
    abandon_p: float = knob(
        ABANDON_BELOW, lo=0, hi=1, lo_open=True, doc="abandon a source below this posterior"
    )
    cluster_radius: float = knob(
        10.0, lo=0, doc="finds within this many cells of a source recruit onlookers to it"
    )
    recent_steps: float = knob(50, lo=0, lo_open=True, doc="half-life (steps) of a find's pull")
    scout_draws: float = knob(8, lo=1, integer=True, doc="Levy flights a scout chooses among")
    scout_levy_beta: float = knob(1.5, lo=BETA_MIN, hi=BETA_MAX, doc="Levy index of scouts")


class SearchPlanner:
    """The default planner (see the module docstring)."""

    name = NAME

    def __init__(
        self,
        mission: Mission,
        rng: np.random.Generator,
        *,
        levy_weight: float,
        p: SearchParams,
        inner: AssignParams,
    ) -> None:
        self._p = p
        off = {"initial_cycles": 0.0, "event_cycles": 0.0, "step_cycles": 0.0}
        # Exact estimates are abc-levy-assign's problem, colony and all; a search routes without
        # its cycles unless the colony is asked for (it did not earn its place: issue 19).
        routing = inner if p.colony or not is_uncertain(mission) else replace(inner, **off)
        self._router = AssignPlanner(mission, rng, levy_weight=levy_weight, p=routing)
        # Drawn on the first search step only, so an exact mission's stream is untouched.
        self._parent_rng = rng
        self._rng: np.random.Generator | None = None
        self._levy_weight = float(levy_weight)
        self._final = FinalStage.for_mission(mission)
        # Scouts sweep lanes when the unlisted prior is most of what is left: lanes close
        # enough that their footprints cover whole cells (a cell's corners within the detect
        # radius: the posterior's rule, search_state.cell_passes), so one sweep at p_detect 1
        # leaves nothing of it.
        r_detect = detect_radius_m(mission) / mission.grid.cell_m
        lanes = replace(mission, cover_radius=r_detect)
        overlap = min(0.9, 1.0 / (2.0 * r_detect)) if r_detect > 0.5 else 0.9
        self._sweep = LawnmowerPlanner(lanes, LawnmowerParams(overlap=overlap))
        self._r = float(mission.cover_radius)
        self._mode = np.zeros(0, dtype=np.int64)
        self._source = np.zeros(0, dtype=np.int64)  # worked estimate (-1: a detection row)
        self._goal = np.zeros((0, 2))
        self._adjacent: list[csr_matrix] = []  # per estimate: [c, i] = 1 if c's footprint sees i
        self._points: list[IntArray] = []  # per estimate: its support point indices
        self._seen_rows = 0
        self._finds: list[tuple[float, float, int]] = []  # detection x, y and the step seen
        self._step = 0
        self._sweeping = False  # this step: the unlisted prior still calls for a sweep

    def step(self, positions: FloatArray, coverage: CoverageState, active: BoolArray) -> FloatArray:
        search = coverage.search
        if search is None:
            return self._router.step(positions, coverage, active)
        positions = np.asarray(positions, dtype=np.float64).reshape(-1, 2)
        active = np.asarray(active, dtype=np.bool_).reshape(-1)
        self._prepare(positions.shape[0], coverage, search)
        self._step += 1
        mass = search.support_mass()
        # While hotspots nobody listed may still be anywhere, the listed ones are found on the
        # way: everyone sweeps (a detection to place aside), and the bees work what is left.
        self._sweeping = search.unlisted_left > 0.5 * (1.0 - search.confidence)
        live = (search.unfound >= self._p.abandon_p) & ~search.est_resolved
        if self._sweeping:
            live = np.zeros_like(live)
        self._release(live, active)
        self._employ(positions, live, active, search)
        desired = positions.copy()
        routed = active & (self._mode == _ROUTE)
        if np.any(routed):
            virtual = self._virtual(coverage, live)
            plan = self._router.step(positions, virtual, routed)
            desired[routed] = plan[routed]
            idle = routed & (np.linalg.norm(plan - positions, axis=1) <= _IDLE_MOVE)
            self._recruit(np.flatnonzero(idle), positions, live, search)
        self._work(desired, positions, active, mass, search)
        self._scout(desired, positions, active, mass, coverage)
        return self._final(desired, positions, active)

    # -- memory --------------------------------------------------------------------------

    def _prepare(self, n: int, coverage: CoverageState, search: SearchState) -> None:
        if self._mode.size != n:
            self._mode = np.full(n, _ROUTE, dtype=np.int64)
            self._source = np.full(n, -1, dtype=np.int64)
            self._goal = np.full((n, 2), np.nan)
        if self._rng is None:
            self._rng = np.random.default_rng(int(self._parent_rng.integers(2**62)))
            k = search.est_xy.shape[0]
            for j in range(k):
                idx = np.flatnonzero(search.support_owner == j)
                self._points.append(idx)
                self._adjacent.append(
                    _within_reach(search.support_xy[idx], search.support_reach[idx])
                )
        rows = coverage.n_hotspots
        if rows > self._seen_rows:
            new = np.flatnonzero(search.row_detection[self._seen_rows :]) + self._seen_rows
            for row in new.tolist():
                x, y = coverage.hotspots_xy[row].tolist()
                self._finds.append((x, y, self._step))
            self._seen_rows = rows

    def _release(self, live: BoolArray, active: BoolArray) -> None:
        """Bees whose source was resolved or abandoned, or who left the plan, are routed again."""
        working = self._mode == _WORK
        # Working bees have a source (>= 0); the appended False only keeps the index in range.
        lapsed = working & ~np.append(live, False)[self._source]
        # Scouts are routed again every step: a detection to place takes them off scouting.
        back = lapsed | ~active | (self._mode == _SCOUT)
        self._mode[back] = _ROUTE
        self._source[back] = -1

    def _virtual(self, coverage: CoverageState, live: BoolArray) -> CoverageState:
        """The rows the routing colony sees: unworked live sources and unplaced detections."""
        search = present(coverage.search, "the coverage's search state")
        covered = coverage.covered.copy()
        # The estimates are the first rows; hotspots an operator added later are routed as they are.
        estimates = np.flatnonzero(~search.row_detection)[: live.size]
        worked = np.zeros(live.size, dtype=np.bool_)
        worked[self._source[(self._mode == _WORK) & (self._source >= 0)]] = True
        covered[estimates] = ~live[: estimates.size] | worked[: estimates.size]
        return replace(coverage, covered=covered, search=None)

    # -- employed bees ---------------------------------------------------------------------

    def _employ(
        self, positions: FloatArray, live: BoolArray, active: BoolArray, search: SearchState
    ) -> None:
        """A routed vehicle within the cover radius of an unworked live source starts working it."""
        worked = set(self._source[self._mode == _WORK].tolist())
        for i in np.flatnonzero(active & (self._mode == _ROUTE)).tolist():
            d = np.linalg.norm(search.est_xy - positions[i], axis=1)
            d[~live] = np.inf
            if worked:
                d[list(worked)] = np.inf
            j = int(np.argmin(d)) if d.size else -1
            if j >= 0 and d[j] <= self._r:
                self._mode[i] = _WORK
                self._source[i] = j
                worked.add(j)

    def _work(
        self,
        desired: FloatArray,
        positions: FloatArray,
        active: BoolArray,
        mass: FloatArray,
        search: SearchState,
    ) -> None:
        """Every working bee flies to the best point of its source, in turn (see the docstring)."""
        mass = mass.copy()
        step = self._final.max_step
        for i in np.flatnonzero(active & (self._mode == _WORK)).tolist():
            j = int(self._source[i])
            idx = self._points[j]
            # What is in view now is not passed again by staying: only a fresh pass can see it.
            gain = self._adjacent[j] @ np.where(search.support_in_view[i, idx], 0.0, mass[idx])
            d = np.linalg.norm(search.support_xy[idx] - positions[i], axis=1)
            best = int(np.argmax(gain / (1.0 + d / step)))
            desired[i] = search.support_xy[idx[best]]
            seen = self._adjacent[j].getrow(best).indices
            mass[idx[seen]] *= 1.0 - search.p_detect

    # -- onlookers -------------------------------------------------------------------------

    def _recruit(
        self, idle: IntArray, positions: FloatArray, live: BoolArray, search: SearchState
    ) -> None:
        """Idle vehicles join a live source, chosen by nectar and nearby finds (see above)."""
        sources = np.flatnonzero(live)
        if idle.size == 0:
            return
        if sources.size == 0:
            self._mode[idle] = _SCOUT
            return
        nectar = (
            search.est_weight[sources]
            * search.unfound[sources]
            * self._finds_bonus(search.est_xy[sources])
        )
        rng = present(self._rng, "the planner's generator")
        for i in idle.tolist():
            d = np.linalg.norm(search.est_xy[sources] - positions[i], axis=1)
            if self._p.colony:
                w = nectar / (1.0 + d / self._final.max_step)
                j = int(sources[np.searchsorted(np.cumsum(w), rng.random() * w.sum())])
            else:
                j = int(sources[np.argmin(d)])
            self._mode[i] = _WORK
            self._source[i] = j

    def _finds_bonus(self, xy: FloatArray) -> FloatArray:
        bonus = np.ones(xy.shape[0])
        if not self._finds or not self._p.colony:
            return bonus
        finds = np.asarray(self._finds, dtype=np.float64)
        age = self._step - finds[:, 2]
        pull = 0.5 ** (age / self._p.recent_steps)
        near = np.linalg.norm(xy[:, None, :] - finds[None, :, :2], axis=2) <= self._p.cluster_radius
        bonus += near @ pull
        return bonus

    # -- scouts ----------------------------------------------------------------------------

    def _scout(
        self,
        desired: FloatArray,
        positions: FloatArray,
        active: BoolArray,
        mass: FloatArray,
        coverage: CoverageState,
    ) -> None:
        """Scouts sweep lanes, or fly where a hotspot is likeliest per step of flight (see the
        module docstring)."""
        search = present(coverage.search, "the coverage's search state")
        scouts = np.flatnonzero(active & (self._mode == _SCOUT))
        if scouts.size == 0:
            return
        if self._sweeping or search.unlisted_left >= float(mass.sum()):
            # Mostly nobody's hotspots are left, spread thin: a systematic sweep finds them
            # soonest (issue 19: Levy jumps and nearest-unseen cells took 20 % longer).
            # Lanes are shared among all the active vehicles, not the scouts of the moment: one
            # off to place a detection keeps its lane and comes back to it (re-splitting the
            # lanes whenever that happened had them restart half-swept lanes over and over).
            self._sweep.worth(self._lanes_worth(search))
            lanes = self._sweep.step(positions, coverage, active)
            desired[scouts] = lanes[scouts]
            return
        unlisted = search.unlisted_grid()  # expected unlisted hotspots per cell
        unseen = unlisted * (search.passes == 0)
        step = self._final.max_step
        r = search.detect_radius
        for i in scouts.tolist():
            goal = self._goal[i]
            here = positions[i]
            if np.isnan(goal[0]) or np.linalg.norm(goal - here) <= step:
                fresh = np.where(search.support_in_view[i], 0.0, mass)
                value = unlisted + _raster(search.support_xy, fresh, unseen.shape)
                self._goal[i] = self._scout_goal(here, value, unseen, fresh, search)
            desired[i] = self._goal[i]
            # The next scout goes elsewhere: what this one will see is no longer to be had.
            seen = np.linalg.norm(search.support_xy - self._goal[i], axis=1) <= search.support_reach
            mass = np.where(seen, mass * (1.0 - search.p_detect), mass)
            gx, gy = self._goal[i]
            y0, y1 = max(0, int(gy - r)), max(0, int(gy + r) + 1)
            x0, x1 = max(0, int(gx - r)), max(0, int(gx + r) + 1)
            unseen[y0:y1, x0:x1] = 0.0
            unlisted[y0:y1, x0:x1] *= 1.0 - search.p_detect

    def _lanes_worth(self, search: SearchState) -> BoolArray:
        """Lanes whose band (rows it covers whole) still holds unlisted hotspots worth a pass."""
        rows = search.unlisted_grid().sum(axis=1)
        half = search.detect_radius - 0.5  # rows a lane covers whole each side
        y = np.arange(rows.size, dtype=np.float64)
        band = np.abs(y[None, :] - self._sweep.lanes[:, None]) <= half
        value = band.astype(np.float64) @ rows
        # The lanes left out hold at most half the residual the operator allows, all together.
        worth: BoolArray = value > 0.5 * (1.0 - search.confidence) / max(1, value.size)
        return worth

    def _scout_goal(
        self,
        here: FloatArray,
        value: FloatArray,
        unseen: FloatArray,
        mass: FloatArray,
        search: SearchState,
    ) -> FloatArray:
        """The candidate with the most expected finds under its footprint per step of flight.

        `value` is the expected number of hotspots per cell still undetected (the
        posterior's remainder of the listed ones and of the unlisted prior).
        Candidates: the richest support point of the remainder and the nearest
        unseen cell; with the colony, also the ends of `scout_draws` Levy flights
        from here.
        """
        step = self._final.max_step
        table = _summed(value)
        cands: list[FloatArray] = []
        if np.any(mass > 0.0):
            d = np.linalg.norm(search.support_xy - here, axis=1)
            cands.append(search.support_xy[int(np.argmax(mass / (1.0 + d / step)))])
        uy, ux = np.nonzero(unseen)
        if ux.size:
            d_sq = (ux - here[0]) ** 2 + (uy - here[1]) ** 2
            k = int(np.argmin(d_sq))
            cands.append(np.array([ux[k], uy[k]], dtype=np.float64))
        if self._p.colony:
            jumps = levy_steps(
                present(self._rng, "the planner's generator"),
                int(self._p.scout_draws),
                weight=self._levy_weight,
                beta=self._p.scout_levy_beta,
            )
            cands.extend(here + jumps * step)
        if not cands:
            return here.copy()
        points = np.asarray(cands, dtype=np.float64)
        under = _box_sums(table, points, search.detect_radius)
        scores = under / (1.0 + np.linalg.norm(points - here, axis=1) / step)
        best: FloatArray = points[int(np.argmax(scores))].copy()
        return best


def _within_reach(xy: FloatArray, reach: FloatArray) -> csr_matrix:
    """Sparse [c, i] = 1 where a footprint at point c rules out point i (within i's reach)."""
    tree = cKDTree(xy)
    pairs = tree.sparse_distance_matrix(
        tree, float(reach.max(initial=0.0)), output_type="coo_matrix"
    )
    keep = pairs.data <= reach[pairs.col] + 1e-12  # the pairs include every point with itself
    rows, cols = pairs.row[keep], pairs.col[keep]
    shape = (xy.shape[0], xy.shape[0])
    return csr_matrix((np.ones(rows.size), (rows, cols)), shape)


def _raster(xy: FloatArray, mass: FloatArray, shape: tuple[int, ...]) -> FloatArray:
    """Point masses summed into the cells (size_y, size_x) nearest them."""
    grid = np.zeros(shape)
    ix = np.clip(np.rint(xy[:, 0]).astype(np.int64), 0, shape[1] - 1)
    iy = np.clip(np.rint(xy[:, 1]).astype(np.int64), 0, shape[0] - 1)
    np.add.at(grid, (iy, ix), mass)
    return grid


def _summed(grid: FloatArray) -> FloatArray:
    """Summed-area table with a zero first row and column."""
    table = np.zeros((grid.shape[0] + 1, grid.shape[1] + 1))
    table[1:, 1:] = grid.cumsum(axis=0).cumsum(axis=1)
    return table


def _box_sums(table: FloatArray, points: FloatArray, radius: float) -> FloatArray:
    """Sum of the grid over the square of half-side `radius` about each point (cells)."""
    size_y, size_x = table.shape[0] - 1, table.shape[1] - 1
    x0 = np.clip(np.ceil(points[:, 0] - radius), 0, size_x).astype(np.int64)
    x1 = np.clip(np.floor(points[:, 0] + radius) + 1, 0, size_x).astype(np.int64)
    y0 = np.clip(np.ceil(points[:, 1] - radius), 0, size_y).astype(np.int64)
    y1 = np.clip(np.floor(points[:, 1] + radius) + 1, 0, size_y).astype(np.int64)
    x1, y1 = np.maximum(x1, x0), np.maximum(y1, y0)
    sums: FloatArray = table[y1, x1] - table[y0, x1] - table[y1, x0] + table[y0, x0]
    return sums


def make(
    mission: Mission,
    rng: np.random.Generator,
    *,
    levy_weight: float,
    params: Mapping[str, float],
) -> SearchPlanner:
    """The `abc-search` planner; knobs of `SearchParams` and of `AssignParams` (its routing)."""
    own = set(SearchParams.__dataclass_fields__)
    mine = {k: v for k, v in params.items() if k in own}
    rest = {k: v for k, v in params.items() if k not in own}
    return SearchPlanner(
        mission,
        rng,
        levy_weight=levy_weight,
        p=build_params(SearchParams, mine),
        inner=build_params(AssignParams, rest),
    )
