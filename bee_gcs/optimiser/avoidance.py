"""The final stage of every planner: collision avoidance, the step limit and the grid.

Artificial potential field: every pair of setpoints closer than the safe
separation d feels the repulsive potential U = k/2 (d - |c_i - c_j|)^2. Each
iteration takes the gradient step that would exactly cancel each pair's
violation (half to each side, the full amount against a fixed obstacle),
summed over a vehicle's violated pairs, then projects every setpoint back
onto its reachable set (the disc of `max_step` about its position, inside the
grid). That is projected gradient descent on U, which converges to a feasible
set of setpoints when one exists nearby.

Where the field stalls (vehicles pressed against a wall or into a corner of
the grid), the crowded vehicles are seated one by one on the nearest free
point of a sunflower lattice within their reach. If violations still remain,
every vehicle in a violated pair whose own position is clear of every other
vehicle by d holds its position; holding is always collision-free for such
vehicles, so the result is at least d apart whenever the positions
themselves are.

Vehicles that start co-located (the whole swarm launches from
`mission.start`) have no clear position. A pair at exactly the same point is
pushed apart along a fixed direction per pair (the golden angle times the
pair's index), so a small swarm fans out in its first step without drawing on
the planner's random stream; a large one (more than 64) is first spread on a
sunflower about the common point, as n coincident points are n^2 / 2 pairs.

Inactive vehicles are fixed obstacles at their last position: a vehicle whose
link is lost may still be flying there.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from bee_gcs.area import Area
from bee_gcs.detour import Detour
from bee_gcs.mission import Mission, SearchArea
from bee_gcs.optimiser.spatial import clip_grid, limit_step, nearest, pairs_within, unit

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

_GOLDEN_ANGLE = np.pi * (3.0 - np.sqrt(5.0))
_ITERATIONS = 30
# Above this many vehicles, identical commands are fanned out on a sunflower
# before the field runs: n coincident points are n^2 / 2 pairs, and the dense
# path below this size resolves them as cheaply by itself.
_SPREAD_ABOVE = 64
# Seating vehicles one by one costs O(n) each; past this many crowded vehicles
# the swarm is too dense to seat in one step and the field's result stands.
_SEAT_AT_MOST = 64
# Lattice points tried at a time when seating one vehicle, nearest first.
_SEAT_BLOCK = 32
# Resolve each pair to 1 % beyond d: against a wall the field converges
# geometrically, and it stops as soon as no pair is inside d.
_MARGIN = 1.01


@dataclass(frozen=True)
class FinalStage:
    """`finalise` bound to one mission's step limit, grid and safe separation (in cells)."""

    max_step: float
    grid_shape: tuple[int, int]
    min_separation: float
    area: Area | None = None  # the search area's polygon, None: the grid alone
    detour: Detour | None = None  # the way round its holes and notches

    @classmethod
    def for_mission(cls, mission: Mission) -> FinalStage:
        area, detour = (None, None) if mission.search_area is None else _detour_of(mission)
        return cls(
            max_step=float(mission.max_step),
            grid_shape=(mission.grid.size_x, mission.grid.size_y),
            min_separation=mission.safety.min_separation_m / mission.grid.cell_m,
            area=area,
            detour=detour,
        )

    def __call__(self, desired: FloatArray, positions: FloatArray, active: BoolArray) -> FloatArray:
        if self.area is not None:
            # Desired points into the polygon first, so the field works on reachable points; a
            # goal behind a hole or a notch becomes the first leg of the way round it, and a
            # move that still leaves the area stops where it would exit.
            desired = self.area.project(desired)
            if self.detour is not None:
                desired = self.detour.first_legs(positions, desired)
        out = finalise(
            desired,
            positions,
            active,
            max_step=self.max_step,
            grid_shape=self.grid_shape,
            min_separation=self.min_separation,
        )
        return out if self.area is None else self.area.clamp_moves(positions, out)


def _detour_of(mission: Mission) -> tuple[Area, Detour]:
    """The area and its visibility graph, built once per area: every planner of a mission (and
    the nested ones of `abc-search`) makes its own final stage."""
    grid_max = (float(mission.grid.size_x - 1), float(mission.grid.size_y - 1))
    return _area_and_detour(grid_max, mission.search_area)


@functools.lru_cache(maxsize=8)
def _area_and_detour(
    grid_max: tuple[float, float], polygon: SearchArea | None
) -> tuple[Area, Detour]:
    area = Area.of(grid_max, polygon)
    return area, Detour.of(area)


