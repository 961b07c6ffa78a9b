"""`greedy`: the nearest hotspot nobody claimed; searching, the nearest estimate, then a spiral.

The baseline the default planner must beat. With exact estimates
(`coverage.search` is None) every vehicle flies to the nearest unvisited
hotspot no other vehicle has claimed and keeps the claim until it is covered
(`claims.NearestClaims`); vehicles left without an unclaimed hotspot fly to
the nearest unvisited one. Searching, every vehicle claims the nearest live
estimate no other vehicle has claimed (live: not resolved by a detection,
posterior of being real and unfound at least `ABANDON_BELOW`) or detection
still without a sensor; with every one claimed it shares the nearest. It
flies to the estimate and then out along an Archimedean spiral about it, arms
`SPACING` footprint diameters apart, at `max_step` per step, until the
estimate is resolved or abandoned, then claims the next. With nothing left it
holds: the baseline does not search for hotspots nobody listed.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from bee_gcs.coverage import CoverageState
from bee_gcs.mission import Mission
from bee_gcs.optimiser.avoidance import FinalStage
from bee_gcs.optimiser.claims import HotspotTable, NearestClaims
from bee_gcs.optimiser.params import build_params
from bee_gcs.optimiser.spatial import limit_step
from bee_gcs.search_state import ABANDON_BELOW

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
IntArray = NDArray[np.int64]

NAME = "greedy"
# Spiral arms this many footprint diameters apart: a little overlap, no gaps.
SPACING = 0.9


@dataclass(frozen=True)
class GreedyParams:
    """`greedy` has no knobs; any given is rejected like every planner's unknown knob."""


class GreedyPlanner:
    """Nearest claims with exact estimates; the estimate-then-spiral search when searching."""

    name = NAME

    def __init__(self, mission: Mission) -> None:
        self._final = FinalStage.for_mission(mission)
        self._table = HotspotTable()
        self._claims = NearestClaims(self._table, mission.vehicles.count)
        self._estimate = np.zeros(0, dtype=np.int64)  # coverage row searched about, -1: none
        self._theta = np.zeros(0)  # spiral angle about the claimed estimate, -1: approaching

    def step(self, positions: FloatArray, coverage: CoverageState, active: BoolArray) -> FloatArray:
        positions = np.asarray(positions, dtype=np.float64).reshape(-1, 2)
        active = np.asarray(active, dtype=np.bool_).reshape(-1)
        search = coverage.search
        if search is None:
            return self._claims_step(positions, coverage, active)
        n = positions.shape[0]
        if self._estimate.size != n:
            self._estimate = np.full(n, -1, dtype=np.int64)
            self._theta = np.full(n, -1.0)
        k = search.est_xy.shape[0]
        estimates = np.flatnonzero(~search.row_detection)[:k]
        open_rows = np.zeros(coverage.n_hotspots, dtype=np.bool_)
        live = (search.unfound >= ABANDON_BELOW) & ~search.est_resolved
        open_rows[estimates] = live[: estimates.size]
        open_rows[search.row_detection] = ~coverage.covered[search.row_detection]
        claimed = self._estimate >= 0
        still_open = np.zeros(n, dtype=np.bool_)
        still_open[claimed] = open_rows[self._estimate[claimed]]
        self._estimate[~active | ~still_open] = -1
        desired = positions.copy()
        step = self._final.max_step
        arm = SPACING * 2.0 * search.detect_radius / (2.0 * np.pi)
        for i in np.flatnonzero(active).tolist():
            if self._estimate[i] < 0:
                self._estimate[i] = self._nearest(positions[i], coverage.hotspots_xy, open_rows)
                self._theta[i] = -1.0
            row = int(self._estimate[i])
            if row < 0:
                continue
            centre = coverage.hotspots_xy[row]
            if self._theta[i] < 0.0 or search.row_detection[row]:
                if np.linalg.norm(centre - positions[i]) <= step:
                    self._theta[i] = 0.0
                desired[i] = centre
                continue
            # The angle advances so that the arc flown per step is about one max step.
            radius = max(arm * self._theta[i], step / (2.0 * np.pi))
            self._theta[i] += step / radius
            t = self._theta[i]
            desired[i] = centre + arm * t * np.array([np.cos(t), np.sin(t)])
        return self._final(limit_step(desired, positions, step), positions, active)

    def _claims_step(
        self, positions: FloatArray, coverage: CoverageState, active: BoolArray
    ) -> FloatArray:
        ids = self._table.ids(coverage.hotspots_xy)
        open_rows = np.flatnonzero(~coverage.covered)
        if open_rows.size == 0:
            self._claims.clear()
            return positions.copy()
        open_ids = ids[open_rows]
        targets = self._claims.targets(positions, open_ids, coverage.hotspots_xy[open_rows], active)
        goals = positions.copy()
        going = targets >= 0
        goals[going] = self._table.xy[targets[going]]
        return self._final(goals, positions, active)

    def _nearest(self, here: FloatArray, xy: FloatArray, open_rows: BoolArray) -> int:
        """The nearest open row nobody claimed, else the nearest open row; -1 if none."""
        rows = np.flatnonzero(open_rows)
        if rows.size == 0:
            return -1
        free = rows[~np.isin(rows, self._estimate)]
        pick = free if free.size else rows
        return int(pick[np.argmin(np.linalg.norm(xy[pick] - here, axis=1))])


def make(
    mission: Mission,
    rng: np.random.Generator,
    *,
    levy_weight: float,
    params: Mapping[str, float],
) -> GreedyPlanner:
    """The `greedy` planner; deterministic, so `rng` and `levy_weight` are unused."""
    del rng, levy_weight
    build_params(GreedyParams, params)
    return GreedyPlanner(mission)
