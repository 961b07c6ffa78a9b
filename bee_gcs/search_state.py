"""The search part of the coverage: priors, posterior, passes, detections. Pure numpy.

`bee_gcs.coverage` holds one `SearchState` when a run searches; this module
builds it from the mission and updates it with every flown segment (Bayes on
the passes that saw nothing, `bee_gcs.posterior`) and attributes detections to
estimates. It holds nothing of the truth.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from bee_gcs import posterior
from bee_gcs.area import Area

if TYPE_CHECKING:
    from bee_gcs.mission import Mission

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
IntArray = NDArray[np.int64]

# An estimate this unlikely to be real and unfound is given up: the default planner abandons
# it, and a false estimate counts as abandoned in the metrics.
ABANDON_BELOW = 0.1


@dataclass(frozen=True)
class SearchState:
    """What a search knows besides the rows: priors, posterior, passes, detections (cells)."""

    est_xy: FloatArray  # (k, 2) the listed estimates
    est_weight: FloatArray  # (k,)
    est_sigma: FloatArray  # (k,) cells
    est_p_exists: FloatArray  # (k,) the prior of existence, updated by each detection (attribute)
    est_resolved: BoolArray  # (k,) a detection was attributed to it (its likeliest hotspot)
    support_xy: FloatArray  # (P, 2) posterior support points (bee_gcs.posterior)
    support_owner: IntArray  # (P,) estimate of each
    support_prior: FloatArray  # (P,) prior mass, 1 per estimate
    support_reach: FloatArray  # (P,) a pass this close rules the point's square out
    support_left: FloatArray  # (P,) prior mass times (1 - p_detect)^passes
    support_in_view: BoolArray  # (n, P) in a vehicle's footprint on its last segment
    passes: IntArray  # (size_y, size_x) passes over each whole cell (cell_passes)
    cell_in_view: BoolArray  # (n, size_y, size_x)
    in_area: BoolArray  # (size_y, size_x) cell centres inside the search area
    detect_radius: float  # cells
    p_detect: float
    unlisted_expected: float  # Poisson mean of the hotspots nobody listed, over the area
    confidence: float  # the survey ends once residual_p < 1 - confidence
    detections_xy: FloatArray  # (d, 2) where hotspots were detected
    detections_estimate: IntArray  # (d,) estimate each was attributed to, -1 for none
    row_detection: BoolArray  # (rows,) which coverage rows are detections

    @property
    def unfound(self) -> FloatArray:
        """P(estimate j is real and still unfound | everything seen and detected)."""
        return posterior.unfound_probability(self.est_p_exists, self.left())

    def left(self) -> FloatArray:
        """S_j: each estimate's prior mass not yet ruled out."""
        k = self.est_xy.shape[0]
        left: FloatArray = np.bincount(self.support_owner, self.support_left, k).astype(float)
        return left

    def scale(self) -> FloatArray:
        """p_j / (1 - p_j + p_j S_j): prior mass left to posterior probability."""
        left = self.left()
        p = self.est_p_exists
        with np.errstate(invalid="ignore", divide="ignore"):
            scale: FloatArray = np.where(left > 0.0, p / (1.0 - p + p * left), 0.0)
        return scale

    def support_mass(self) -> FloatArray:
        """Posterior mass of each support point: P(its estimate is real, unfound and there)."""
        result: FloatArray = self.support_left * self.scale()[self.support_owner]
        return result

    def posterior_grid(self) -> FloatArray:
        """(size_y, size_x): probability a listed hotspot is in the cell and still unfound.

        Each estimate's Gaussian evaluated at the cell centres (an exact one in
        its nearest cell), times (1 - p_detect)^(passes over the cell), scaled
        by its posterior: a picture of the same posterior as the support points.
        """
        size_y, size_x = self.passes.shape
        gy, gx = np.mgrid[0:size_y, 0:size_x].astype(np.float64)
        seen = (1.0 - self.p_detect) ** self.passes * self.in_area
        grid = np.zeros((size_y, size_x))
        left = self.left()
        for j, scale in enumerate(self.scale().tolist()):
            if scale <= 0.0 or left[j] <= 0.0:
                continue
            (x, y), sigma = self.est_xy[j], float(self.est_sigma[j])
            if sigma <= 0.0:
                ix, iy = min(max(round(x), 0), size_x - 1), min(max(round(y), 0), size_y - 1)
                grid[iy, ix] += scale * left[j]
                continue
            density = np.exp(-0.5 * ((gx - x) ** 2 + (gy - y) ** 2) / sigma**2) * self.in_area
            total = float(density.sum())
            if total > 0.0:
                prior = density / total
                # The prior mass not ruled out by the passes, shared in proportion to what is left.
                here = prior * seen
                grid += scale * left[j] * here / max(float(here.sum()), 1e-300)
        return grid

    def unlisted_grid(self) -> FloatArray:
        """(size_y, size_x): expected unlisted hotspots in the cell and still undetected.

        The prior spreads `unlisted_expected` evenly over the cell centres of the
        area; each pass over a centre that saw nothing scales it by 1 - p_detect.
        """
        cells = max(1, int(np.count_nonzero(self.in_area)))
        grid: FloatArray = (
            self.unlisted_expected / cells * (1.0 - self.p_detect) ** self.passes * self.in_area
        )
        return grid

    @property
    def unlisted_left(self) -> float:
        """Expected number of unlisted hotspots still undetected."""
        if self.unlisted_expected <= 0.0:
            return 0.0
        return float(self.unlisted_grid().sum())

    @property
    def residual_p(self) -> float:
        """P(some hotspot, listed or unlisted, remains undetected in the area | all seen)."""
        return posterior.residual_probability(self.unfound, self.unlisted_left)

    @property
    def confident(self) -> bool:
        """Whether the search may end: residual_p below 1 - confidence."""
        return self.residual_p < 1.0 - self.confidence

    @property
    def swept_fraction(self) -> float:
        """Share of the search area's cells some footprint has passed over."""
        area = int(np.count_nonzero(self.in_area))
        return float(np.count_nonzero((self.passes > 0) & self.in_area)) / area if area else 0.0


