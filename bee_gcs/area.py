"""The search area in grid cells: point-in-polygon and projection into it. Pure numpy.

The loader validates the polygon (shapely) and hands over a `SearchArea` of
plain coordinates; the optimiser, the coverage and the truth only need these
two questions answered fast for many points, which numpy does without a
geometry library in the planning loop. Without a search area the area is the
grid rectangle.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from bee_gcs.mission import Mission, SearchArea

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

# Projected points are moved this far (cells) inside the boundary, so that the
# containment test of a projected point is not decided by rounding.
_INSET = 1e-6
# Points a move is checked at for leaving the area: a hole or notch narrower than
# max_step / 16 could be crossed between two of them.
_MOVE_SAMPLES = 16
# Turns tried, smallest first and counter-clockwise first, for a move blocked by the area's edge.
_SLIDE_ANGLES = tuple(
    sign * np.radians(deg) for deg in (30.0, 60.0, 90.0, 120.0) for sign in (1.0, -1.0)
)


@dataclass(frozen=True)
class Area:
    """The grid rectangle intersected with the optional polygon (exterior minus holes)."""

    grid_max: tuple[float, float]  # (size_x - 1, size_y - 1)
    rings: tuple[FloatArray, ...] = ()  # exterior first, then holes; each (m, 2), open

    @classmethod
    def for_mission(cls, mission: Mission) -> Area:
        grid_max = (float(mission.grid.size_x - 1), float(mission.grid.size_y - 1))
        return cls.of(grid_max, mission.search_area)

    @classmethod
    def of(cls, grid_max: tuple[float, float], polygon: SearchArea | None) -> Area:
        if polygon is None:
            return cls(grid_max)
        rings = (polygon.exterior, *polygon.holes)
        return cls(grid_max, tuple(_open_ring(r) for r in rings))

    def contains(self, points: FloatArray) -> BoolArray:
        """Whether each point (n, 2) is inside the grid and the polygon (boundary included)."""
        p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        gx, gy = self.grid_max
        ok = (p[:, 0] >= 0.0) & (p[:, 0] <= gx) & (p[:, 1] >= 0.0) & (p[:, 1] <= gy)
        if self.rings:
            inside, edge = _inside_ring(p, self.rings[0])
            ok &= inside | edge
            for hole in self.rings[1:]:
                inside, edge = _inside_ring(p, hole)
                ok &= ~inside | edge  # a hole's edge belongs to the area
        return ok

    def project(self, points: FloatArray) -> FloatArray:
        """Each point, or the nearest point of the area for one outside it."""
        p = np.array(points, dtype=np.float64).reshape(-1, 2)
        gx, gy = self.grid_max
        p[:, 0] = np.clip(p[:, 0], 0.0, gx)
        p[:, 1] = np.clip(p[:, 1], 0.0, gy)
        if not self.rings:
            return p
        out = ~self.contains(p)
        if np.any(out):
            p[out] = self._to_boundary(p[out])
        return p

    def _to_boundary(self, p: FloatArray) -> FloatArray:
        """Nearest point of any ring's edges, nudged into the area (points outside it)."""
        best = np.full(p.shape[0], np.inf)
        result = p.copy()
        for ring in self.rings:
            a, b = ring, np.roll(ring, -1, axis=0)
            d = b - a
            length_sq = np.maximum(np.einsum("ij,ij->i", d, d), 1e-300)
            t = np.clip(np.einsum("nmj,mj->nm", p[:, None, :] - a[None], d) / length_sq, 0.0, 1.0)
            near = a[None] + t[:, :, None] * d[None]  # (n, m, 2)
            dist = np.linalg.norm(near - p[:, None, :], axis=2)
            edge = np.argmin(dist, axis=1)
            rows = np.arange(p.shape[0])
            closer = dist[rows, edge] < best
            best = np.where(closer, dist[rows, edge], best)
            result[closer] = near[rows, edge][closer]
        # Step inward: toward the area's side of the boundary, found by trying both normals.
        for scale in (_INSET, 1e-3, 1e-2):
            bad = ~self.contains(result)
            if not np.any(bad):
                break
            nudge = result[bad] - p[bad]
            norm = np.linalg.norm(nudge, axis=1, keepdims=True)
            result[bad] = result[bad] + scale * nudge / np.maximum(norm, 1e-300)
        return result

    def clamp_moves(self, positions: FloatArray, setpoints: FloatArray) -> FloatArray:
        """Each move kept inside the area; a move into a hole or a notch slides along its edge.

        A move that would leave the area is cut where it first would (`_cut`). If
        that keeps less than half of it, the move is turned by the smallest of
        `_SLIDE_ANGLES` (counter-clockwise first, so a vehicle keeps to one side and
        follows the edge round an obstacle) whose cut keeps at least half; without
        one, the straight cut stands. There is no path planning: a vehicle walks
        the edge of what blocks it. A position outside the area (a vehicle flown
        there by hand) keeps its setpoint: the planner's setpoint is then the way
        back in.
        """
        pos = np.asarray(positions, dtype=np.float64).reshape(-1, 2)
        out = np.array(setpoints, dtype=np.float64).reshape(-1, 2)
        if not self.rings:
            return out
        move = out - pos
        kept = self._cut(pos, move)
        length = np.linalg.norm(move, axis=1)
        short = (kept < 0.5) & (length > 0.0) & self.contains(pos)
        best = pos + kept[:, None] * move
        todo = np.flatnonzero(short)
        for angle in _SLIDE_ANGLES:
            if todo.size == 0:
                break
            c, s = np.cos(angle), np.sin(angle)
            turned = np.column_stack(
                (c * move[todo, 0] - s * move[todo, 1], s * move[todo, 0] + c * move[todo, 1])
            )
            got = self._cut(pos[todo], turned)
            ok = got >= 0.5
            best[todo[ok]] = pos[todo[ok]] + got[ok, None] * turned[ok]
            todo = todo[~ok]
        return best

    def _cut(self, pos: FloatArray, move: FloatArray) -> FloatArray:
        """The share (0..1) of each move from `pos` that stays inside the area.

        The move is sampled at `_MOVE_SAMPLES` points and the first exit found by
        bisection between the last sample inside and the first outside; a start
        outside the area keeps its whole move.
        """
        frac = np.linspace(0.0, 1.0, _MOVE_SAMPLES + 1)[1:]
        samples = pos[:, None, :] + frac[None, :, None] * move[:, None, :]
        inside = self.contains(samples.reshape(-1, 2)).reshape(samples.shape[:2])
        bad = ~inside.all(axis=1) & self.contains(pos)
        share = np.ones(pos.shape[0])
        if not np.any(bad):
            return share
        first = np.argmin(inside[bad], axis=1)
        hi = frac[first]
        lo = np.where(first > 0, frac[np.maximum(first - 1, 0)], 0.0)
        start, step = pos[bad], move[bad]
        # 30 halvings of one sample interval are far below a millimetre.
        for _ in range(30):
            mid = 0.5 * (lo + hi)
            ok = self.contains(start + mid[:, None] * step)
            lo = np.where(ok, mid, lo)
            hi = np.where(ok, hi, mid)
        share[bad] = lo
        return share


