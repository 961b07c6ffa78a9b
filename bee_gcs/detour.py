"""The way round the search area's holes and notches: a shortest path's first leg. Pure numpy.

A move whose straight segment would leave the area (enter a hole, cut a notch
of the exterior) is replaced by the first leg of the shortest path to its
goal over a visibility graph: the rings' vertices, each pushed `margin` cells
away from what it bounds (out of a hole, into the exterior), joined where the
segment between them stays inside the area. All-pairs shortest paths
(Floyd-Warshall) are computed once per mission,
so a query only finds the vertices its start and goal see. Without a path
(the goal in another part of the area) the move is left to the area's clamp.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from bee_gcs.area import Area

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

# Vertices are pushed this far (cells) from their ring: a path keeps clear of a hole's corner.
MARGIN = 0.5
# A vertex pushed out of a sharp corner moves at most this many margins.
_MITRE_LIMIT = 3.0
# Points a segment is checked at besides the crossing test: a segment through a ring's vertex
# crosses no edge properly yet may run inside.
_SAMPLES = 8
# A vertex this close to a start is where the vehicle is: it is not a leg of its path.
_AT = 1e-6


@dataclass(frozen=True)
class Detour:
    """The visibility graph of one search area, with its shortest paths."""

    area: Area
    nodes: FloatArray  # (k, 2) pushed vertices inside the area
    dist: FloatArray  # (k, k) shortest path length between nodes; inf: none

    @classmethod
    def of(cls, area: Area, margin: float = MARGIN) -> Detour:
        nodes = np.concatenate(
            [_pushed(ring, margin, hole=i > 0) for i, ring in enumerate(area.rings)]
            or [np.zeros((0, 2))]
        )
        nodes = nodes[area.contains(nodes)]
        k = nodes.shape[0]
        a, b = np.repeat(nodes, k, axis=0), np.tile(nodes, (k, 1))
        seen = _visible(area, a, b).reshape(k, k)
        dist = np.where(seen, np.linalg.norm(a - b, axis=1).reshape(k, k), np.inf)
        np.fill_diagonal(dist, 0.0)
        for via in range(k):
            through = dist[:, via : via + 1] + dist[via : via + 1, :]
            better = through < dist
            dist = np.where(better, through, dist)
        return cls(area, nodes, dist)

    def first_legs(self, positions: FloatArray, goals: FloatArray) -> FloatArray:
        """Each goal, or the first waypoint of the shortest path to it where the straight
        segment leaves the area (a position outside the area keeps its goal)."""
        pos = np.asarray(positions, dtype=np.float64).reshape(-1, 2)
        out = np.array(goals, dtype=np.float64).reshape(-1, 2)
        if self.nodes.shape[0] == 0:
            return out
        blocked = self.area.contains(pos) & ~_visible(self.area, pos, out)
        for r in np.flatnonzero(blocked):
            out[r] = self._waypoint(pos[r], out[r])
        return out

    def _waypoint(self, start: FloatArray, goal: FloatArray) -> FloatArray:
        k = self.nodes.shape[0]
        starts, goals = np.tile(start, (k, 1)), np.tile(goal, (k, 1))
        to_start = np.linalg.norm(self.nodes - start, axis=1)
        leave = np.where(
            _visible(self.area, starts, self.nodes) & (to_start > _AT), to_start, np.inf
        )
        arrive = np.where(
            _visible(self.area, self.nodes, goals),
            np.linalg.norm(self.nodes - goal, axis=1),
            np.inf,
        )
        total = leave[:, None] + self.dist + arrive[None, :]
        best = int(np.argmin(total))
        if not np.isfinite(total.flat[best]):
            return goal  # no way round: the area's clamp stops the move at the edge
        leg: FloatArray = self.nodes[best // k].copy()
        return leg


def _pushed(ring: FloatArray, margin: float, *, hole: bool) -> FloatArray:
    """The ring's vertices moved `margin` off each adjacent edge, away from what it bounds."""
    x, y = ring[:, 0], ring[:, 1]
    ccw = float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y)) > 0.0
    edge = np.roll(ring, -1, axis=0) - ring
    normal = np.column_stack((edge[:, 1], -edge[:, 0]))  # outward of a counter-clockwise ring
    normal /= np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-300)
    if ccw != hole:
        normal = -normal  # a hole's vertices go out of it, the exterior's into the area
    both = normal + np.roll(normal, 1, axis=0)  # the two edges meeting at each vertex
    square = np.maximum(np.einsum("ij,ij->i", both, both), 1e-12)
    shift = margin * 2.0 * both / square[:, None]
    length = np.linalg.norm(shift, axis=1, keepdims=True)
    shift *= np.minimum(1.0, _MITRE_LIMIT * margin / np.maximum(length, 1e-300))
    pushed: FloatArray = ring + shift
    return pushed


def _visible(area: Area, p: FloatArray, q: FloatArray) -> BoolArray:
    """Whether each segment p -> q stays inside the area: it crosses no ring's edge and its
    sample points are inside."""
    ok = np.ones(p.shape[0], dtype=np.bool_)
    for ring in area.rings:
        a, b = ring, np.roll(ring, -1, axis=0)
        ok &= ~np.any(_crosses(p, q, a, b), axis=1)
    frac = np.linspace(0.0, 1.0, _SAMPLES + 2)[1:-1]
    samples = p[:, None, :] + frac[None, :, None] * (q - p)[:, None, :]
    ok &= area.contains(samples.reshape(-1, 2)).reshape(p.shape[0], -1).all(axis=1)
    return ok


def _crosses(p: FloatArray, q: FloatArray, a: FloatArray, b: FloatArray) -> BoolArray:
    """(n, m): whether segment n properly crosses edge m (touching is not crossing)."""

    def side(o: FloatArray, d: FloatArray, r: FloatArray) -> FloatArray:
        value: FloatArray = d[..., 0] * (r[..., 1] - o[..., 1]) - d[..., 1] * (
            r[..., 0] - o[..., 0]
        )
        return value

    pn, qn = p[:, None, :], q[:, None, :]
    am, bm = a[None, :, :], b[None, :, :]
    s1, s2 = side(pn, qn - pn, am), side(pn, qn - pn, bm)
    s3, s4 = side(am, bm - am, pn), side(am, bm - am, qn)
    crossing: BoolArray = (s1 * s2 < 0.0) & (s3 * s4 < 0.0)
    return crossing
