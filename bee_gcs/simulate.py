"""Headless runs of a planner with ideal kinematics: a vehicle reaches its setpoint each step."""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np

from bee_gcs import coverage as cov
from bee_gcs import found as fnd
from bee_gcs.drops import drop_fields
from bee_gcs.errors import RunTimeoutError, present
from bee_gcs.fence import landing_spots
from bee_gcs.metrics import RunMetrics, advance_tracks, initial_tracks, run_metrics, search_fields
from bee_gcs.mission import Mission
from bee_gcs.optimiser import Planner, SortiePlanner, make_planner
from bee_gcs.search_state import SearchState, is_uncertain
from bee_gcs.sortie_fleet import SortieFleet
from bee_gcs.truth import Truth, draw_truth, truth_rng


@dataclass(frozen=True)
class SimulatedRun:
    metrics: RunMetrics
    coverage: cov.CoverageState
    tracks_xy: np.ndarray  # (steps + 1, n, 2) cells, the start included
    found: fnd.FoundState | None = None  # when searching: the truth and what was found of it
    # With keep_posterior: the search state after every step (immutable values, shared not copied).
    searches: tuple[SearchState, ...] = ()
    fleet: SortieFleet | None = None  # a job of sorties: its drops, landings, supply at the end
    # Why a searching run ended (docs/DESIGN.md: runs[].stop_reason); '' when it did not search.
    stop_reason: str = ""


def run_once(
    mission: Mission,
    *,
    seed: int,
    algorithm: str | None = None,
    levy_weight: float | None = None,
    params: Mapping[str, float] | None = None,
    max_steps: int | None = None,
    truth: Truth | None = None,
    planner: Planner | None = None,
    keep_posterior: bool = False,
    idle_stop: int | None = None,
    stop_at: float | None = None,
) -> SimulatedRun:
    """Fly one seeded run until every hotspot is covered or the step cap is hit; a searching
    run until the stopping rule holds (`coverage.search_done`: the probability that a
    hotspot remains undetected is below 1 - confidence) or the cap is hit.

    The run searches when the mission is uncertain or `truth` is given; without
    `truth` one is drawn from the estimates (`bee_gcs.truth`). Neither the
    planner (`planner`, else `make_planner(algorithm)`) nor the end of the run
    sees the truth: it only scores the run. With `idle_stop`, the run also ends
    (`stalled`) once no vehicle has moved for that many steps in a row (every
    planner holds when it has nothing left to do, so the rest of the cap would
    change nothing). With `stop_at` (a `time.monotonic()` value),
    RunTimeoutError once a step starts past it.
    """
    rng = np.random.default_rng(seed)
    if planner is None:
        planner = make_planner(
            algorithm or mission.algorithm.name,
            mission,
            rng,
            levy_weight=levy_weight,
            params=params,
        )
    n = mission.vehicles.count
    positions = np.tile(np.asarray(mission.start, dtype=np.float64), (n, 1))
    active = np.ones(n, dtype=np.bool_)
    searching = truth is not None or is_uncertain(mission)
    coverage = cov.for_mission(mission, searching=searching)
    found: fnd.FoundState | None = None
    detector = fnd.detector_rng(seed)
    if searching:
        found = fnd.initial(draw_truth(mission, truth_rng(seed)) if truth is None else truth, n)
    posteriors: list[SearchState] = []
    # The launch point is shared in simulate, so separation is measured from the first step on.
    tracks = initial_tracks(n, positions)
    history = [positions]
    cap = max_steps if max_steps is not None else mission.limits.max_steps
    fleet = (
        SortieFleet.start(mission, planner, landing_spots(mission, positions))
        if isinstance(planner, SortiePlanner)
        else None
    )
    by_pass = mission.vehicles.payload is None
    idle = 0
    reason = "budget" if searching else ""
    for step in range(1, cap + 1):
        if stop_at is not None and time.monotonic() > stop_at:
            raise RunTimeoutError(step - 1)
        if fleet is None:
            setpoints = planner.step(positions, coverage, active)
        else:
            setpoints = fleet.step(positions, coverage, active)
        still = np.array_equal(setpoints, positions) and not (fleet is not None and fleet.busy)
        idle = idle + 1 if still else 0
        t_s = step * mission.step_period_s
        if found is not None:
            search = present(coverage.search, "the coverage's search state")
            found, new = fnd.advance(
                found,
                positions,
                setpoints,
                rng=detector,
                detect_radius=search.detect_radius,
                p_detect=search.p_detect,
                cover_radius=coverage.cover_radius,
                t_s=t_s,
                step=step,
                by_pass=by_pass,
            )
            for i in new.tolist():
                coverage = cov.with_detection(coverage, *found.truth.xy[i].tolist())
        coverage = cov.advance(coverage, positions, setpoints, t_s=t_s, step=step)
        if fleet is not None:
            coverage, found = fleet.release(coverage, found, setpoints, t_s=t_s, step=step)
        tracks = advance_tracks(tracks, setpoints)
        positions = setpoints
        history.append(positions)
        if keep_posterior and coverage.search is not None:
            posteriors.append(coverage.search)
        if found is None and coverage.all_covered:
            break
        if found is not None and cov.search_done(coverage):
            reason = cov.search_done(coverage)
            break
        if idle_stop is not None and idle >= idle_stop:
            reason = "stalled" if searching else reason
            break
    extra = {} if found is None else search_fields(found, coverage, reason)
    if fleet is not None:
        extra.update(_drop_fields(mission, fleet, coverage, found))
    # The first setpoint goes out at t = 0; there is no connect or take-off before it.
    metrics = run_metrics(
        cov.listed_only(coverage),
        tracks,
        seed=seed,
        cell_m=mission.grid.cell_m,
        survey_start_s=0.0,
        extra=extra,
    )
    return SimulatedRun(
        metrics=metrics,
        coverage=coverage,
        tracks_xy=np.stack(history),
        found=found,
        searches=tuple(posteriors),
        stop_reason=reason,
        fleet=fleet,
    )


def _drop_fields(
    mission: Mission,
    fleet: SortieFleet,
    coverage: cov.CoverageState,
    found: fnd.FoundState | None,
) -> dict[str, object]:
    if found is None:
        return drop_fields(
            fleet.drops,
            mission,
            hotspots_xy=coverage.hotspots_xy,
            to_place=coverage.n_hotspots,
            survey_start_s=0.0,
        )
    search = present(coverage.search, "the coverage's search state")
    return drop_fields(
        fleet.drops,
        mission,
        hotspots_xy=coverage.hotspots_xy[search.row_detection],
        to_place=found.truth.count,
        survey_start_s=0.0,
        truth_xy=found.truth.xy,
    )


def run_many(
    mission: Mission,
    seeds: list[int],
    *,
    algorithm: str | None = None,
    levy_weight: float | None = None,
    on_run: Callable[[SimulatedRun], None] | None = None,
) -> list[SimulatedRun]:
    """Run every seed in turn."""
    runs = []
    for seed in seeds:
        run = run_once(mission, seed=seed, algorithm=algorithm, levy_weight=levy_weight)
        runs.append(run)
        if on_run is not None:
            on_run(run)
    return runs
