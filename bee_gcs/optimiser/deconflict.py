"""Paths that keep their distance: straight moves checked against each other, and fixed.

The final stage (avoidance.py) keeps the *commanded points* apart; the vehicles
fly the straight lines between where they are and those points, and two lines
may cross (issue 18: two vehicles fanning out from neighbouring launch points
swapped sides 0.2 m apart). Here a move is the segment from a vehicle's
position to its setpoint, and a pair of moves is clear when no point of one
comes within `separation` of any point of the other: the distance between the
two segments. That ignores timing on purpose: vehicles do not fly at the
speeds a plan assumes, so two moves that only cross at different times are
not trusted. A pair already closer than `separation` (two vehicles that launch
side by side) is clear when its moves bring it no closer than it already is.

`deconflict` fixes the moves that are not clear, trying in turn: holding one
vehicle of the pair (the one whose hold clears it), swapping their setpoints
(two vehicles that would cross each other's path to trade places end where
the other was going, so neither crosses), then holding both. Holding every
vehicle is always clear, so it ends. Vehicles not ours to move (`movable`
False) are fixed points at their positions.

Pure numpy on points of any dimension (cells, metres, with or without height):
the same functions serve the survey's moves and any other set of straight
moves (a return to separate landing spots).

`spread_points` is where vehicles launched closer than the separation go first:
each pair pushed apart until none is closer; `deconflict_outward` lets them go
there one at a time, the outer ones first, each move clear of the others.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from bee_gcs.optimiser.spatial import close_pairs, pairs_within

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
IntArray = NDArray[np.int64]

_TINY = 1e-12
_GOLDEN_ANGLE = np.pi * (3.0 - np.sqrt(5.0))
# A pair that starts inside the separation may come this much (a fraction of the
# separation) closer than it started: two neighbours fanning out on diverging courses
# pass within a few per cent less of each other's *starting* points, which the
# timing-free distance counts although they never are there at the same time.
SLACK = 0.05
# spread_points pushes a pair this much further apart than asked, so that pushes shared
# along a row (each vehicle between two others) end beyond the distance, not just short.
_OVERSHOOT = 1.02
_SPREAD_RATE = 0.5
_SPREAD_ROUNDS = 2000  # a row of 20 needs about 600


def segment_distances(a0: FloatArray, a1: FloatArray, b0: FloatArray, b1: FloatArray) -> FloatArray:
    """Row k: the smallest distance between segment a0[k]-a1[k] and segment b0[k]-b1[k].

    Any dimension; a segment may be a point. The closest points by clamped
    parameters (Ericson, Real-Time Collision Detection, 5.1.9), vectorised.
    """
    d1, d2, r = a1 - a0, b1 - b0, a0 - b0
    a = np.einsum("kj,kj->k", d1, d1)
    e = np.einsum("kj,kj->k", d2, d2)
    f = np.einsum("kj,kj->k", d2, r)
    c = np.einsum("kj,kj->k", d1, r)
    b = np.einsum("kj,kj->k", d1, d2)
    a_point, e_point = a <= _TINY, e <= _TINY
    safe_a, safe_e = np.where(a_point, 1.0, a), np.where(e_point, 1.0, e)
    denom = a * e - b * b
    # Non-parallel segments: the closest points of the lines, s clamped to the segment.
    s = np.where(
        denom > _TINY * np.maximum(a * e, _TINY),
        (b * f - c * e) / np.where(denom > 0, denom, 1.0),
        0.0,
    )
    s = np.clip(s, 0.0, 1.0)
    t = (b * s + f) / safe_e
    # t outside [0, 1]: clamp it and recompute s for that end of b.
    s = np.where(
        t < 0.0,
        np.clip(-c / safe_a, 0.0, 1.0),
        np.where(t > 1.0, np.clip((b - c) / safe_a, 0.0, 1.0), s),
    )
    t = np.clip(t, 0.0, 1.0)
    # Degenerate segments (points).
    s = np.where(a_point, 0.0, np.where(e_point, np.clip(-c / safe_a, 0.0, 1.0), s))
    t = np.where(e_point, 0.0, np.where(a_point, np.clip(f / safe_e, 0.0, 1.0), t))
    gap = (a0 + d1 * s[:, None]) - (b0 + d2 * t[:, None])
    result: FloatArray = np.sqrt(np.einsum("kj,kj->k", gap, gap))
    return result


def conflicts(start: FloatArray, end: FloatArray, separation: float) -> tuple[IntArray, FloatArray]:
    """Pairs (i < j) whose moves start -> end are not clear, and how close they come.

    Clear: the moves never come within `separation`, or, for a pair that starts
    inside it, never closer than it already is (less SLACK of the separation).
    """
    start = np.asarray(start, dtype=np.float64)
    end = np.asarray(end, dtype=np.float64)
    if start.shape[0] < 2 or separation <= 0.0:
        return np.zeros((0, 2), dtype=np.int64), np.zeros(0)
    # Two moves can only meet if their starts are within both lengths plus the separation.
    reach = float(np.sqrt(np.einsum("kj,kj->k", end - start, end - start)).max(initial=0.0))
    pairs = pairs_within(start[:, :2], 2.0 * reach + separation)
    if pairs.shape[0] == 0:
        return pairs, np.zeros(0)
    i, j = pairs[:, 0], pairs[:, 1]
    gap = segment_distances(start[i], end[i], start[j], end[j])
    now = np.sqrt(np.einsum("kj,kj->k", start[i] - start[j], start[i] - start[j]))
    allowed = np.minimum(separation, now - SLACK * separation)
    bad = gap < allowed
    return pairs[bad], gap[bad]


def deconflict(
    start: FloatArray, end: FloatArray, movable: BoolArray, separation: float
) -> FloatArray:
    """Setpoints whose moves from `start` are pairwise clear (see the module docstring).

    `end[k]` is kept where vehicle k's move is clear; otherwise it holds
    (`start[k]`) or takes its partner's setpoint. Rows not `movable` hold.
    """
    start = np.asarray(start, dtype=np.float64)
    out = np.where(np.asarray(movable, dtype=np.bool_)[:, None], end, start).astype(np.float64)
    movable = np.asarray(movable, dtype=np.bool_)
    swapped = np.zeros(start.shape[0], dtype=np.bool_)
    # Each pass changes at least one vehicle for good (a hold) or swaps a pair once.
    for _ in range(2 * start.shape[0] + 1):
        pairs, gaps = conflicts(start, out, separation)
        if pairs.shape[0] == 0:
            return out
        i, j = (int(v) for v in pairs[int(np.argmin(gaps))])
        out = _resolve(start, out, i, j, movable, swapped, separation)
    return out


def _resolve(
    start: FloatArray,
    end: FloatArray,
    i: int,
    j: int,
    movable: BoolArray,
    swapped: BoolArray,
    separation: float,
) -> FloatArray:
    """The first remedy that clears both vehicles of pair (i, j) against everyone."""
    moving = [k for k in (i, j) if movable[k] and np.any(end[k] != start[k])]
    # Hold the one whose move is shorter first: the least progress lost.
    moving.sort(key=lambda k: float(np.linalg.norm(end[k] - start[k])))
    tries: list[tuple[bool, FloatArray]] = []
    for k in moving:
        held = end.copy()
        held[k] = start[k]
        tries.append((False, held))
    if len(moving) == 2 and not (swapped[i] or swapped[j]):
        traded = end.copy()
        traded[[i, j]] = end[[j, i]]
        tries.append((True, traded))
    for swap, candidate in tries:
        if not _involved(start, candidate, (i, j), separation):
            if swap:  # once per call: a swap undone by the next would never end
                swapped[[i, j]] = True
            return candidate
    both = end.copy()
    for k in moving:
        both[k] = start[k]
    return both


def _involved(start: FloatArray, end: FloatArray, who: tuple[int, int], separation: float) -> bool:
    """Whether any of `who` is still in a conflict."""
    pairs, _ = conflicts(start, end, separation)
    return bool(np.isin(pairs, who).any())


def closing_pairs(
    xyz: FloatArray, velocity: FloatArray, limit: float, horizon_s: float
) -> tuple[IntArray, FloatArray, FloatArray]:
    """Pairs (i < j) within `limit` now, or within it before `horizon_s` on their velocities.

    Returns the pairs, their distances now, and their closest distances over the
    horizon (straight-line extrapolation: what the next seconds hold if nobody acts).
    """
    xyz = np.asarray(xyz, dtype=np.float64)
    velocity = np.asarray(velocity, dtype=np.float64)
    empty = np.zeros((0, 2), dtype=np.int64), np.zeros(0), np.zeros(0)
    if xyz.shape[0] < 2 or limit <= 0.0:
        return empty
    speed = float(np.sqrt(np.einsum("kj,kj->k", velocity, velocity)).max(initial=0.0))
    pairs = pairs_within(xyz[:, :2], limit + 2.0 * speed * horizon_s)
    if pairs.shape[0] == 0:
        return empty
    i, j = pairs[:, 0], pairs[:, 1]
    now = xyz[i] - xyz[j]
    ahead = now + (velocity[i] - velocity[j]) * horizon_s
    # The relative motion over the horizon is one straight segment: its nearest point to 0.
    closest = segment_distances(now, ahead, np.zeros_like(now), np.zeros_like(now))
    dist = np.sqrt(np.einsum("kj,kj->k", now, now))
    bad = np.minimum(dist, closest) < limit
    return pairs[bad], dist[bad], closest[bad]


def escape_points(
    xy: FloatArray, pairs: IntArray, movable: BoolArray, distance: float
) -> FloatArray:
    """Where each vehicle of `pairs` should hold: where it is, pushed apart to `distance`.

    A pair closer than `distance` is pushed apart along the line between them (a
    fixed direction per pair when they are one above the other), half each when
    both are `movable`, all of it by the movable one otherwise. Horizontal only.
    """
    xy = np.asarray(xy, dtype=np.float64)
    out = xy.copy()
    for a, b in pairs.tolist():
        away = xy[a] - xy[b]
        gap = float(np.hypot(away[0], away[1]))
        if gap < _TINY:
            angle = _GOLDEN_ANGLE * (a * 131 + b)
            away, gap = np.array([np.cos(angle), np.sin(angle)]), 0.0
        else:
            away = away / gap
        short = max(0.0, distance - gap)
        share = 0.5 if movable[a] and movable[b] else 1.0
        if movable[a]:
            out[a] += away * short * share
        if movable[b]:
            out[b] -= away * short * share
    return out


def spread_points(xy: FloatArray, movable: BoolArray, distance: float) -> FloatArray:
    """Points near `xy` with every pair at least `distance` apart: each pair closer is
    pushed apart (`escape_points`), half of the way a round, until none is; rows not
    `movable` stay. Half-way rounds keep a row in its order (full pushes summed over many
    neighbours throw one past the next). Two fixed points too close stay so.
    """
    out = np.asarray(xy, dtype=np.float64).copy()
    movable = np.asarray(movable, dtype=np.bool_)
    for _ in range(_SPREAD_ROUNDS):
        pairs, _ = close_pairs(out, distance)
        pairs = pairs[movable[pairs].any(axis=1)]
        if pairs.shape[0] == 0:
            break
        out += _SPREAD_RATE * (escape_points(out, pairs, movable, _OVERSHOOT * distance) - out)
    return out


def deconflict_outward(
    start: FloatArray, end: FloatArray, movable: BoolArray, separation: float
) -> FloatArray:
    """Setpoints whose moves from `start` are pairwise clear, taken one vehicle at a time.

    Each movable vehicle in turn, the farthest from the movers' centroid first, takes its
    move if it is clear of every move taken so far and of everyone else where they are;
    else it holds. For a crowd spreading out (`spread_points`): the outer ones go first,
    the inner ones follow as room opens. `deconflict` fixes one pair at a time and, in a
    row of vehicles each too close to the next, holds them all.
    """
    start = np.asarray(start, dtype=np.float64)
    movable = np.asarray(movable, dtype=np.bool_)
    out = start.copy()
    if not movable.any():
        return out
    centre = start[movable].mean(axis=0)
    order = np.argsort(-np.linalg.norm(start - centre, axis=1), kind="stable")
    for k in order.tolist():
        if not movable[k]:
            continue
        candidate = out.copy()
        candidate[k] = end[k]
        pairs, _ = conflicts(start, candidate, separation)
        if not (pairs == k).any():
            out = candidate
    return out
