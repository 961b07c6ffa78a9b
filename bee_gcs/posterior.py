"""Where the listed hotspots may still be: Bayes over the passes that saw nothing. Pure numpy.

Each estimate j is a prior: it exists with probability `p_j` (the mission's
`p_exists`) and, if it does, lies at N(mu_j, sigma_j^2 I) (cells, conditioned
on the search area: the whole Gaussian inside it, its tails included). The
density is carried by a lattice of weighted support points (`support_points`),
or by mu_j alone when sigma_j is 0.

A *pass* over a point is a vehicle's footprint (`detect_radius` about its
flown segment) coming over it: the segment is within the radius and that
vehicle's previous segment was not. Counting entries, not segments, makes the
number of passes the same whether a track is sampled at 5 Hz (fly, replay) or
once a step (simulate). One pass detects a hotspot at the point with
probability `p_detect`, so after n passes that saw nothing, by Bayes,

    P(j exists and is unfound | nothing seen) = p_j S_j / (1 - p_j + p_j S_j),
    S_j = sum_i pi_i (1 - p_detect)^(n_i),

over j's support points i with prior masses pi_i (summing to 1).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
IntArray = NDArray[np.int64]

# The lattice reaches this many sigma: beyond lies exp(-6.5^2 / 2) = 7e-10 of a 2-D Gaussian,
# far below any confidence an operator can ask for. At 4 sigma (0.03 %) twenty estimates
# would have hidden 0.6 % of probability where the stopping rule never looks.
_REACH_SIGMAS = 6.5
_SPACING_MIN = 0.5
# A sigma below this (cells) is an exact position.
_EXACT_SIGMA = 1e-9


def support_points(
    mu: FloatArray,
    sigma: FloatArray,
    inside: Callable[[FloatArray], BoolArray],
    radius: float,
) -> tuple[FloatArray, IntArray, FloatArray, FloatArray]:
    """Support points (P, 2), their estimate (P,), prior masses (P,; 1 per estimate), reach (P,).

    A square lattice about mu_j out to `_REACH_SIGMAS` sigma_j (the whole
    Gaussian but 7e-10 of it), spaced h =
    sigma_j / 1.5 but at most half the footprint `radius` (and at least
    `_SPACING_MIN` cells), each point weighted by the Gaussian density; points
    outside the area (`inside` is False) are dropped and the rest renormalised
    (the prior conditioned on the area). An exact estimate, or one whose every
    point is outside, is its centre.

    A point stands for the h x h square about it, so a pass rules its mass out
    only when the footprint covers that whole square: within its *reach*,
    `radius - h / sqrt(2)` (`radius` for an exact point). The posterior then
    never writes off a place the camera did not see, whatever the lattice.
    """
    mu = np.asarray(mu, dtype=np.float64).reshape(-1, 2)
    sigma = np.asarray(sigma, dtype=np.float64).reshape(-1)
    xy_parts, owner_parts, mass_parts, reach_parts = [], [], [], []
    for j in range(mu.shape[0]):
        pts, w, reach = mu[j : j + 1], np.ones(1), radius
        if sigma[j] > _EXACT_SIGMA:
            h = float(np.clip(sigma[j] / 1.5, _SPACING_MIN, max(radius / 2.0, _SPACING_MIN)))
            half = int(np.ceil(_REACH_SIGMAS * sigma[j] / h))
            g = np.arange(-half, half + 1, dtype=np.float64) * h
            off = np.stack(np.meshgrid(g, g), axis=-1).reshape(-1, 2)
            d_sq = np.einsum("ij,ij->i", off, off)
            keep = d_sq <= (_REACH_SIGMAS * sigma[j]) ** 2
            cand = mu[j] + off[keep]
            ok = inside(cand)
            if np.any(ok):
                pts, w = cand[ok], np.exp(-0.5 * d_sq[keep][ok] / sigma[j] ** 2)
                reach = max(radius - h / np.sqrt(2.0), 0.0)
        xy_parts.append(pts)
        owner_parts.append(np.full(pts.shape[0], j, dtype=np.int64))
        mass_parts.append(w / w.sum())
        reach_parts.append(np.full(pts.shape[0], reach))
    if not xy_parts:
        return np.zeros((0, 2)), np.zeros(0, dtype=np.int64), np.zeros(0), np.zeros(0)
    return (
        np.vstack(xy_parts),
        np.concatenate(owner_parts),
        np.concatenate(mass_parts),
        np.concatenate(reach_parts),
    )


def segment_distances(starts: FloatArray, ends: FloatArray, points: FloatArray) -> FloatArray:
    """Distance (n, P) from every segment i to every point."""
    d = ends - starts
    length_sq = np.einsum("ij,ij->i", d, d)
    rel = points[None, :, :] - starts[:, None, :]
    with np.errstate(invalid="ignore", divide="ignore"):
        t = np.einsum("nkj,nj->nk", rel, d) / length_sq[:, None]
    t = np.where(length_sq[:, None] > 0.0, np.clip(t, 0.0, 1.0), 0.0)
    gap = rel - t[:, :, None] * d[:, None, :]
    result: FloatArray = np.sqrt(np.einsum("nkj,nkj->nk", gap, gap))
    return result


def new_passes(
    in_view: BoolArray,
    starts: FloatArray,
    ends: FloatArray,
    points: FloatArray,
    radius: float | FloatArray,
    active: BoolArray,
) -> tuple[BoolArray, BoolArray]:
    """(passes (n, P): vehicle i's footprint came over point k this segment, the new in-view).

    `radius` is one radius, or one per point (a support point's reach).
    """
    seen = np.zeros((starts.shape[0], points.shape[0]), dtype=np.bool_)
    if points.shape[0] and np.any(active):
        idx = np.flatnonzero(active)
        s, e = starts[idx], ends[idx]
        # Only points in the segments' bounding box, grown by the radius, can be seen.
        r_max = float(np.max(radius))
        lo = np.minimum(s, e).min(axis=0) - r_max
        hi = np.maximum(s, e).max(axis=0) + r_max
        near = np.flatnonzero(np.all((points >= lo) & (points <= hi), axis=1))
        if near.size:
            r = radius if np.ndim(radius) == 0 else np.asarray(radius)[near]
            seen[np.ix_(idx, near)] = segment_distances(s, e, points[near]) <= r
    previous = in_view if in_view.shape == seen.shape else np.zeros_like(seen)
    return seen & ~previous, seen


def unfound_probability(p_exists: FloatArray, left: FloatArray) -> FloatArray:
    """P(exists and unfound | nothing seen) from the prior and S, the mass not yet ruled out."""
    num = p_exists * left
    with np.errstate(invalid="ignore", divide="ignore"):
        out = num / (1.0 - p_exists + num)
    result: FloatArray = np.where(num > 0.0, out, 0.0)
    return result


def residual_probability(unfound: FloatArray, unlisted_left: float) -> float:
    """P(some hotspot, listed or not, is still undetected) from the listed posteriors and
    the unlisted ones' expected count still undetected.

    The listed estimates are independent; the unlisted hotspots are a Poisson
    process (mean `unlisted_expected` over the area), so the count of them still
    undetected is Poisson with mean `unlisted_left`, whatever was detected: the
    chance none is left is exp(-unlisted_left).
    """
    none_left = float(np.prod(1.0 - np.asarray(unfound, dtype=np.float64))) * np.exp(
        -max(unlisted_left, 0.0)
    )
    return float(min(max(1.0 - none_left, 0.0), 1.0))
