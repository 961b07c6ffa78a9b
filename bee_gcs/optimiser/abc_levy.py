"""The paper's hybrid Artificial Bee Colony + Levy flight planner (Algorithm 1).

Every vehicle is a bee and its position is Algorithm 1's x_i. One planning
step runs one iteration of the while loop; docs/ALGORITHM.md maps every line
of Algorithm 1 to this module and gives the reasons for each reading of it.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from bee_gcs.coverage import CoverageState
from bee_gcs.mission import Mission
from bee_gcs.optimiser.abc import greedy_select
from bee_gcs.optimiser.avoidance import FinalStage, escape_targets, repel
from bee_gcs.optimiser.levy import BETA_MAX, BETA_MIN, levy_steps
from bee_gcs.optimiser.params import build_params, knob
from bee_gcs.optimiser.spatial import (
    choose,
    clip_grid,
    limit_step,
    nearest,
    nearest_other,
    weight_within,
)

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
IntArray = NDArray[np.int64]

NAME = "abc-levy"


@dataclass(frozen=True)
class AbcLevyParams:
    """Knobs of `abc-levy`. Radii are in cells; a radius of 0 means its documented default."""

    levy_weight: float = knob(3.0, lo=0.0, doc="lambda, the paper's LevyWeight")
    levy_beta: float = knob(
        1.5, lo=BETA_MIN, hi=BETA_MAX, doc="Levy stability index in |v|^(-1/beta)"
    )
    alpha: float = knob(0.3, lo=0.0, hi=1.0, doc="pull of low-fitness bees toward x_best")
    beta: float = knob(0.1, lo=0.0, hi=1.0, doc="push of a high-fitness bee off its neighbour")
    safe_radius: float = knob(2.0, lo=0.0, doc="step 4 safe-zone radius r (cells)")
    fitness_radius: float = knob(
        0.0, lo=0.0, doc="step 6 fitness radius r (cells); 0: the mission's cover radius"
    )
    best_known: float = knob(
        0.0,
        lo=0.0,
        hi=1.0,
        integer=True,
        doc="x_best of step 3: 0 the swarm's best remembered position, "
        "1 the nearest of the richest open hotspots",
    )
    zone_radius: float = knob(
        0.0, lo=0.0, doc="no-hotspot-zone threshold radius (cells); 0: twice the cover radius"
    )
    onlookers: float = knob(1.0, lo=0.0, hi=10.0, doc="onlooker bees per employed bee")
    stagnation_limit: float = knob(
        20.0, lo=1.0, integer=True, doc="steps without a new hotspot before a bee scouts"
    )


class AbcLevyPlanner:
    """Algorithm 1 with the Results section's extras (APF, zone escape, MaxStepSize)."""

    name = NAME

    def __init__(self, mission: Mission, rng: np.random.Generator, params: AbcLevyParams) -> None:
        self._rng = rng
        self._p = params
        self._final = FinalStage.for_mission(mission)
        self._cover_radius = float(mission.cover_radius)
        self._fitness_radius = params.fitness_radius or self._cover_radius
        self._zone_radius = params.zone_radius or 2.0 * self._cover_radius
        self._n = -1
        self._trials = np.zeros(0, dtype=np.int64)
        self._scouting = np.zeros(0, dtype=np.bool_)
        self._scout_xy = np.zeros((0, 2))
        self._covered = np.zeros(0, dtype=np.int64)
        self._coverage_key = (-1, -1)
        self._best_xy = np.zeros((0, 2))
        self._grid_hi = np.array(self._final.grid_shape, dtype=np.float64) - 1.0

    def _reset(self, positions: FloatArray) -> None:
        n = positions.shape[0]
        self._n = n
        self._trials = np.zeros(n, dtype=np.int64)
        self._scouting = np.zeros(n, dtype=np.bool_)
        self._scout_xy = positions.copy()
        self._covered = np.zeros(n, dtype=np.int64)
        self._coverage_key = (-1, -1)
        self._best_xy = positions.copy()

    def _fitness(self, points: FloatArray, open_xy: FloatArray, open_w: FloatArray) -> FloatArray:
        """Step 6: f(x) = sum of w_k over the open (unvisited) hotspots within r of x."""
        return weight_within(points, open_xy, open_w, self._fitness_radius)

    def step(self, positions: FloatArray, coverage: CoverageState, active: BoolArray) -> FloatArray:
        positions = np.asarray(positions, dtype=np.float64)
        active = np.asarray(active, dtype=np.bool_)
        if positions.shape[0] != self._n:
            self._reset(positions)
        idx = active.nonzero()[0]
        desired = positions.copy()
        open_mask = ~coverage.covered
        open_xy, open_w = coverage.hotspots_xy[open_mask], coverage.weights[open_mask]
        if idx.size and open_xy.shape[0]:
            desired[idx] = self._forage(idx, positions[idx], coverage, open_xy, open_w)
        return self._final(desired, positions, active)

    def _forage(
        self,
        idx: IntArray,
        x: FloatArray,
        coverage: CoverageState,
        open_xy: FloatArray,
        open_w: FloatArray,
    ) -> FloatArray:
        """One iteration of Algorithm 1's while loop for the active bees at `x`."""
        p, rng, m = self._p, self._rng, idx.size
        scouting = self._scouts(idx, x, coverage)
        escaping, escape_xy = escape_targets(x, open_xy, self._zone_radius)
        escaping &= ~scouting
        self._trials[idx[escaping]] = 0  # heading for a hotspot is progress, not stagnation

        # Employed bee phase. 1-2: Levy step, then the boundary clamp.
        y = clip_grid(
            x + levy_steps(rng, m, weight=p.levy_weight, beta=p.levy_beta), self._final.grid_shape
        )
        # 3: exploitation for high-fitness bees, exploration for the others. One
        # fitness evaluation serves the new points and the remembered best ones.
        memory = self._best_xy[idx]
        both = self._fitness(np.concatenate((y, memory)), open_xy, open_w)
        f, memory_f = both[:m], both[m:]
        y = self._balance(y, f, memory, memory_f, open_xy, open_w)
        # The Results section's extras override the foraging move: leave an empty
        # zone toward the nearest open hotspot; a scout flies to its random point.
        y[escaping] = escape_xy[escaping]
        if np.count_nonzero(scouting):
            y[scouting] = self._scout_xy[idx[scouting]]
        y = clip_grid(limit_step(y, x, self._final.max_step), self._final.grid_shape)
        # 4: safe-zone repulsion between bees closer than r.
        if p.safe_radius > 0.0:
            repelled = repel(y, p.safe_radius, rng)
            if repelled is not y:  # else no pair was within r, and y is inside the grid already
                y = clip_grid(repelled, self._final.grid_shape)
        # Onlooker bee phase. 5-6: Levy candidates for sources drawn by fitness, kept if better.
        y, f = self._onlookers(y, x, ~scouting, open_xy, open_w)
        # Each bee remembers its best-known position, re-scored every step as hotspots close.
        better = f > memory_f
        self._best_xy[idx[better]] = y[better]
        return y

    def _scouts(self, idx: IntArray, x: FloatArray, coverage: CoverageState) -> BoolArray:
        """Scout phase: a bee whose coverage stagnates flies toward a random point."""
        key = (coverage.n_hotspots, coverage.n_covered)
        if key != self._coverage_key:
            # Recount who covered what only when coverage changed.
            self._coverage_key = key
            by = coverage.covered_by
            counts = np.bincount(by[by >= 0], minlength=self._n)[: self._n]
            gained = counts[idx] > self._covered[idx]
            self._covered[idx] = counts[idx]
            trials = self._trials[idx] + 1
            trials[gained] = 0
            scouting = self._scouting[idx] & ~gained
        else:  # the usual step: nobody gained, so nobody's flight is cut short
            trials = self._trials[idx] + 1
            scouting = self._scouting[idx]
        # Reached: the scout's flight ends once its random point is within one step.
        if np.count_nonzero(scouting):
            d = self._scout_xy[idx] - x
            done = scouting & (np.hypot(d[:, 0], d[:, 1]) <= self._final.max_step)
        else:
            done = scouting
        start = trials >= int(self._p.stagnation_limit)
        start &= ~scouting
        count = int(np.count_nonzero(start))
        if count:
            self._scout_xy[idx[start]] = self._rng.uniform(0.0, self._grid_hi, (count, 2))
            trials[start] = 0
        self._trials[idx] = trials
        scouting = (scouting & ~done) | start
        self._scouting[idx] = scouting
        flying: BoolArray = scouting | done
        return flying

    def _balance(
        self,
        y: FloatArray,
        f: FloatArray,
        memory: FloatArray,
        memory_f: FloatArray,
        open_xy: FloatArray,
        open_w: FloatArray,
    ) -> FloatArray:
        """Step 3: x_i += beta (x_i - x_j) if high fitness, else x_i += alpha (x_best - x_i).

        Updates `y` in place and returns it.
        """
        # np.add.reduce / m is f.mean() to the bit, without its Python wrapper.
        high = (f > 0.0) & (f >= np.add.reduce(f) / f.size)
        hi_idx = high.nonzero()[0]
        if hi_idx.size >= 2:
            dist, j = nearest_other(y[hi_idx])
            near = dist <= 2.0 * self._fitness_radius  # their fitness discs overlap
            src = hi_idx[near]
            y[src] += self._p.beta * (y[src] - y[hi_idx[j[near]]])
        low = ~high
        if int(self._p.best_known) == 1:
            # The hotspots are known: the best-known positions are the open hotspots
            # with the most open weight within r; each bee takes the nearest of them.
            richness = self._fitness(open_xy, open_xy, open_w)
            richest = open_xy[richness >= richness.max() - 1e-9]
            _, near_idx = nearest(y[low], richest)
            y[low] += self._p.alpha * (richest[near_idx] - y[low])
            return y
        # The swarm's best-known position: the best remembered point by current fitness.
        k = int(memory_f.argmax())
        if memory_f[k] > 0.0:
            y[low] += self._p.alpha * (memory[k] - y[low])
        return y

    def _onlookers(
        self,
        y: FloatArray,
        x: FloatArray,
        eligible: BoolArray,
        open_xy: FloatArray,
        open_w: FloatArray,
    ) -> tuple[FloatArray, FloatArray]:
        """Steps 5-6: onlookers pick sources with probability proportional to fitness.

        Each draws a Levy candidate about its source; the source's bee takes the
        best candidate if its reachable point (one step from the vehicle) has a
        higher fitness (greedy acceptance). Returns the points and their fitness.
        """
        p, rng = self._p, self._rng
        f = self._fitness(y, open_xy, open_w)
        sources = eligible.nonzero()[0]
        count = round(p.onlookers * sources.size)
        if count == 0:
            return y, f
        chosen = sources[choose(rng, f[sources], count)]
        step = levy_steps(rng, count, weight=p.levy_weight, beta=p.levy_beta)
        cand = clip_grid(
            limit_step(y[chosen] + step, x[chosen], self._final.max_step), self._final.grid_shape
        )
        cand_f = self._fitness(cand, open_xy, open_w)
        y, f, _ = greedy_select(y, f, chosen, cand, cand_f)
        return y, f


def make(
    mission: Mission,
    rng: np.random.Generator,
    *,
    levy_weight: float,
    params: Mapping[str, float],
) -> AbcLevyPlanner:
    """The `abc-levy` planner; `params` are `AbcLevyParams` knobs."""
    return AbcLevyPlanner(
        mission, rng, build_params(AbcLevyParams, {"levy_weight": levy_weight, **params})
    )
