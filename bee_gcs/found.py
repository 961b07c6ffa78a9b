"""What the camera found and where sensors were placed, against the truth. Pure numpy.

A true hotspot is *found* on a pass of a vehicle's footprint over it (its
flown segment comes within `detect_radius` cells and its previous segment
did not: see `bee_gcs.posterior`) when the detector fires, with probability
`p_detect` per pass, drawn from the run's detector stream (only when
`p_detect` < 1, so a perfect camera draws nothing). A *sensor is placed* at a
found hotspot when a flown segment, the one that found it included, passes
within `cover_radius` of its true position. This state is the simulator's and
the ground station's; a planner sees only the detections
(`coverage.with_detection`).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from bee_gcs import posterior
from bee_gcs.truth import Truth

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
IntArray = NDArray[np.int64]

DETECTOR_STREAM = 2


@dataclass(frozen=True)
class FoundState:
    """Per true hotspot: found and placed, when and by which vehicle."""

    truth: Truth
    found: BoolArray
    found_step: IntArray
    found_t_s: FloatArray
    found_by: IntArray
    placed: BoolArray
    placed_step: IntArray
    placed_t_s: FloatArray
    placed_by: IntArray
    in_view: BoolArray  # (n, t) in a vehicle's footprint on its last segment

    @property
    def all_placed(self) -> bool:
        return bool(np.all(self.placed))


def detector_rng(seed: int) -> np.random.Generator:
    """The stream `simulate` draws a run's detections from."""
    return np.random.default_rng([seed, DETECTOR_STREAM])


def initial(truth: Truth, n_vehicles: int) -> FoundState:
    t = truth.count
    return FoundState(
        truth=truth,
        found=np.zeros(t, dtype=np.bool_),
        found_step=np.full(t, -1, dtype=np.int64),
        found_t_s=np.full(t, np.nan),
        found_by=np.full(t, -1, dtype=np.int64),
        placed=np.zeros(t, dtype=np.bool_),
        placed_step=np.full(t, -1, dtype=np.int64),
        placed_t_s=np.full(t, np.nan),
        placed_by=np.full(t, -1, dtype=np.int64),
        in_view=np.zeros((n_vehicles, t), dtype=np.bool_),
    )


def advance(
    state: FoundState,
    starts: FloatArray,
    ends: FloatArray,
    *,
    rng: np.random.Generator,
    detect_radius: float,
    p_detect: float,
    cover_radius: float,
    t_s: float,
    step: int,
    active: BoolArray | None = None,
    detecting: BoolArray | None = None,
    by_pass: bool = True,
) -> tuple[FoundState, IntArray]:
    """Fly every active vehicle from `starts[i]` to `ends[i]`; also the hotspots found now.

    `detecting`: the vehicles the detector model runs for (default all; a vehicle
    with a camera of its own reports its finds through `with_find` instead).
    `by_pass` False (a payload): a pass places nothing, a release does (`with_release`).
    """
    starts = np.asarray(starts, dtype=np.float64).reshape(-1, 2)
    ends = np.asarray(ends, dtype=np.float64).reshape(-1, 2)
    n = starts.shape[0]
    mask = np.ones(n, dtype=np.bool_) if active is None else np.asarray(active, dtype=np.bool_)
    xy = state.truth.xy
    looking = mask if detecting is None else mask & np.asarray(detecting, dtype=np.bool_)
    hit, in_view = posterior.new_passes(state.in_view, starts, ends, xy, detect_radius, looking)
    # A perfect camera draws nothing, so the detector stream is only used where it matters.
    fired = hit & (rng.random(hit.shape) < p_detect) if p_detect < 1.0 and np.any(hit) else hit
    found, found_step, found_t_s, found_by = (
        state.found.copy(),
        state.found_step.copy(),
        state.found_t_s.copy(),
        state.found_by.copy(),
    )
    new = np.flatnonzero(~found & fired.any(axis=0))
    found[new] = True
    found_step[new] = step
    found_t_s[new] = t_s
    found_by[new] = np.argmax(fired[:, new], axis=0)
    placed, placed_step, placed_t_s, placed_by = (
        state.placed.copy(),
        state.placed_step.copy(),
        state.placed_t_s.copy(),
        state.placed_by.copy(),
    )
    todo = np.flatnonzero(found & ~placed) if by_pass else np.zeros(0, dtype=np.int64)
    idx = np.flatnonzero(mask)
    if todo.size and idx.size:
        dist = posterior.segment_distances(starts[idx], ends[idx], xy[todo])
        near = dist <= cover_radius
        done = near.any(axis=0)
        placed[todo[done]] = True
        placed_step[todo[done]] = step
        placed_t_s[todo[done]] = t_s
        placed_by[todo[done]] = idx[np.argmin(dist[:, done], axis=0)]
    return (
        replace(
            state,
            found=found,
            found_step=found_step,
            found_t_s=found_t_s,
            found_by=found_by,
            placed=placed,
            placed_step=placed_step,
            placed_t_s=placed_t_s,
            placed_by=placed_by,
            in_view=in_view,
        ),
        new,
    )


def with_find(
    state: FoundState, xy: FloatArray, *, within: float, vehicle: int, t_s: float, step: int
) -> tuple[FoundState, int]:
    """A vehicle's own camera reported a hotspot at `xy`: the nearest true hotspot within
    `within` cells is found (if it was not already); its index, or -1 for none so near."""
    if state.truth.count == 0:
        return state, -1
    dist = np.hypot(*(state.truth.xy - np.asarray(xy, dtype=np.float64)).T)
    k = int(np.argmin(dist))
    if dist[k] > within:
        return state, -1
    if state.found[k]:
        return state, k
    found, found_step, found_t_s, found_by = (
        state.found.copy(),
        state.found_step.copy(),
        state.found_t_s.copy(),
        state.found_by.copy(),
    )
    found[k], found_step[k], found_t_s[k], found_by[k] = True, step, t_s, vehicle
    return (
        replace(state, found=found, found_step=found_step, found_t_s=found_t_s, found_by=found_by),
        k,
    )


def with_release(
    state: FoundState, xy: FloatArray, *, within: float, vehicle: int, t_s: float, step: int
) -> FoundState:
    """A sensor released at `xy`: the nearest found, unplaced true hotspot within `within`
    cells is placed (none so near: the sensor lies where no hotspot is)."""
    todo = np.flatnonzero(state.found & ~state.placed)
    if todo.size == 0:
        return state
    dist = np.hypot(*(state.truth.xy[todo] - np.asarray(xy, dtype=np.float64)).T)
    k = int(np.argmin(dist))
    if dist[k] > within:
        return state
    row = int(todo[k])
    placed, placed_step = state.placed.copy(), state.placed_step.copy()
    placed_t_s, placed_by = state.placed_t_s.copy(), state.placed_by.copy()
    placed[row], placed_step[row], placed_t_s[row], placed_by[row] = True, step, t_s, vehicle
    return replace(
        state, placed=placed, placed_step=placed_step, placed_t_s=placed_t_s, placed_by=placed_by
    )
