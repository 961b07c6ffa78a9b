"""The metrics JSON of DESIGN.md, from coverage and tracks. Pure.

`simulate`, `fly` and `replay` all build their runs here, so a replayed flight
and the flight itself report the same numbers.
"""

from __future__ import annotations

import json
import math
import statistics
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from bee_gcs.coverage import BoolArray, CoverageState, FloatArray
from bee_gcs.errors import present
from bee_gcs.found import FoundState
from bee_gcs.search_state import ABANDON_BELOW

# Rounding of floats in the JSON: far below any physical meaning, and it keeps
# the output byte-identical across numpy builds whose last bits differ.
_DECIMALS = 6
# Below this many vehicles a dense distance matrix beats building a KD-tree every sample.
_DENSE_PAIRS_MAX = 64


@dataclass(frozen=True)
class TrackStats:
    """Path length per vehicle and the smallest separation seen, accumulated sample by sample."""

    last_xy: FloatArray  # (n, 2) cells, nan before a vehicle's first sample
    path_length_cells: FloatArray  # (n,)
    min_separation_cells: float = math.inf


def initial_tracks(n_vehicles: int, start_xy: FloatArray | None = None) -> TrackStats:
    """No distance flown; `start_xy` seeds the last positions without counting a separation."""
    last = np.full((n_vehicles, 2), np.nan) if start_xy is None else np.array(start_xy, float)
    return TrackStats(last_xy=last, path_length_cells=np.zeros(n_vehicles))


def advance_tracks(
    stats: TrackStats, positions: FloatArray, active: BoolArray | None = None
) -> TrackStats:
    """Add one sample of every (active) vehicle's position in cells."""
    xy = np.asarray(positions, dtype=np.float64).reshape(-1, 2)
    mask = np.ones(xy.shape[0], dtype=np.bool_) if active is None else np.asarray(active)
    step = np.linalg.norm(xy - stats.last_xy, axis=1)
    flown = np.where(mask & np.isfinite(step), step, 0.0)
    last_xy = np.where(mask[:, None], xy, stats.last_xy)
    separation = stats.min_separation_cells
    live = xy[mask]
    if 2 <= live.shape[0] <= _DENSE_PAIRS_MAX:
        d = live[:, None, :] - live[None, :, :]
        dist_sq = np.einsum("ijk,ijk->ij", d, d)
        np.fill_diagonal(dist_sq, np.inf)
        separation = min(separation, float(np.sqrt(dist_sq.min())))
    elif live.shape[0] > _DENSE_PAIRS_MAX:
        dist, _ = cKDTree(live).query(live, k=2)
        separation = min(separation, float(dist[:, 1].min()))
    return replace(
        stats,
        last_xy=last_xy,
        path_length_cells=stats.path_length_cells + flown,
        min_separation_cells=separation,
    )


@dataclass(frozen=True)
class RunMetrics:
    """One run of the metrics JSON; `extra` holds what `fly` and `replay` add to the contract.

    Two clocks time the covering of the last hotspot, the same way in every command:
    survey time from the first survey setpoint (what the planner is judged on: in
    `simulate`, steps x step period) and mission time from the connect (boot,
    take-off and waiting included; `simulate` has none of them, so there the two
    agree). `time_to_cover_all_s` is the deprecated old name of the mission time.
    """

    seed: int
    covered: int
    n_hotspots: int
    steps_to_cover_all: int | None
    survey_time_to_cover_all_s: float | None
    mission_time_to_cover_all_s: float | None
    path_length_m: tuple[float, ...]
    min_separation_m: float | None
    extra: Mapping[str, Any] = field(default_factory=dict)

    @property
    def time_to_cover_all_s(self) -> float | None:
        """Deprecated: the mission time (DESIGN.md)."""
        return self.mission_time_to_cover_all_s

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "seed": self.seed,
            "covered": self.covered,
            "n_hotspots": self.n_hotspots,
            "steps_to_cover_all": self.steps_to_cover_all,
            "time_to_cover_all_s": _round(self.mission_time_to_cover_all_s),
            "survey_time_to_cover_all_s": _round(self.survey_time_to_cover_all_s),
            "mission_time_to_cover_all_s": _round(self.mission_time_to_cover_all_s),
            "path_length_m": [_round(v) for v in self.path_length_m],
            "min_separation_m": _round(self.min_separation_m),
        }
        out.update(self.extra)
        return out