def finalise(
    desired: FloatArray,
    positions: FloatArray,
    active: BoolArray,
    *,
    max_step: float,
    grid_shape: tuple[int, int],
    min_separation: float,
) -> FloatArray:
    """Setpoints from desired points: within `max_step`, inside the grid, `min_separation` apart.

    Inactive vehicles get their own position. All distances are in cells.
    """
    positions = np.asarray(positions, dtype=np.float64)
    desired = np.asarray(desired, dtype=np.float64)
    active = np.asarray(active, dtype=np.bool_)
    everyone = np.count_nonzero(active) == active.size
    if everyone:  # the usual case, without the index bookkeeping
        pos, obstacles = positions, positions[:0]
        cmd = clip_grid(limit_step(desired, pos, max_step), grid_shape)
    else:
        idx = active.nonzero()[0]
        if idx.size == 0:
            return positions.copy()
        pos, obstacles = positions[idx], positions[~active]
        cmd = clip_grid(limit_step(desired[idx], pos, max_step), grid_shape)
    if min_separation > 0.0 and cmd.shape[0] + obstacles.shape[0] >= 2:
        if cmd.shape[0] > _SPREAD_ABOVE:
            cmd = _fan_out(cmd, pos, max_step, grid_shape, min_separation)
        cmd = _separate(cmd, pos, obstacles, max_step, grid_shape, min_separation)
    if everyone:
        return cmd
    out = positions.copy()
    out[idx] = cmd
    return out


def _separate(
    cmd: FloatArray,
    pos: FloatArray,
    obstacles: FloatArray,
    max_step: float,
    grid_shape: tuple[int, int],
    min_separation: float,
) -> FloatArray:
    m = cmd.shape[0]
    target = min_separation * _MARGIN
    for _ in range(_ITERATIONS):
        points = np.concatenate((cmd, obstacles)) if obstacles.shape[0] else cmd
        pairs = _movable_pairs(points, m, min_separation)
        if pairs.shape[0] == 0:
            return cmd
        push = _pushes(points, pairs, m, target)
        cmd = clip_grid(limit_step(cmd + push, pos, max_step), grid_shape)
    cmd = _place_one_by_one(cmd, pos, obstacles, max_step, grid_shape, min_separation)
    return _hold_clear(cmd, pos, obstacles, min_separation)


# Directions a swarm can fan out into from a point on the grid's boundary:
# (first angle, span) by which edges the point is on (1 left, 2 right, 4 bottom, 8 top).
_SECTORS = {
    0: (0.0, 2.0 * np.pi),
    1: (-0.5 * np.pi, np.pi),
    2: (0.5 * np.pi, np.pi),
    4: (0.0, np.pi),
    8: (np.pi, np.pi),
    5: (0.0, 0.5 * np.pi),
    6: (0.5 * np.pi, 0.5 * np.pi),
    9: (1.5 * np.pi, 0.5 * np.pi),
    10: (np.pi, 0.5 * np.pi),
}


def _fan_out(
    cmd: FloatArray,
    pos: FloatArray,
    max_step: float,
    grid_shape: tuple[int, int],
    min_separation: float,
) -> FloatArray:
    """Identical commands spread on a sunflower about their point, about 1.15 d apart.

    On the grid's edge or in a corner the sunflower is squeezed into the
    half or quarter disc that lies inside the grid, at the same density.
    """
    _, group, counts = np.unique(cmd, axis=0, return_inverse=True, return_counts=True)
    group = group.reshape(-1)
    if counts.max() == 1:
        return cmd
    order = np.argsort(group, kind="stable")
    first = np.cumsum(counts) - counts
    rank = np.empty(cmd.shape[0], dtype=np.float64)
    rank[order] = np.arange(cmd.shape[0]) - first[group[order]]
    hi = np.array([grid_shape[0] - 1, grid_shape[1] - 1], dtype=np.float64)
    edges = (
        (cmd[:, 0] <= 0.0) * 1
        + (cmd[:, 0] >= hi[0]) * 2
        + (cmd[:, 1] <= 0.0) * 4
        + (cmd[:, 1] >= hi[1]) * 8
    )
    sector = np.array([_SECTORS.get(int(e), _SECTORS[0]) for e in range(16)])[edges]
    start, span = sector[:, 0], sector[:, 1]
    # Vogel's sunflower: radius 0.65 d sqrt(k) puts neighbours about 1.15 d apart.
    radius = 0.65 * min_separation * np.sqrt(rank * (2.0 * np.pi / span))
    angle = start + np.mod(_GOLDEN_ANGLE * rank, 2.0 * np.pi) * (span / (2.0 * np.pi))
    offset = np.stack([radius * np.cos(angle), radius * np.sin(angle)], axis=1)
    return clip_grid(limit_step(cmd + offset, pos, max_step), grid_shape)


