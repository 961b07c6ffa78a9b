"""Hotspots reached, per-cell visit counts and sensor placements. Pure numpy.

A hotspot is covered when the segment a vehicle flies (one planning step in
`simulate`, one telemetry interval in `fly` and `replay`) passes within
`cover_radius` cells of it. `simulate`, `fly` and `replay` all go through
`advance`, so their numbers are comparable.

Searching (a mission with uncertain estimates, or a truth given): the rows
are the listed estimates, "covered" keeping its meaning (a pass within the
cover radius of the listed position), followed by one row per detection, at
the detected position, covered once a sensor is placed there. `search` holds
what the planners may know beyond the rows: the estimates' priors, the
posterior of each (`bee_gcs.posterior`), the passes over every cell and the
detections. The truth itself is never here: it is tracked by `bee_gcs.found`.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from bee_gcs.errors import present
from bee_gcs.search_state import (
    SearchState,
    attribute,
    initial_search,
    is_uncertain,
    look,
)

if TYPE_CHECKING:
    from bee_gcs.mission import Mission

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
IntArray = NDArray[np.int64]

# Sub-sampling of a segment when rasterising it into cells: fine enough that a
# segment cannot skip a cell it crosses by more than a corner.
_RASTER_SPACING_CELLS = 0.25
# How far below its survey setpoint a vehicle may report itself and still survey:
# the larger of these (fly and replay alike; see survey_floor_m).
_ALT_TOLERANCE_M = 3.0
_ALT_TOLERANCE_FRACTION = 0.2


def survey_floor_m(survey_altitude_m: float) -> float:
    """The lowest height above its own home at which a vehicle's track counts as survey.

    Coverage is decided by the horizontal track; the height only says the vehicle is
    up there and not climbing or landing. The tolerance (3 m or 20 %, the larger)
    survives estimator drift: a PX4 holding a 15 m setpoint reported 12.4 m once
    its home altitude estimate had drifted.
    """
    return survey_altitude_m - max(_ALT_TOLERANCE_M, _ALT_TOLERANCE_FRACTION * survey_altitude_m)


@dataclass(frozen=True)
class CoverageState:
    """Everything known about coverage so far. Arrays are never mutated in place."""

    hotspots_xy: FloatArray  # (k, 2) cells
    weights: FloatArray  # (k,)
    covered: BoolArray  # (k,)
    covered_by: IntArray  # (k,) vehicle index, -1 while uncovered
    covered_step: IntArray  # (k,) planning step, -1 while uncovered
    covered_t_s: FloatArray  # (k,) seconds since the mission started, nan while uncovered
    closest_xy: FloatArray  # (k, 2) point of closest approach of the covering segment
    visits: IntArray  # (size_y, size_x) entries of any vehicle into each cell
    last_cell: IntArray  # (n, 2) cell (ix, iy) each vehicle was last in, -1 before its first sample
    cover_radius: float
    search: SearchState | None = None  # None: exact estimates, the rows are the hotspots
    # A payload (issue 20): a hotspot is covered by a sensor's release (`with_release`) only,
    # never by a pass; `all_covered` is then every hotspot with a sensor released. Searching,
    # that is the detection rows; a listed estimate's row is still covered by a pass.
    release_only: bool = False

    @property
    def n_hotspots(self) -> int:
        return int(self.hotspots_xy.shape[0])

    @property
    def n_covered(self) -> int:
        return int(np.count_nonzero(self.covered))

    @property
    def all_covered(self) -> bool:
        return bool(np.all(self.covered))

    @property
    def grid_shape(self) -> tuple[int, int]:
        """(size_x, size_y) of the grid."""
        return int(self.visits.shape[1]), int(self.visits.shape[0])

    @property
    def weighted_covered(self) -> float:
        return float(self.weights[self.covered].sum())

    @property
    def released_rows(self) -> BoolArray:
        """Rows a release covers, never a pass (none without a payload)."""
        if not self.release_only:
            return np.zeros(self.n_hotspots, dtype=np.bool_)
        if self.search is None:
            return np.ones(self.n_hotspots, dtype=np.bool_)
        rows: BoolArray = self.search.row_detection.copy()
        return rows

    @property
    def listed(self) -> BoolArray:
        """Rows that are hotspots of the list (every row unless searching)."""
        if self.search is None:
            return np.ones(self.n_hotspots, dtype=np.bool_)
        listed: BoolArray = ~self.search.row_detection
        return listed


def initial(
    hotspots_xy: FloatArray,
    weights: FloatArray,
    *,
    grid_size: tuple[int, int],
    cover_radius: float,
    n_vehicles: int,
) -> CoverageState:
    """Nothing covered, nothing visited."""
    xy = np.asarray(hotspots_xy, dtype=np.float64).reshape(-1, 2)
    k = xy.shape[0]
    return CoverageState(
        hotspots_xy=xy.copy(),
        weights=np.asarray(weights, dtype=np.float64).reshape(k).copy(),
        covered=np.zeros(k, dtype=np.bool_),
        covered_by=np.full(k, -1, dtype=np.int64),
        covered_step=np.full(k, -1, dtype=np.int64),
        covered_t_s=np.full(k, np.nan),
        closest_xy=np.full((k, 2), np.nan),
        visits=np.zeros((grid_size[1], grid_size[0]), dtype=np.int64),
        last_cell=np.full((n_vehicles, 2), -1, dtype=np.int64),
        cover_radius=float(cover_radius),
    )


def for_mission(
    mission: Mission, *, n_vehicles: int | None = None, searching: bool | None = None
) -> CoverageState:
    """Nothing covered yet, for the mission's hotspots (and its vehicle count by default).

    `searching` (default: whether the mission's estimates are uncertain) adds
    the search state; pass True when a truth is given for an exact mission.
    """
    n = mission.vehicles.count if n_vehicles is None else n_vehicles
    state = initial(
        np.array([[h.x, h.y] for h in mission.hotspots], dtype=np.float64).reshape(-1, 2),
        np.array([h.weight for h in mission.hotspots], dtype=np.float64),
        grid_size=(mission.grid.size_x, mission.grid.size_y),
        cover_radius=mission.cover_radius,
        n_vehicles=n,
    )
    if mission.vehicles.payload is not None:
        state = replace(state, release_only=True)
    if not (is_uncertain(mission) if searching is None else searching):
        return state
    return replace(state, search=initial_search(mission, n))


def search_done(state: CoverageState) -> str:
    """Why a searching survey may end now, '' while it may not (docs/ALGORITHM.md).

    Only once every detection has its sensor, and then `all_found` when nothing
    can remain (residual 0) or `confident` when the probability that a hotspot,
    listed or unlisted, remains undetected is below 1 - confidence.
    """
    search = state.search
    if search is None or not np.all(state.covered[search.row_detection]):
        return ""
    residual = search.residual_p
    if residual <= 0.0:
        return "all_found"
    return "confident" if residual < 1.0 - search.confidence else ""


def closest_points(starts: FloatArray, ends: FloatArray, points: FloatArray) -> FloatArray:
    """For every segment i and point k, the closest point of segment i to point k: (n, k, 2)."""
    d = ends - starts  # (n, 2)
    length_sq = np.einsum("ij,ij->i", d, d)  # (n,)
    rel = points[None, :, :] - starts[:, None, :]  # (n, k, 2)
    with np.errstate(invalid="ignore", divide="ignore"):
        t = np.einsum("nkj,nj->nk", rel, d) / length_sq[:, None]
    t = np.where(length_sq[:, None] > 0.0, np.clip(t, 0.0, 1.0), 0.0)
    result: FloatArray = starts[:, None, :] + t[:, :, None] * d[:, None, :]
    return result


def advance(
    state: CoverageState,
    starts: FloatArray,
    ends: FloatArray,
    *,
    t_s: float,
    step: int,
    active: BoolArray | None = None,
) -> CoverageState:
    """Account for every active vehicle flying from `starts[i]` to `ends[i]` (cells)."""
    starts = np.asarray(starts, dtype=np.float64).reshape(-1, 2)
    ends = np.asarray(ends, dtype=np.float64).reshape(-1, 2)
    n = starts.shape[0]
    mask = np.ones(n, dtype=np.bool_) if active is None else np.asarray(active, dtype=np.bool_)
    covered = state.covered.copy()
    covered_by = state.covered_by.copy()
    covered_step = state.covered_step.copy()
    covered_t_s = state.covered_t_s.copy()
    closest_xy = state.closest_xy.copy()

    open_idx = np.flatnonzero(~covered & ~state.released_rows)
    vehicles = np.flatnonzero(mask)
    if open_idx.size and vehicles.size:
        pts = state.hotspots_xy[open_idx]
        near = closest_points(starts[vehicles], ends[vehicles], pts)  # (m, j, 2)
        dist = np.linalg.norm(near - pts[None, :, :], axis=2)  # (m, j)
        best = np.argmin(dist, axis=0)  # (j,) which active vehicle came closest
        best_d = dist[best, np.arange(open_idx.size)]
        hit = best_d <= state.cover_radius
        idx = open_idx[hit]
        covered[idx] = True
        covered_by[idx] = vehicles[best[hit]]
        covered_step[idx] = step
        covered_t_s[idx] = t_s
        closest_xy[idx] = near[best[hit], np.flatnonzero(hit)]

    visits, last_cell = _count_visits(state, starts, ends, mask)
    search = None if state.search is None else look(state.search, starts, ends, mask)
    return replace(
        state,
        covered=covered,
        covered_by=covered_by,
        covered_step=covered_step,
        covered_t_s=covered_t_s,
        closest_xy=closest_xy,
        visits=visits,
        last_cell=last_cell,
        search=search,
    )


def with_release(
    state: CoverageState, row: int, *, vehicle: int, xy: FloatArray, t_s: float, step: int
) -> CoverageState:
    """A sensor released by `vehicle` at `xy` (cells) over hotspot `row`: the row is covered,
    `closest_xy` the drop point. A row covered already is left as it was."""
    if state.covered[row]:
        return state
    covered, covered_by = state.covered.copy(), state.covered_by.copy()
    covered_step, covered_t_s = state.covered_step.copy(), state.covered_t_s.copy()
    closest_xy = state.closest_xy.copy()
    covered[row], covered_by[row], covered_step[row], covered_t_s[row] = True, vehicle, step, t_s
    closest_xy[row] = np.asarray(xy, dtype=np.float64).reshape(2)
    return replace(
        state,
        covered=covered,
        covered_by=covered_by,
        covered_step=covered_step,
        covered_t_s=covered_t_s,
        closest_xy=closest_xy,
    )


def with_detection(state: CoverageState, x: float, y: float) -> CoverageState:
    """A hotspot detected at (x, y): attributed to an estimate, and a row to place a sensor at.

    It is attributed to the unresolved estimate that most probably holds it,
    unless an unlisted hotspot is likelier (`search_state.attribute`), and every
    estimate's existence is updated by Bayes on it. The row takes the
    estimate's weight, 1 for an unlisted hotspot.
    """
    search = state.search
    if search is None:
        return with_hotspot(state, x, y, 1.0)
    est, p_exists = attribute(search, np.array([x, y], dtype=np.float64))
    resolved = search.est_resolved.copy()
    weight = 1.0
    if est >= 0:
        resolved[est] = True
        weight = float(search.est_weight[est])
    grown = with_hotspot(state, x, y, weight)
    return replace(
        grown,
        search=replace(
            present(grown.search, "the grown coverage's search state"),
            est_resolved=resolved,
            est_p_exists=p_exists,
            detections_xy=np.vstack([search.detections_xy, [[x, y]]]),
            detections_estimate=np.append(search.detections_estimate, est),
            row_detection=np.append(search.row_detection, True)[: grown.n_hotspots],
        ),
    )


def _count_visits(
    state: CoverageState, starts: FloatArray, ends: FloatArray, mask: BoolArray
) -> tuple[IntArray, IntArray]:
    """Count each entry of a vehicle into a cell along its segment (hovering is not re-counted)."""
    size_x, size_y = state.grid_shape
    visits = state.visits.copy()
    last_cell = state.last_cell.copy()
    if last_cell.shape[0] < starts.shape[0]:
        grown = np.full((starts.shape[0], 2), -1, dtype=np.int64)
        grown[: last_cell.shape[0]] = last_cell
        last_cell = grown
    vehicles = np.flatnonzero(mask)
    if vehicles.size == 0:
        return visits, last_cell
    s, e = starts[vehicles], ends[vehicles]
    length = np.linalg.norm(e - s, axis=1)
    n_sub = int(np.ceil(length.max() / _RASTER_SPACING_CELLS)) + 1
    frac = np.linspace(0.0, 1.0, n_sub)
    pts = s[:, None, :] + frac[None, :, None] * (e - s)[:, None, :]  # (m, n_sub, 2)
    cells = np.rint(pts).astype(np.int64)
    cells[..., 0] = np.clip(cells[..., 0], 0, size_x - 1)
    cells[..., 1] = np.clip(cells[..., 1], 0, size_y - 1)
    previous = np.concatenate([last_cell[vehicles][:, None, :], cells[:, :-1, :]], axis=1)
    entered = np.any(cells != previous, axis=2)  # (m, n_sub)
    ix = cells[..., 0][entered]
    iy = cells[..., 1][entered]
    np.add.at(visits, (iy, ix), 1)
    last_cell[vehicles] = cells[:, -1, :]
    return visits, last_cell


def with_hotspot(state: CoverageState, x: float, y: float, weight: float) -> CoverageState:
    """The same coverage with one more (uncovered) hotspot at the end."""
    return replace(
        state,
        hotspots_xy=np.vstack([state.hotspots_xy, [[x, y]]]),
        weights=np.append(state.weights, weight),
        covered=np.append(state.covered, False),
        covered_by=np.append(state.covered_by, -1),
        covered_step=np.append(state.covered_step, -1),
        covered_t_s=np.append(state.covered_t_s, np.nan),
        closest_xy=np.vstack([state.closest_xy, [[np.nan, np.nan]]]),
        search=(
            None
            if state.search is None
            else replace(state.search, row_detection=np.append(state.search.row_detection, False))
        ),
    )


def listed_only(state: CoverageState) -> CoverageState:
    """The same coverage without the detection rows (the state itself when not searching)."""
    if state.search is None or not np.any(state.search.row_detection):
        return state
    return _keep_rows(state, state.listed)


def without_hotspot(state: CoverageState, index: int) -> CoverageState:
    """The same coverage with hotspot `index` removed."""
    return _keep_rows(state, np.arange(state.n_hotspots) != index)


def _keep_rows(state: CoverageState, keep: BoolArray) -> CoverageState:
    return replace(
        state,
        hotspots_xy=state.hotspots_xy[keep],
        weights=state.weights[keep],
        covered=state.covered[keep],
        covered_by=state.covered_by[keep],
        covered_step=state.covered_step[keep],
        covered_t_s=state.covered_t_s[keep],
        closest_xy=state.closest_xy[keep],
        search=(
            None
            if state.search is None
            else replace(state.search, row_detection=state.search.row_detection[keep])
        ),
    )