def run_metrics(
    coverage: CoverageState,
    tracks: TrackStats,
    *,
    seed: int,
    cell_m: float,
    survey_start_s: float | None,
    extra: Mapping[str, Any] | None = None,
) -> RunMetrics:
    """Summarise a run; None (JSON null) where a hotspot was missed, never a made-up number.

    Coverage times are mission times; `survey_start_s` is the mission time of the
    first survey setpoint (None: the survey never began).
    """
    done = coverage.all_covered and coverage.n_hotspots > 0
    last_s = float(np.nanmax(coverage.covered_t_s)) if done else None
    return RunMetrics(
        seed=seed,
        covered=coverage.n_covered,
        n_hotspots=coverage.n_hotspots,
        steps_to_cover_all=int(coverage.covered_step.max()) if done else None,
        survey_time_to_cover_all_s=(
            None if last_s is None or survey_start_s is None else last_s - survey_start_s
        ),
        mission_time_to_cover_all_s=last_s,
        path_length_m=tuple(float(v) * cell_m for v in tracks.path_length_cells),
        min_separation_m=(
            tracks.min_separation_cells * cell_m
            if math.isfinite(tracks.min_separation_cells)
            else None
        ),
        extra=dict(extra or {}),
    )


def cover_all_phrase(survey_s: float | None, mission_s: float | None) -> str:
    """How long covering every hotspot took, in the words fly and replay both print."""
    if survey_s is None or mission_s is None:
        return "not all"
    return f"all in {survey_s:.1f} s of survey ({mission_s:.1f} s of mission)"


class Counted(Protocol):
    """A run's outcome as fly's closing line and replay's summary count it."""

    @property
    def search(self) -> SearchTally | None: ...
    @property
    def residual_p(self) -> float | None: ...
    @property
    def covered(self) -> int: ...
    @property
    def n_hotspots(self) -> int: ...
    @property
    def survey_time_to_cover_all_s(self) -> float | None: ...
    @property
    def mission_time_to_cover_all_s(self) -> float | None: ...


def counted_phrase(run: Counted) -> str:
    """What a run did, in the words fly's closing line and replay's summary both use: a
    search by its tally (and what may remain), anything else by the hotspots covered."""
    if run.search is not None:
        said = run.search.phrase()
        p = run.residual_p
        return said if p is None else f"{said}; residual probability {p:.2f}"
    cover = cover_all_phrase(run.survey_time_to_cover_all_s, run.mission_time_to_cover_all_s)
    return f"covered {run.covered}/{run.n_hotspots} hotspots, {cover}"


@dataclass(frozen=True)
class SearchTally:
    """A searching run counted as its closing line, its heat map and its map count it:
    estimates resolved (a detection attributed, or given up) apart from the detections,
    never their sum; and, with a truth, the true hotspots found and placed."""

    estimates: int
    resolved: BoolArray  # (estimates,) a detection attributed to it, or given up
    detections: int
    detections_placed: int  # detection rows a pass covered
    n_true: int | None = None  # None: no truth known
    found: int = 0
    placed: int = 0

    @property
    def remaining(self) -> int:
        return self.estimates - int(np.count_nonzero(self.resolved))

    def phrase(self) -> str:
        """`placed 17/18 true hotspots (17 found); estimates: 12/20 resolved, 8 remain`."""
        if self.n_true is not None:
            what = f"placed {self.placed}/{self.n_true} true hotspots ({self.found} found)"
        else:
            what = f"{self.detections} hotspots detected, {self.detections_placed} with a sensor"
        resolved = int(np.count_nonzero(self.resolved))
        remain = "remains" if self.remaining == 1 else "remain"
        return f"{what}; estimates: {resolved}/{self.estimates} resolved, {self.remaining} {remain}"


def search_tally(coverage: CoverageState, found: FoundState | None = None) -> SearchTally:
    """The tally of a searching coverage (its `search` is set); `found` adds the truth."""
    search = present(coverage.search, "the coverage's search state")
    detection_rows = search.row_detection
    tally = SearchTally(
        estimates=int(search.est_xy.shape[0]),
        resolved=search.est_resolved | (search.unfound < ABANDON_BELOW),
        detections=int(np.count_nonzero(detection_rows)),
        detections_placed=int(np.count_nonzero(coverage.covered & detection_rows)),
    )
    if found is None:
        return tally
    return replace(
        tally,
        n_true=found.truth.count,
        found=int(np.count_nonzero(found.found)),
        placed=int(np.count_nonzero(found.placed)),
    )


