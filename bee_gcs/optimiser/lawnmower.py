"""`lawnmower`: a boustrophedon sweep split among the vehicles, the naive coverage baseline.

The grid is cut into horizontal lanes no more than 2 x cover radius apart
(every point of the grid is then within the cover radius of a lane), and the
lanes not yet swept are split into contiguous blocks, one per active vehicle,
the lowest block to the lowest vehicle. A vehicle flies to the nearer end of
its next lane, sweeps it, and carries on from that side with the next lane of
its block, so consecutive lanes alternate direction. Corners are flown
exactly (a step ends at a lane end rather than cutting across), so no strip
is missed. When the set of active vehicles changes, the lanes not yet swept
are split again among the active ones (a lane half swept by a lost vehicle is
swept again in full). When every lane is swept and hotspots remain open
(added since), the sweep starts over. The sweep ignores where the hotspots
are: that is the point of the baseline. Inside a search area a lane is its
stretches inside it (a lane across a no-fly zone is two), and the final
stage flies the way round a hole between them (`bee_gcs.detour`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from bee_gcs.coverage import CoverageState
from bee_gcs.mission import Mission, SearchArea
from bee_gcs.optimiser.avoidance import FinalStage
from bee_gcs.optimiser.params import build_params, knob
from bee_gcs.search_state import detect_radius_m, is_uncertain

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
IntArray = NDArray[np.int64]

NAME = "lawnmower"
_REACHED = 1e-9
# How far (cells) a lane stretch ends inside the search area's edge.
_END_INSET = 0.5


@dataclass(frozen=True)
class LawnmowerParams:
    """Knobs of `lawnmower`."""

    overlap: float = knob(
        0.05, lo=0.0, hi=0.9, doc="fraction by which lanes are closer than 2 x cover radius"
    )


def lane_ys(
    size_y: int, cover_radius: float, overlap: float, y_range: tuple[float, float] | None = None
) -> FloatArray:
    """Lane ordinates such that every y in [0, size_y - 1] (or `y_range`) is within the cover
    radius of one."""
    lo, hi = (0.0, float(size_y - 1)) if y_range is None else y_range
    extent = hi - lo
    spacing = 2.0 * cover_radius * (1.0 - overlap)
    count = max(1, math.ceil(extent / spacing)) if spacing > 0.0 else 1
    ys: FloatArray = (np.arange(count, dtype=np.float64) + 0.5) * (extent / count) + lo
    return ys


def _lane_reach(mission: Mission, overlap: float) -> tuple[float, float]:
    """(radius, overlap) for `lane_ys`: the cover radius, and while searching lanes no more
    than 2 x detect radius - 1 apart as well, so the footprints cover the cells between lanes
    wholly (a pass rules a cell out only then: search_state.cell_passes) and a sweep can
    satisfy the stopping rule. An exact mission's lanes are as before."""
    radius = float(mission.cover_radius)
    if not is_uncertain(mission):
        return radius, overlap
    whole = max(0.5, detect_radius_m(mission) / mission.grid.cell_m - 0.5)
    return (whole, 0.0) if whole < radius * (1.0 - overlap) else (radius, overlap)