def _place_one_by_one(
    cmd: FloatArray,
    pos: FloatArray,
    obstacles: FloatArray,
    max_step: float,
    grid_shape: tuple[int, int],
    min_separation: float,
) -> FloatArray:
    """Vehicles the field left crowded (against a wall, in a corner) are seated in turn.

    Each takes the reachable point nearest its command that is clear of every
    point already seated, from a sunflower lattice about its position.
    """
    m = cmd.shape[0]
    pairs = _movable_pairs(np.vstack([cmd, obstacles]), m, min_separation)
    if pairs.shape[0] == 0:
        return cmd
    crowded = np.zeros(m + obstacles.shape[0], dtype=np.bool_)
    crowded[pairs.ravel()] = True
    crowded = crowded[:m]
    if np.count_nonzero(crowded) > _SEAT_AT_MOST:
        return cmd
    cmd = cmd.copy()
    seated = np.vstack([cmd[~crowded], obstacles])
    lattice = _sunflower(min_separation, max_step)
    limit = (min_separation * _MARGIN) ** 2
    # Every candidate is within max_step of the vehicle's position, so only seated
    # points within max_step + d of it can be too close (one cell of slack for
    # rounding). Measured: abc-levy's first 60 steps at 1,000 vehicles x 1,000
    # hotspots took 5.0 s of CPU against every seated point, 1.6 s with this filter.
    reach_sq = (max_step + min_separation * _MARGIN + 1.0) ** 2
    for i in np.flatnonzero(crowded):
        cand = clip_grid(limit_step(pos[i] + lattice, pos[i], max_step), grid_shape)
        cand = np.vstack([cmd[i], cand])
        off = seated - pos[i]
        near = seated[np.einsum("pj,pj->p", off, off) <= reach_sq]
        cmd[i] = _nearest_clear(cand, cmd[i], near, limit)
        seated = np.vstack([seated, cmd[i]])
    return cmd


def _nearest_clear(
    cand: FloatArray, want: FloatArray, near: FloatArray, limit: float
) -> FloatArray:
    """The candidate nearest `want` (the first such) with every `near` point >= sqrt(limit) away.

    `want` itself when none is. Candidates are tried nearest first, a block at a
    time: the first clear one is almost always in the first block, so the
    distances to the other ~1,600 lattice points are never computed.
    """
    cost = ((cand - want) ** 2).sum(axis=1)
    order = np.argsort(cost, kind="stable")  # equal costs keep their order, as argmin would
    for start in range(0, order.size, _SEAT_BLOCK):
        block = order[start : start + _SEAT_BLOCK]
        d2 = ((cand[block][:, None, :] - near[None, :, :]) ** 2).sum(axis=2)
        ok = np.all(d2 >= limit, axis=1)
        if ok.any():
            clear: FloatArray = cand[block[int(ok.argmax())]]
            return clear
    return want


_MAX_LATTICE = 4000


def _sunflower(spacing: float, radius: float) -> FloatArray:
    """Vogel's sunflower lattice: points about `spacing` / 4 apart filling a disc of `radius`."""
    # The cap applies before squaring: a separation of 1e-159 m must not overflow a float.
    ratio = 4.0 * radius / spacing
    count = (
        _MAX_LATTICE if ratio > math.sqrt(_MAX_LATTICE) else min(_MAX_LATTICE, int(ratio**2) + 1)
    )
    k = np.arange(count, dtype=np.float64)
    r = radius * np.sqrt((k + 0.5) / count)
    angle = _GOLDEN_ANGLE * k
    points: FloatArray = np.stack([r * np.cos(angle), r * np.sin(angle)], axis=1)
    return points


def _movable_pairs(points: FloatArray, m: int, radius: float) -> NDArray[np.int64]:
    """Pairs closer than `radius` with at least one of the first `m` (movable) points."""
    pairs = pairs_within(points, radius)
    if pairs.shape[0] == 0 or points.shape[0] == m:  # no obstacles: every pair is movable
        return pairs
    return pairs[pairs[:, 0] < m]  # pairs are (i < j): i >= m means two obstacles