def document(mission: str, algorithm: str, runs: Sequence[RunMetrics]) -> dict[str, Any]:
    """The whole metrics JSON document."""
    done = [r for r in runs if r.steps_to_cover_all is not None]
    steps = [float(r.steps_to_cover_all) for r in done if r.steps_to_cover_all is not None]
    survey = [r.survey_time_to_cover_all_s for r in done]
    mission_s = [r.mission_time_to_cover_all_s for r in done]
    summary: dict[str, Any] = {
        "completed": len(done),
        "median_steps": _median(steps),
        "median_time_s": _median(mission_s),  # deprecated: median_mission_time_s
        "median_survey_time_s": _median(survey),
        "median_mission_time_s": _median(mission_s),
    }
    summary.update(search_summary(runs))
    return {
        "mission": mission,
        "algorithm": algorithm,
        "runs": [r.to_json() for r in runs],
        "summary": summary,
    }


def _median(values: Sequence[float | None]) -> float | None:
    known = [v for v in values if v is not None]
    return _round(statistics.median(known)) if known else None


def dumps(doc: Mapping[str, Any]) -> str:
    """Deterministic JSON text: the same run gives the same bytes."""
    return json.dumps(doc, indent=2, allow_nan=False) + "\n"


def _round(value: float | None) -> float | None:
    return None if value is None else round(float(value), _DECIMALS)


def covered_hotspots(coverage: CoverageState) -> NDArray[np.int64]:
    """Indices of covered hotspots in the order they were covered."""
    idx = np.flatnonzero(coverage.covered)
    order = np.lexsort((idx, coverage.covered_t_s[idx]))
    result: NDArray[np.int64] = idx[order]
    return result


# Search fields (issue 10): only in a run that searched (uncertain estimates or a truth given),
# so the JSON of an exact mission is byte for byte what it was.
# ---------------------------------------------------------------------------


# The planner ended these surveys itself; a true hotspot then left unfound was given up on.
_GAVE_UP = ("confident", "all_found", "stalled")


def stop_fields(coverage: CoverageState, stop_reason: str) -> dict[str, Any]:
    """residual_p and stop_reason of a run that searched (no truth needed)."""
    search = present(coverage.search, "the coverage's search state")
    return {"residual_p": _round_p(search.residual_p), "stop_reason": stop_reason}


def _round_p(p: float) -> float:
    """A probability to 6 significant digits: a residual of 1e-9 stays readable, not 0."""
    return float(f"{p:.6g}")


def search_fields(found: FoundState, coverage: CoverageState, stop_reason: str) -> dict[str, Any]:
    """n_true, found, placed, unlisted_found, false_estimates_abandoned, time to place all,
    residual_p, stop_reason and true_abandoned (true hotspots unfound when the planner ended
    the survey itself: confident, all_found or stalled)."""
    truth = found.truth
    search = present(coverage.search, "the coverage's search state")
    real = np.zeros(search.est_xy.shape[0], dtype=np.bool_)
    real[truth.estimate[truth.estimate >= 0]] = True
    done = found.all_placed
    return {
        "n_true": truth.count,
        "found": int(np.count_nonzero(found.found)),
        "placed": int(np.count_nonzero(found.placed)),
        "unlisted_found": int(np.count_nonzero(found.found & (truth.estimate < 0))),
        "false_estimates_abandoned": int(
            np.count_nonzero(~real & (search.unfound < ABANDON_BELOW))
        ),
        "steps_to_place_all": (int(found.placed_step.max(initial=0)) if done else None),
        "time_to_place_all_s": (
            _round(float(np.nanmax(found.placed_t_s, initial=0.0))) if done else None
        ),
        "area_swept_fraction": _round(search.swept_fraction),
        **stop_fields(coverage, stop_reason),
        "true_abandoned": (int(np.count_nonzero(~found.found)) if stop_reason in _GAVE_UP else 0),
    }


def search_summary(runs: Sequence[RunMetrics]) -> dict[str, Any]:
    """placed_all (runs that placed a sensor at every true hotspot) and their median time;
    nothing for runs that did not search."""
    if not runs or any("n_true" not in r.extra for r in runs):
        return {}
    times = [r.extra["time_to_place_all_s"] for r in runs]
    done = [float(t) for t in times if t is not None]
    return {
        "placed_all": len(done),
        "median_time_to_place_all_s": _round(statistics.median(done)) if done else None,
    }