def is_uncertain(mission: Mission) -> bool:
    """Whether the list may differ from the truth or the camera may miss: a search."""
    s = mission.sensing
    return (
        any(h.sigma_m > 0.0 or h.p_exists < 1.0 for h in mission.hotspots)
        or mission.search.unlisted_expected > 0.0
        or s.p_detect < 1.0
        or (s.detect_radius_m is not None and s.detect_radius_m != detect_radius_m(mission))
    )


def detect_radius_m(mission: Mission) -> float:
    """The camera footprint radius in metres (default: the cover radius)."""
    r = mission.sensing.detect_radius_m
    return mission.cover_radius * mission.grid.cell_m if r is None else r


def initial_search(mission: Mission, n: int) -> SearchState:
    area = Area.for_mission(mission)
    cell_m = mission.grid.cell_m
    mu = np.array([[h.x, h.y] for h in mission.hotspots], dtype=np.float64).reshape(-1, 2)
    sigma = np.array([h.sigma_m / cell_m for h in mission.hotspots], dtype=np.float64)
    radius = detect_radius_m(mission) / cell_m
    xy, owner, prior, reach = posterior.support_points(mu, sigma, area.contains, radius)
    size_x, size_y = mission.grid.size_x, mission.grid.size_y
    gy, gx = np.mgrid[0:size_y, 0:size_x]
    centres = np.column_stack((gx.ravel(), gy.ravel())).astype(np.float64)
    return SearchState(
        est_xy=mu,
        est_weight=np.array([h.weight for h in mission.hotspots], dtype=np.float64),
        est_sigma=sigma,
        est_p_exists=np.array([h.p_exists for h in mission.hotspots], dtype=np.float64),
        est_resolved=np.zeros(mu.shape[0], dtype=np.bool_),
        support_xy=xy,
        support_owner=owner,
        support_prior=prior,
        support_reach=reach,
        support_left=prior.copy(),
        support_in_view=np.zeros((n, xy.shape[0]), dtype=np.bool_),
        passes=np.zeros((size_y, size_x), dtype=np.int64),
        cell_in_view=np.zeros((n, size_y, size_x), dtype=np.bool_),
        in_area=area.contains(centres).reshape(size_y, size_x),
        detect_radius=radius,
        p_detect=float(mission.sensing.p_detect),
        unlisted_expected=float(mission.search.unlisted_expected),
        confidence=float(mission.search.confidence),
        detections_xy=np.zeros((0, 2)),
        detections_estimate=np.zeros(0, dtype=np.int64),
        row_detection=np.zeros(mu.shape[0], dtype=np.bool_),
    )


def look(search: SearchState, starts: FloatArray, ends: FloatArray, mask: BoolArray) -> SearchState:
    """Bayes on every pass: each that saw nothing scales the mass under it by 1 - p_detect.

    A pass that did detect a hotspot resolved its estimate first (`with_detection`),
    so the factor here only lowers the estimates it did not see.
    """
    hit, in_view = posterior.new_passes(
        search.support_in_view, starts, ends, search.support_xy, search.support_reach, mask
    )
    n_hits = np.count_nonzero(hit, axis=0)
    left = search.support_left * (1.0 - search.p_detect) ** n_hits
    passes, cell_in_view = cell_passes(search, starts, ends, mask)
    return replace(
        search, support_left=left, support_in_view=in_view, passes=passes, cell_in_view=cell_in_view
    )


