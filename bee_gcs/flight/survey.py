"""The survey: plan from measured positions until the hotspots are covered or a limit is hit.

Each tick takes in the positions that arrived and advances coverage and tracks
(who is in the plan is the watch's business: watch.py); once a step period is
up, or every vehicle in the plan has reached its setpoint, it plans the next
step, and watches that the plan still advances.
"""

from __future__ import annotations

import asyncio
import math
from dataclasses import dataclass

import numpy as np

from bee_gcs import coverage as cov
from bee_gcs import found, metrics
from bee_gcs.flight import detections, sorties
from bee_gcs.flight.context import Flight
from bee_gcs.flight.failsafes import BATTERY_NOTE, Role
from bee_gcs.flight.separation import planning_mission
from bee_gcs.geo import cell_to_wgs84
from bee_gcs.model import GlobalSetpoint
from bee_gcs.optimiser import Planner, SortiePlanner
from bee_gcs.optimiser.deconflict import deconflict

# A vehicle within this many cells of its setpoint has reached it: plan the next step now.
_REACHED_CELLS = 1.0
# A setpoint that moved less than this (cells) between steps is unchanged.
_STILL_CELLS = 0.5
# Planning steps at a reached, unchanged setpoint without new coverage: a vehicle stalled;
# every vehicle in the plan stalled: the plan has stopped advancing and the survey ends.
# Once all have reached their setpoints a step is planned every tick: seconds, not minutes.
STALL_STEPS = 8
# A vehicle that came this much (metres) closer to its setpoint than ever before since it
# was set is still closing in, not stalled: the last metre to a drop point takes a
# multirotor several ticks. A new minimum, not any decrease: a hover's GPS jitter is no
# progress.
_CLOSING_M = 0.25


@dataclass(frozen=True)
class SurveyEnd:
    """Why the survey ended: the flight's status (DESIGN.md: `completed` only when the
    mission's goal was met) and the reason in words."""

    status: str  # completed | stalled | battery | no vehicle left | time limit | step limit
    reason: str


async def survey(f: Flight, planner: Planner) -> SurveyEnd:
    """Why the survey ended; the return phase takes over from whatever it leaves.

    A job of sorties (a SortiePlanner) runs its drops and turnarounds (sorties.py) in
    the survey's own task group, cancelled when it ends.
    """
    if isinstance(planner, SortiePlanner):
        f.sorties = sorties.start(f, planner)
    async with asyncio.TaskGroup() as tg:
        if f.sorties is not None:
            sorties.resume_grounded(f, f.sorties, tg)
        try:
            return await _survey(f, planner, tg)
        finally:
            if f.sorties is not None:
                for task in list(f.sorties.busy.values()):
                    task.cancel()


async def _survey(f: Flight, planner: Planner, tg: asyncio.TaskGroup) -> SurveyEnd:
    mission, limits = f.mission, f.mission.limits
    tick_s = 1.0 / mission.rates.telemetry_hz
    start_s = f.clock.now_s()
    next_plan_s = start_s
    setpoints = f.positions()
    for m in f.members:
        m.covered_xy = setpoints[m.index].copy()
    f.setpoints_at_start = {m.sysid: m.link.setpoints_sent for m in f.members}
    f.survey_start_s = start_s
    covered_at_plan = f.coverage.n_covered
    while True:
        # Sleep first: take in what arrived while we computed before judging ages.
        await asyncio.sleep(f.clock.wall_s(tick_s))
        now_s = f.clock.now_s()
        f.survey_span_s = (start_s, now_s)
        positions = f.positions()
        _account(f, positions, now_s)
        f.telemetry_age_s.extend(
            now_s - m.link.state.position_t_s
            for m in f.members
            if m.role is Role.PLAN and m.link.state.position_t_s is not None
        )
        active = np.array([m.role is Role.PLAN for m in f.members])
        search = f.coverage.search
        if search is None and f.coverage.all_covered:
            return SurveyEnd("completed", "all hotspots covered")
        # A search ends by its own posterior, never by a truth the ground may hold.
        done = cov.search_done(f.coverage)
        if done:
            why = _DONE_WHY[done].format(p=search.residual_p if search else 0.0)
            return _ended(f, done, SurveyEnd("completed", why))
        if now_s - start_s >= limits.max_flight_time_s:
            why = f"flight time limit ({limits.max_flight_time_s:g} s) reached"
            return _ended(f, "budget", SurveyEnd("time limit", why))
        if f.step >= limits.max_steps:
            why = f"step limit ({limits.max_steps}) reached"
            return _ended(f, "budget", SurveyEnd("step limit", why))
        turning = f.sorties is not None and bool(f.sorties.turning)
        if not active.any() and not turning:
            return _ended(f, "budget", _no_vehicle_left(f))
        reached = np.linalg.norm(positions - setpoints, axis=1) <= _REACHED_CELLS
        if f.sorties is not None:
            reached &= ~sorties.busy_mask(f.sorties, len(f.members))  # its own work
        if f.paused:
            continue  # holding where the pause found them
        if now_s >= next_plan_s or (active.any() and bool(reached[active].all())):
            # Every vehicle there before the period is up: planned early. Each plan starts
            # a new period, so `planning_steps` runs ahead of the metrics' steps (periods).
            f.early_steps += now_s < next_plan_s
            before = setpoints
            setpoints = await _plan(f, planner, positions, active, tg)
            next_plan_s = now_s + mission.step_period_s
            progressed = f.coverage.n_covered > covered_at_plan
            covered_at_plan = f.coverage.n_covered
            stalled = _watch_progress(
                f, positions, before, setpoints, reached, active, now_s, progressed
            )
            # In a job of sorties the ones hovering may be waiting while others drop, fly
            # home or swap: the plan stopped only when none of that is under way.
            if stalled and not (f.sorties is not None and f.sorties.busy):
                return _ended(f, "stalled", SurveyEnd("stalled", stalled))


