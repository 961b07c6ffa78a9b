"""`abc`: Karaboga's standard Artificial Bee Colony, the paper's first baseline.

Every vehicle is an employed bee with a food source: a point of the grid it
flies toward, at most `max_step` per step. Its fitness is the paper's (the
weight of the open hotspots within r of it). Each step is one ABC cycle:
employed bees try v = x + phi (x - x_k) in one random dimension, onlookers
pick sources with probability proportional to fitness and try the same move,
both with greedy selection, and a source not improved for `abandon_limit`
cycles is abandoned for a random one (a scout), which the vehicle then flies
to. There is no Levy step and no no-hotspot-zone escape: this is the baseline
the paper reports stuck in local optima.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from bee_gcs.coverage import CoverageState
from bee_gcs.mission import Mission
from bee_gcs.optimiser.avoidance import FinalStage
from bee_gcs.optimiser.params import build_params, knob
from bee_gcs.optimiser.spatial import choose, clip_grid, weight_within

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
IntArray = NDArray[np.int64]

NAME = "abc"


@dataclass(frozen=True)
class AbcParams:
    """Knobs of `abc`."""

    fitness_radius: float = knob(
        0.0, lo=0.0, doc="fitness radius r (cells); 0: the mission's cover radius"
    )
    abandon_limit: float = knob(
        20.0, lo=1.0, integer=True, doc="cycles without improvement before a source is abandoned"
    )
    onlookers: float = knob(1.0, lo=0.0, hi=10.0, doc="onlooker bees per employed bee")


def karaboga_candidates(sources: FloatArray, rng: np.random.Generator) -> FloatArray:
    """Karaboga's v_ij = x_ij + phi (x_ij - x_kj): one random dimension j, partner k != i.

    phi ~ U(-1, 1); a lone source has no partner and stays put.
    """
    m = sources.shape[0]
    cand = sources.copy()
    if m < 2:
        return cand
    rows = np.arange(m)
    partner = (rows + rng.integers(1, m, size=m)) % m
    dim = rng.integers(0, sources.shape[1], size=m)
    phi = rng.uniform(-1.0, 1.0, size=m)
    cand[rows, dim] += phi * (sources[rows, dim] - sources[partner, dim])
    return cand


def greedy_select(
    sources: FloatArray,
    fitness: FloatArray,
    which: IntArray,
    cand: FloatArray,
    cand_fitness: FloatArray,
) -> tuple[FloatArray, FloatArray, BoolArray]:
    """Source `which[c]` takes its best candidate if strictly fitter; also the improved mask."""
    sources, fitness = sources.copy(), fitness.copy()
    improved = np.zeros(sources.shape[0], dtype=np.bool_)
    if which.size == 0:
        return sources, fitness, improved
    order = np.lexsort((-cand_fitness, which))  # per source, its best candidate first
    grouped = which[order]
    head = np.empty(order.size, dtype=np.bool_)
    head[0] = True
    np.not_equal(grouped[1:], grouped[:-1], out=head[1:])
    first = order[head]
    win = first[cand_fitness[first] > fitness[which[first]]]
    target = which[win]
    sources[target] = cand[win]
    fitness[target] = cand_fitness[win]
    improved[target] = True
    return sources, fitness, improved


class AbcPlanner:
    """Karaboga's ABC over the paper's coverage fitness; vehicles fly to their food sources."""

    name = NAME

    def __init__(self, mission: Mission, rng: np.random.Generator, params: AbcParams) -> None:
        self._rng = rng
        self._p = params
        self._final = FinalStage.for_mission(mission)
        self._radius = params.fitness_radius or float(mission.cover_radius)
        self._grid_hi = np.array(self._final.grid_shape, dtype=np.float64) - 1.0
        self._sources = np.zeros((0, 2))
        self._trials = np.zeros(0, dtype=np.int64)

    def _random_points(self, count: int) -> FloatArray:
        points: FloatArray = self._rng.uniform(0.0, self._grid_hi, (count, 2))
        return points

    def step(self, positions: FloatArray, coverage: CoverageState, active: BoolArray) -> FloatArray:
        positions = np.asarray(positions, dtype=np.float64)
        active = np.asarray(active, dtype=np.bool_)
        n = positions.shape[0]
        if self._sources.shape[0] != n:
            # Karaboga's initialisation: food sources at random.
            self._sources = self._random_points(n)
            self._trials = np.zeros(n, dtype=np.int64)
        idx = active.nonzero()[0]
        desired = positions.copy()
        open_mask = ~coverage.covered
        open_xy, open_w = coverage.hotspots_xy[open_mask], coverage.weights[open_mask]
        if idx.size and open_xy.shape[0]:
            self._cycle(idx, open_xy, open_w)
            desired[idx] = self._sources[idx]
        return self._final(desired, positions, active)

    def _cycle(self, idx: IntArray, open_xy: FloatArray, open_w: FloatArray) -> None:
        rng, m = self._rng, idx.size
        src = self._sources[idx]
        trials = self._trials[idx]
        f = weight_within(src, open_xy, open_w, self._radius)
        # Employed bees: one candidate per source, kept if strictly fitter.
        cand = clip_grid(karaboga_candidates(src, rng), self._final.grid_shape)
        cand_f = weight_within(cand, open_xy, open_w, self._radius)
        improved = cand_f > f
        src[improved] = cand[improved]
        f[improved] = cand_f[improved]
        trials = trials + 1
        trials[improved] = 0
        # Onlooker bees: P_i = fit_i / sum_j fit_j (uniform while every fitness is 0).
        count = round(self._p.onlookers * m)
        if count:
            chosen = choose(rng, f, count)
            cand = clip_grid(karaboga_candidates(src, rng)[chosen], self._final.grid_shape)
            cand_f = weight_within(cand, open_xy, open_w, self._radius)
            src, f, improved = greedy_select(src, f, chosen, cand, cand_f)
            trials[improved] = 0
        # Scouts: abandoned sources are replaced by random ones.
        abandon = trials >= int(self._p.abandon_limit)
        count = int(np.count_nonzero(abandon))
        if count:
            src[abandon] = self._random_points(count)
            trials[abandon] = 0
        self._sources[idx] = src
        self._trials[idx] = trials


def make(
    mission: Mission,
    rng: np.random.Generator,
    *,
    levy_weight: float,
    params: Mapping[str, float],
) -> AbcPlanner:
    """The `abc` planner; it has no Levy step, so `levy_weight` is unused."""
    del levy_weight
    return AbcPlanner(mission, rng, build_params(AbcParams, params))