def cell_passes(
    search: SearchState, starts: FloatArray, ends: FloatArray, mask: BoolArray
) -> tuple[IntArray, BoolArray]:
    """Passes over cells, computed in each segment's bounding box only.

    A footprint passes over a cell when it covers the whole 1 x 1 square: its
    four corners are within the radius of the segment (the footprint swept
    along a segment is convex). A centre within the radius is not enough: a
    hotspot in the cell's corner could lie outside, and the unlisted prior
    (`unlisted_grid`) would be written off where the camera did not look.
    """
    passes = search.passes.copy()
    in_view = search.cell_in_view
    if in_view.shape[0] != starts.shape[0]:
        in_view = np.zeros((starts.shape[0], *passes.shape), dtype=np.bool_)
    seen_all = np.zeros_like(in_view)
    size_y, size_x = passes.shape
    r = search.detect_radius
    for i in np.flatnonzero(mask).tolist():
        s, e = starts[i : i + 1], ends[i : i + 1]
        x0 = max(0, int(np.floor(min(s[0, 0], e[0, 0]) - r)))
        x1 = min(size_x - 1, int(np.ceil(max(s[0, 0], e[0, 0]) + r)))
        y0 = max(0, int(np.floor(min(s[0, 1], e[0, 1]) - r)))
        y1 = min(size_y - 1, int(np.ceil(max(s[0, 1], e[0, 1]) + r)))
        if x1 < x0 or y1 < y0:
            continue
        # The corners of cells x0..x1, y0..y1: a lattice of half-integers one wider each way,
        # clipped to the grid's centres (no hotspot lies beyond the outermost ones).
        gy, gx = np.mgrid[y0 : y1 + 2, x0 : x1 + 2].astype(np.float64) - 0.5
        gx, gy = np.clip(gx, 0.0, size_x - 1.0), np.clip(gy, 0.0, size_y - 1.0)
        pts = np.column_stack((gx.ravel(), gy.ravel()))
        ok = (posterior.segment_distances(s, e, pts)[0] <= r).reshape(gy.shape)
        seen = ok[:-1, :-1] & ok[1:, :-1] & ok[:-1, 1:] & ok[1:, 1:]
        seen_all[i, y0 : y1 + 1, x0 : x1 + 1] = seen
        passes[y0 : y1 + 1, x0 : x1 + 1] += seen & ~in_view[i, y0 : y1 + 1, x0 : x1 + 1]
    return passes, seen_all


def attribute(search: SearchState, z: FloatArray) -> tuple[int, FloatArray]:
    """The estimate a detection at z is most probably (-1: an unlisted hotspot), and each
    estimate's updated existence prior.

    A detection no open estimate explains better than an unlisted hotspot
    would (max(unlisted_expected, 1) spread over the cells: at least one, so
    that a find far from every estimate stays unlisted whatever the mission
    expected) is unlisted and changes no estimate. Otherwise, by Bayes, it is
    estimate j's hotspot with probability w_j in proportion to P(j real and
    unfound) times j's posterior density at z, that is p_j / (1 - p_j + p_j
    S_j) times its prior Gaussian at z (the passes over z scale every
    hypothesis alike), against `unlisted_expected` per cell for an unlisted
    one. No hypothesis is thrown away: each estimate's P(real and unfound)
    becomes (1 - w_j) of what it was, written back as the existence prior that
    gives it, so two estimates close together both stay searched until the
    evidence says which was found.
    """
    k = search.est_xy.shape[0]
    p = search.est_p_exists
    if k == 0:
        return -1, p
    # Exact estimates are densities of a cell's width, so a detection at one attributes to it.
    sigma = np.maximum(search.est_sigma, 0.5)
    d_sq = np.sum((search.est_xy - z) ** 2, axis=1)
    density = np.exp(-0.5 * d_sq / sigma**2) / (2.0 * np.pi * sigma**2)
    score = search.scale() * density
    cells = max(1, int(np.count_nonzero(search.in_area)))
    open_score = np.where(search.est_resolved, 0.0, score)
    best = int(np.argmax(open_score))
    if open_score[best] <= max(search.unlisted_expected, 1.0) / cells:
        return -1, p
    w = score / (float(score.sum()) + search.unlisted_expected / cells)
    before = search.unfound
    after = (1.0 - w) * before
    left = search.left()
    with np.errstate(invalid="ignore", divide="ignore"):
        odds = after / ((1.0 - after) * left)
        updated = np.where(after >= before, p, np.nan_to_num(odds / (1.0 + odds), nan=0.0))
    est = best
    return est, np.clip(updated, 0.0, 1.0)