def _no_vehicle_left(f: Flight) -> SurveyEnd:
    """Every vehicle left the plan: `battery` when each of them went home at its reserve."""
    if f.members and all(any(BATTERY_NOTE in why for why in m.failsafes) for m in f.members):
        return SurveyEnd("battery", "no vehicle left in the plan: every one at its battery reserve")
    return SurveyEnd("no vehicle left", "no vehicle left in the plan")


_DONE_WHY = {
    "all_found": "every hotspot found: none can remain",
    "confident": "confident: P(a hotspot remains undetected) = {p:.3g}",
}


def _ended(f: Flight, stop_reason: str, end: SurveyEnd) -> SurveyEnd:
    """The survey's end; when searching, its stop_reason is noted (runs[].stop_reason)."""
    if f.coverage.search is not None:
        f.stop_reason = stop_reason
    return end


async def _plan(
    f: Flight, planner: Planner, positions: np.ndarray, active: np.ndarray, tg: asyncio.TaskGroup
) -> np.ndarray:
    mission = f.mission
    rows = np.where(np.isfinite(positions), positions, np.asarray(mission.start))
    # A step of a large swarm takes tens of ms: in a worker thread, so the setpoint
    # stream and the telemetry keep their pace meanwhile. Nothing else plans or
    # touches the coverage while we wait.
    s = f.sorties
    if s is None:
        step = await asyncio.to_thread(planner.step, rows, f.coverage, active)
    else:
        supply = s.supply(f.clock.now_s())
        # A vehicle between sorties is still in the job: the planner plans its next one.
        in_job = active | supply.on_ground
        told = await asyncio.to_thread(s.planner.orders, rows, f.coverage, in_job, supply)
        step = sorties.apply(f, s, told, rows, active, tg)
    planned = np.asarray(step, dtype=np.float64)
    busy = (
        np.zeros(len(f.members), dtype=np.bool_)
        if s is None
        else sorties.busy_mask(s, len(f.members))
    )
    margin = mission.safety.geofence_margin_cells
    planned[:, 0] = np.clip(planned[:, 0], margin, mission.grid.size_x - 1 - margin)
    planned[:, 1] = np.clip(planned[:, 1], margin, mission.grid.size_y - 1 - margin)
    planned = _deconflict(f, rows, planned, active)
    lat, lon = cell_to_wgs84(mission, planned)
    for m in f.members:
        # Still in the plan, and no pause, after we planned: a pause's hold point stands,
        # and a vehicle out of the plan gets no more setpoints.
        # A vehicle the separation watchdog holds keeps its hold point, one in a drop or a
        # turnaround (sorties.py) its own setpoint.
        held = m.separation_hold is not None or busy[m.index]
        if active[m.index] and m.role is Role.PLAN and not f.paused and not held:
            m.link.setpoint = GlobalSetpoint(
                float(lat[m.index]), float(lon[m.index]), mission.survey_altitude_m
            )
    f.step += 1
    return planned


def _deconflict(f: Flight, rows: np.ndarray, planned: np.ndarray, active: np.ndarray) -> np.ndarray:
    """The planned moves made pairwise clear (optimiser/deconflict.py), in cells.

    Airborne vehicles out of the plan, those the watchdog holds and those in a drop
    or a turnaround are fixed points: ours are kept away from them, they are never commanded.
    """
    sep_cells = planning_mission(f.mission).safety.min_separation_m / f.mission.grid.cell_m
    up = np.array([not m.link.state.on_ground for m in f.members], dtype=np.bool_)
    movable = active & np.array([m.separation_hold is None for m in f.members], dtype=np.bool_)
    if f.sorties is not None:
        movable &= ~sorties.busy_mask(f.sorties, len(f.members))  # a drop holds its own point
    seen = (movable | up) & np.all(np.isfinite(rows), axis=1)
    out = planned.copy()
    out[seen] = deconflict(rows[seen], planned[seen], movable[seen], sep_cells)
    return out