def lane_segments(
    lanes: FloatArray, area: SearchArea | None, x_end: float
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Each lane's stretches inside the search area, as (y, first x, last x) arrays.

    A lane is cut where it crosses the exterior and every hole (even-odd), so a
    lane across a no-fly zone is two stretches, each swept, the way between them
    found by the final stage. Without an area a lane spans [0, x_end].
    """
    if area is None:
        return lanes.copy(), np.zeros(lanes.size), np.full(lanes.size, x_end)
    rings = [np.asarray(r, dtype=np.float64) for r in (area.exterior, *area.holes)]
    stretches: list[tuple[float, float, float]] = []
    for y in lanes.tolist():
        xs = np.sort(np.concatenate([_crossings(ring, y) for ring in rings]))
        if xs.size < 2:
            # A lane beyond the exterior's extent: a point of it, as before.
            mid = float(np.clip(rings[0][:, 0].mean(), 0.0, x_end))
            stretches.append((y, mid, mid))
            continue
        for enter, leave in zip(xs[0:-1:2].tolist(), xs[1::2].tolist(), strict=True):
            # Ends a little inside, not on an edge: a goal on an edge is a coin toss for the
            # detour's sight lines, and the footprint reaches the edge from there anyway.
            inset = min(_END_INSET, max(0.0, (leave - enter) / 2.0))
            lo, hi = max(enter + inset, 0.0), min(leave - inset, x_end)
            if hi > lo:
                stretches.append((y, lo, hi))
    table = np.asarray(stretches, dtype=np.float64).reshape(-1, 3)
    return table[:, 0].copy(), table[:, 1].copy(), table[:, 2].copy()


def _crossings(ring: FloatArray, y: float) -> FloatArray:
    a, b = ring, np.roll(ring, -1, axis=0)
    cross = (a[:, 1] > y) != (b[:, 1] > y)
    ax, ay, bx, by = a[cross, 0], a[cross, 1], b[cross, 0], b[cross, 1]
    xs: FloatArray = ax + (y - ay) * (bx - ax) / (by - ay)
    return xs


class LawnmowerPlanner:
    """Boustrophedon lanes in contiguous blocks, re-split when the active set changes."""

    name = NAME

    def __init__(self, mission: Mission, params: LawnmowerParams) -> None:
        self._final = FinalStage.for_mission(mission)
        area = mission.search_area
        y_range = None
        if area is not None:
            ys = [p[1] for p in area.exterior]
            y_range = (max(0.0, min(ys)), min(float(mission.grid.size_y - 1), max(ys)))
        self._x_end = float(mission.grid.size_x - 1)
        # Each lane's stretches: the grid's width, or where the lane is inside the search area.
        self._lanes, self._lo, self._hi = lane_segments(
            lane_ys(mission.grid.size_y, *_lane_reach(mission, params.overlap), y_range),
            area,
            self._x_end,
        )
        # With a search area: each vehicle's last position, to tell a lane blocked by it.
        self._stuck = None if area is None else np.full((mission.vehicles.count, 2), np.nan)
        self._done = np.zeros(self._lanes.size, dtype=np.bool_)
        # The lanes a sweep that starts over sweeps (all unless the owner says: `worth`).
        self._worth = np.ones(self._lanes.size, dtype=np.bool_)
        self._active = np.zeros(0, dtype=np.bool_)
        # Per vehicle: its block of lanes as a slice [_next, _stop) of _order, the
        # lane it is on (-1: none), whether it is sweeping (else flying to the lane's
        # entry end), and the x of the lane end it is flying to.
        self._order = np.zeros(0, dtype=np.int64)
        self._next = np.zeros(0, dtype=np.int64)
        self._stop = np.zeros(0, dtype=np.int64)
        self._lane = np.zeros(0, dtype=np.int64)
        self._sweeping = np.zeros(0, dtype=np.bool_)
        self._goal_x = np.zeros(0)

    @property
    def lanes(self) -> FloatArray:
        """Every lane stretch's ordinate (cells); a lane cut by a hole appears once a stretch."""
        return self._lanes

    def worth(self, lanes: BoolArray) -> None:
        """Which lanes a sweep that starts over sweeps again (a searching owner's choice)."""
        self._worth = np.asarray(lanes, dtype=np.bool_).copy()
        if not np.any(self._worth):
            self._worth[:] = True

    def _split(self, positions: FloatArray, active: BoolArray) -> None:
        """Share the lanes not yet swept among the active vehicles, in contiguous blocks."""
        n = positions.shape[0]
        if not np.any(~self._done):
            # Everything swept and hotspots still open: start over, on the lanes still worth it.
            self._done[:] = ~self._worth
        self._order = np.flatnonzero(~self._done).astype(np.int64)
        self._next = np.zeros(n, dtype=np.int64)
        self._stop = np.zeros(n, dtype=np.int64)
        self._lane = np.full(n, -1, dtype=np.int64)
        self._sweeping = np.zeros(n, dtype=np.bool_)
        self._goal_x = positions[:, 0].copy()
        idx = np.flatnonzero(active)
        if idx.size == 0:
            return
        by_y = idx[np.lexsort((positions[idx, 0], positions[idx, 1]))]
        bounds = np.linspace(0, self._order.size, idx.size + 1).round().astype(np.int64)
        self._next[by_y] = bounds[:-1]
        self._stop[by_y] = bounds[1:]

    def step(self, positions: FloatArray, coverage: CoverageState, active: BoolArray) -> FloatArray:
        positions = np.asarray(positions, dtype=np.float64)
        active = np.asarray(active, dtype=np.bool_)
        if coverage.all_covered and coverage.search is None:
            # Searching, hotspots nobody listed may remain: the sweep goes on.
            return positions.copy()
        if active.shape != self._active.shape or np.count_nonzero(active != self._active):
            self._split(positions, active)
            self._active = active.copy()
        desired = positions.copy()
        idx = active.nonzero()[0]
        if idx.size:
            self._start_lanes(idx[self._lane[idx] < 0], positions)
            if not np.count_nonzero(self._lane[idx] >= 0):
                # Every vehicle's block is swept yet hotspots remain: sweep again.
                self._split(positions, active)
                self._start_lanes(idx, positions)
            desired[idx] = self._advance(idx, positions)
        return self._final(desired, positions, active)

    def _start_lanes(self, idx: IntArray, positions: FloatArray) -> None:
        """Vehicles without a lane take the next of their block, entering at its nearer end."""
        has = idx[self._next[idx] < self._stop[idx]]
        if has.size == 0:
            return
        lane = self._order[self._next[has]]
        self._next[has] += 1
        self._lane[has] = lane
        self._sweeping[has] = False
        lo, hi = self._lo[lane], self._hi[lane]
        near_left = positions[has, 0] <= (lo + hi) / 2.0
        self._goal_x[has] = np.where(near_left, lo, hi)

    def _advance(self, idx: IntArray, positions: FloatArray) -> FloatArray:
        """Each vehicle's point one step along its lane route; lane ends are flown exactly."""
        on = idx[self._lane[idx] >= 0]
        targets = positions[idx].copy()
        if on.size == 0:
            return targets
        goal = np.empty((on.size, 2))
        goal[:, 0] = self._goal_x[on]
        goal[:, 1] = self._lanes[self._lane[on]]
        here = positions[on]
        d = goal - here
        reached = np.hypot(d[:, 0], d[:, 1]) <= self._final.max_step + _REACHED
        if self._final.detour is not None:
            # Within a step but round a corner of a hole: this step ends at the corner.
            reached &= np.all(self._final.detour.first_legs(here, goal) == goal, axis=1)
        if self._stuck is not None:
            if self._stuck.shape[0] < positions.shape[0]:
                self._stuck = np.full((positions.shape[0], 2), np.nan)
            # Inside a search area a lane can run into a hole or a notch, where the final stage
            # stops the vehicle: a vehicle that did not move since the last step is as far as
            # that lane goes.
            stuck = np.hypot(*(here - self._stuck[on]).T) <= _REACHED
            reached |= stuck
            self._stuck[on] = here
        # Arriving at the entry end starts the sweep toward the far end; arriving at
        # the far end finishes the lane.
        sweeping = self._sweeping[on]
        entering = on[reached & ~sweeping]
        finishing = on[reached & sweeping]
        self._sweeping[entering] = True
        lane = self._lane[entering]
        self._goal_x[entering] = (self._lo[lane] + self._hi[lane]) - self._goal_x[entering]
        self._done[self._lane[finishing]] = True
        self._lane[finishing] = -1
        pos_in = np.searchsorted(idx, on)
        # The goal itself, not a step toward it: behind a hole the final stage finds the way round.
        targets[pos_in] = goal
        return targets


def make(
    mission: Mission,
    rng: np.random.Generator,
    *,
    levy_weight: float,
    params: Mapping[str, float],
) -> LawnmowerPlanner:
    """The `lawnmower` planner; it is deterministic, so `rng` and `levy_weight` are unused."""
    del rng, levy_weight
    return LawnmowerPlanner(mission, build_params(LawnmowerParams, params))