def _open_ring(ring: tuple[tuple[float, float], ...]) -> FloatArray:
    r = np.asarray(ring, dtype=np.float64).reshape(-1, 2)
    if r.shape[0] > 1 and np.allclose(r[0], r[-1]):
        r = r[:-1]
    return r


def _inside_ring(p: FloatArray, ring: FloatArray) -> tuple[BoolArray, BoolArray]:
    """(inside by the even-odd rule (crossing number), on an edge)."""
    a, b = ring, np.roll(ring, -1, axis=0)
    px, py = p[:, 0:1], p[:, 1:2]
    ax, ay, bx, by = a[None, :, 0], a[None, :, 1], b[None, :, 0], b[None, :, 1]
    straddles = (ay > py) != (by > py)
    with np.errstate(invalid="ignore", divide="ignore"):
        x_cross = ax + (py - ay) * (bx - ax) / (by - ay)
    crossings = np.count_nonzero(straddles & (px < x_cross), axis=1)
    inside: BoolArray = (crossings % 2) == 1
    # On an edge: the distance to the segment is (numerically) zero.
    d = b - a
    length_sq = np.maximum(np.einsum("ij,ij->i", d, d), 1e-300)
    t = np.clip(((px - ax) * d[None, :, 0] + (py - ay) * d[None, :, 1]) / length_sq, 0.0, 1.0)
    gap_x = px - (ax + t * d[None, :, 0])
    gap_y = py - (ay + t * d[None, :, 1])
    on_edge: BoolArray = np.any(gap_x * gap_x + gap_y * gap_y <= 1e-18, axis=1)
    return inside, on_edge