def _watch_progress(
    f: Flight,
    positions: np.ndarray,
    before: np.ndarray,
    after: np.ndarray,
    reached: np.ndarray,
    active: np.ndarray,
    now_s: float,
    progressed: bool,
) -> str:
    """Count steps without progress per vehicle; the reason to end the survey, or ''."""
    still = np.linalg.norm(after - before, axis=1) < _STILL_CELLS
    off_m = np.linalg.norm(positions - after, axis=1) * f.mission.grid.cell_m
    floor_m = cov.survey_floor_m(f.mission.survey_altitude_m)
    for m in f.members:
        off = float(off_m[m.index]) if np.isfinite(off_m[m.index]) else math.inf
        closing = still[m.index] and math.isfinite(m.closest_m) and off < m.closest_m - _CLOSING_M
        m.closest_m = min(m.closest_m, off) if still[m.index] else off
        if progressed or closing or not (active[m.index] and reached[m.index] and still[m.index]):
            m.idle_steps = 0
            continue
        m.idle_steps += 1
        if m.idle_steps == STALL_STEPS:
            alt_m = m.link.state.rel_alt_m or 0.0
            why = (
                f"; it reports {alt_m:.1f} m, below the {floor_m:.1f} m from which its track counts"
                if alt_m < floor_m
                else ""
            )
            m.tell(
                now_s,
                f"stalled: {STALL_STEPS} steps at the same setpoint without new coverage{why}",
            )
    idle = [m for m in f.members if active[m.index]]
    if idle and all(m.idle_steps >= STALL_STEPS for m in idle):
        return (
            f"the plan stopped advancing: every vehicle in the plan held its setpoint for "
            f"{STALL_STEPS} steps without new coverage ({f.coverage.n_covered}/"
            f"{f.coverage.n_hotspots} covered)"
        )
    return ""


def _account(f: Flight, positions: np.ndarray, now_s: float) -> None:
    """Coverage and tracks from the measured segments since the last tick."""
    alt_min = cov.survey_floor_m(f.mission.survey_altitude_m)
    starts = np.array([m.covered_xy for m in f.members]).reshape(-1, 2)
    surveying = np.array(
        [
            m.role is Role.PLAN
            and (m.link.state.rel_alt_m or 0.0) >= alt_min
            and np.all(np.isfinite(positions[m.index]))
            and np.all(np.isfinite(starts[m.index]))
            for m in f.members
        ]
    )
    if surveying.any():
        if f.first_survey_sample_s is None:
            f.first_survey_sample_s = now_s
        # Steps in the metrics are nominal step periods since the first survey sample,
        # as in replay (and as the unit of time in simulate); re-plans are `planning_steps`.
        step = 1 + int((now_s - f.first_survey_sample_s) // f.mission.step_period_s)
        # The cameras' finds first: this tick's segment may place a sensor at them, for the
        # truth's accounting as for the coverage's detection rows (the survey may end on it).
        detections.take_camera(f, step)
        if f.found is not None and f.coverage.search is not None:
            # The detector model runs for the vehicles whose camera we have not heard.
            cameras = np.array([m.sysid in f.router.camera.cameras for m in f.members])
            f.found, new = found.advance(
                f.found,
                starts,
                positions,
                rng=f.detector,
                detect_radius=f.coverage.search.detect_radius,
                p_detect=f.coverage.search.p_detect,
                cover_radius=f.coverage.cover_radius,
                t_s=now_s,
                step=step,
                active=surveying,
                detecting=~cameras,
            )
            for i in new.tolist():
                by = f.members[int(f.found.found_by[i])].sysid
                x, y = f.found.truth.xy[i].tolist()
                detections.detected(f, x, y, source=f"vehicle {by} (ground model)", sysid=by)
        before = f.coverage.covered
        f.coverage = cov.advance(
            f.coverage, starts, positions, t_s=now_s, step=step, active=surveying
        )
        if f.bridge is not None:
            for k in np.flatnonzero(f.coverage.covered & ~before):
                x, y = (float(v) for v in f.coverage.hotspots_xy[k])
                by = f.members[int(f.coverage.covered_by[k])].sysid
                f.bridge.event(
                    "hotspot_covered",
                    t_s=now_s,
                    sysid=by,
                    message=f"hotspot {k} covered",
                    data={"index": int(k), "x": x, "y": y},
                )
    airborne = np.array([not m.link.state.on_ground for m in f.members])
    finite = np.all(np.isfinite(positions), axis=1)
    f.tracks = metrics.advance_tracks(f.tracks, positions, active=airborne & finite)
    for m in f.members:
        if finite[m.index]:
            m.covered_xy = positions[m.index].copy()