def _pushes(points: FloatArray, pairs: NDArray[np.int64], m: int, target: float) -> FloatArray:
    """The gradient step of the pair potential for the first `m` (movable) points.

    Summed, not averaged, over a vehicle's pairs: a point pulled from all sides
    (a whole swarm wanting one spot) then separates in a few iterations, and
    repulsion alone cannot oscillate back into a violation.
    """
    a, b = pairs[:, 0], pairs[:, 1]
    direction, dist = unit(points[a] - points[b])
    coincident = dist < 1e-9
    if np.any(coincident):
        # Fixed per-pair directions fan a co-located swarm out deterministically.
        key = a * 131 + b
        angle = _GOLDEN_ANGLE * key[coincident].astype(np.float64)
        direction[coincident] = np.stack([np.cos(angle), np.sin(angle)], axis=1)
    b_movable = b < m  # a < b, so a fixed obstacle can only be b
    share = np.where(b_movable, 0.5, 1.0)
    delta = direction * ((target - dist) * share)[:, None]
    result: FloatArray = _pair_sums(points.shape[0], a, b, delta)[:m]
    return result


def _hold_clear(
    cmd: FloatArray, pos: FloatArray, obstacles: FloatArray, min_separation: float
) -> FloatArray:
    """Vehicles left in a violated pair hold their position if it is clear of everyone."""
    m = cmd.shape[0]
    all_pos = np.vstack([pos, obstacles])
    crowded = np.zeros(all_pos.shape[0], dtype=np.bool_)
    close = pairs_within(all_pos, min_separation)
    crowded[close.ravel()] = True
    clear = ~crowded[:m]
    cmd = cmd.copy()
    for _ in range(m):
        pairs = _movable_pairs(np.vstack([cmd, obstacles]), m, min_separation)
        involved = np.zeros(m + obstacles.shape[0], dtype=np.bool_)
        involved[pairs.ravel()] = True
        hold = involved[:m] & clear & np.any(cmd != pos, axis=1)
        if not np.any(hold):
            break
        cmd[hold] = pos[hold]
    return cmd


def repel(points: FloatArray, radius: float, rng: np.random.Generator) -> FloatArray:
    """Algorithm 1 step 4: each point closer than `radius` to another moves `radius` away from it.

    x_i <- x_i + r (x_i - x_j) / |x_i - x_j| for every j with |x_i - x_j| < r,
    summed over j; a coincident pair separates along a random direction.
    Returns `points` itself (not a copy) when no pair is closer than `radius`.
    """
    pairs = pairs_within(points, radius)
    if pairs.shape[0] == 0:
        return points
    a, b = pairs[:, 0], pairs[:, 1]
    direction, dist = unit(points[a] - points[b])
    coincident = dist < 1e-9
    if np.any(coincident):
        angle = rng.uniform(0.0, 2.0 * np.pi, int(np.count_nonzero(coincident)))
        direction[coincident] = np.stack([np.cos(angle), np.sin(angle)], axis=1)
    result: FloatArray = points + _pair_sums(points.shape[0], a, b, radius * direction)
    return result


def _pair_sums(n: int, a: NDArray[np.int64], b: NDArray[np.int64], delta: FloatArray) -> FloatArray:
    """Row k: the sum of delta[p] over pairs with a[p] = k, minus that over pairs with b[p] = k.

    The same sums, in the same order, as np.add.at(push, a, delta) then
    np.add.at(push, b, -delta); bincount is 3x faster on the ~500,000 pairs of
    a launch of 1,000 coincident vehicles.
    """
    index = np.concatenate((a, b))
    push = np.empty((n, 2))
    for k in range(2):
        push[:, k] = np.bincount(index, np.concatenate((delta[:, k], -delta[:, k])), minlength=n)
    return push


def escape_targets(
    points: FloatArray, hotspots_xy: FloatArray, zone_radius: float
) -> tuple[BoolArray, FloatArray]:
    """The Results section's no-hotspot-zone rule.

    A point with no open hotspot within `zone_radius` must leave its zone
    toward the nearest open hotspot: returns that mask and those hotspots.
    """
    if hotspots_xy.shape[0] == 0:
        return np.zeros(points.shape[0], dtype=np.bool_), points
    dist, idx = nearest(points, hotspots_xy)
    return dist > zone_radius, hotspots_xy[idx]
