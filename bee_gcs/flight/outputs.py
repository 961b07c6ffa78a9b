"""What a flight leaves behind: the tlog's clock marker and flushing, the outcome,
metrics.json, the heat map and the GeoJSON placements, and how well the GCS kept up.
"""

from __future__ import annotations

import asyncio
import dataclasses
import logging
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from bee_gcs import coverage as cov
from bee_gcs import metrics, report
from bee_gcs.drops import drop_fields
from bee_gcs.errors import present
from bee_gcs.flight.context import Flight, Member
from bee_gcs.flight.failsafes import Role
from bee_gcs.flight.vehicle_params import ParamChange
from bee_gcs.link.tlog import TlogWriter, clock_marker_frame, session_marker_frame
from bee_gcs.model import LandedState, MissionClock

log = logging.getLogger(__name__)

_FLIGHT_TIME_PERIOD_S = 0.25  # mission seconds between flight-time samples
# What a flight leaves in its folder: a folder holding any of these holds a flight already.
FLIGHT_FILES = (
    "flight.tlog",
    "journal.jsonl",
    "sitl.log",
    "metrics.json",
    "heatmap.png",
    "placements.geojson",
)


@dataclass(frozen=True)
class VehicleOutcome:
    sysid: int
    autopilot: str
    role: str  # its part at the end: down, pilot, "autopilot failsafe: MODE", lost, ...
    flight_time_s: float
    landed: str  # on_ground | in_air | takeoff | landing | unknown
    armed: bool
    failsafes: tuple[str, ...]
    link_quality_pct: float
    battery_pct: float | None
    telemetry_lag_max_s: float | None  # behind its own clock, at most (None: sent none)
    params_changed: tuple[ParamChange, ...] = ()  # by preflight's audit (flight/audit.py)

    def to_json(self) -> dict[str, Any]:
        return {
            "sysid": self.sysid,
            "autopilot": self.autopilot,
            "role": self.role,
            "flight_time_s": round(self.flight_time_s, 3),
            "landed_state": self.landed,
            "armed": self.armed,
            "failsafes": list(self.failsafes),
            "link_quality_pct": round(self.link_quality_pct, 2),
            "battery_pct": self.battery_pct,
            "telemetry_lag_max_s": _rounded(self.telemetry_lag_max_s),
            "params_changed": [c.to_json() for c in self.params_changed],
        }


@dataclass(frozen=True)
class FlightOutcome:
    """How a flight ended: `completed` only when the mission's goal was met (DESIGN.md)."""

    mission: str
    # completed | stalled | battery | no vehicle left | time limit | step limit | failed | aborted
    status: str
    phase: str
    reason: str
    covered: int
    n_hotspots: int
    duration_s: float
    vehicles: tuple[VehicleOutcome, ...]
    out_dir: Path
    survey_time_to_cover_all_s: float | None = None  # as in metrics.json (DESIGN.md)
    mission_time_to_cover_all_s: float | None = None
    search: metrics.SearchTally | None = None  # a searching flight counts by this
    # The posterior mass still unfound at the end (issue 19's `residual_p`), when known.
    residual_p: float | None = None
    setpoint_pauses: int = 0  # the swarm's setpoint stream paused (watch.py)
    setpoint_gap_max_s: float = 0.0
    # The separation watchdog's record: how many times a pair came inside the limit,
    # the closest two vehicles came (3D, airborne), and which two.
    separation_limit_m: float = 0.0
    separation_breaches: int = 0
    min_separation_m: float | None = None
    closest_pair: tuple[int, int] | None = None
    # Pairs launched closer than the limit (inside it until spread apart: no breach).
    crowded_launch_pairs: int = 0

    @property
    def goal_met(self) -> bool:
        return self.status == "completed"

    def __str__(self) -> str:
        down = sum(v.landed == "on_ground" and not v.armed for v in self.vehicles)
        others = "".join(
            f"; vehicle {v.sysid}: {v.role}, {v.landed}"
            for v in self.vehicles
            if not (v.landed == "on_ground" and not v.armed)
        )
        paused = ""
        if self.setpoint_pauses:
            paused = (
                f"; setpoint stream paused {self.setpoint_pauses} "
                f"{'time' if self.setpoint_pauses == 1 else 'times'} "
                f"(up to {self.setpoint_gap_max_s:.1f} s)"
            )
        counted = metrics.counted_phrase(self)
        return (
            f"{self.reason}: {counted}; "
            f"flight {self.duration_s:.0f} s (mission time); {down}/{len(self.vehicles)} "
            f"vehicles down{others}{paused}{self._separation()}"
        )

    def _separation(self) -> str:
        """Said only when it was broken or pads stood inside it: else the line is unchanged."""
        if self.min_separation_m is None:
            return ""
        n = self.crowded_launch_pairs
        crowded = (
            f"; {n} {'pair' if n == 1 else 'pairs'} launched inside the "
            f"{self.separation_limit_m:g} m limit"
            if n
            else ""
        )
        if not self.separation_breaches:
            if not crowded:
                return ""
            return f"{crowded} (closest {self.min_separation_m:.1f} m), none inside it once apart"
        times = "once" if self.separation_breaches == 1 else f"{self.separation_breaches} times"
        who = (
            "" if self.closest_pair is None else " (vehicles {} and {})".format(*self.closest_pair)
        )
        return (
            f"{crowded}; SEPARATION BROKEN {times}: closest {self.min_separation_m:.1f} m{who}, "
            f"limit {self.separation_limit_m:g} m"
        )


def write_clock_marker(tlog: TlogWriter, clock: MissionClock, *, gcs_sysid: int) -> float:
    """The first record: when the mission clock read 0, and its speedup, so a replay
    of a sped-up flight lands on the same mission times as the flight. That instant."""
    zero_unix_s = time.time() - (time.monotonic() - clock.start_monotonic_s)
    tlog.write(clock_marker_frame(gcs_sysid=gcs_sysid, speedup=clock.speedup), t_unix_s=zero_unix_s)
    return zero_unix_s


def write_session_marker(tlog: TlogWriter, session: int, *, gcs_sysid: int) -> None:
    """Where a resumed session starts in the tlog (fly --resume): a STATUSTEXT of ours,
    which replay reads past (the first session's clock marker keeps the mission clock)."""
    tlog.write(session_marker_frame(gcs_sysid=gcs_sysid, session=session))


async def flush_every(tlog: TlogWriter, period_s: float) -> None:
    """Flush the tlog every `period_s` wall seconds: a crash loses at most that much."""
    while True:
        await asyncio.sleep(period_s)
        tlog.flush()


async def time_flights(f: Flight) -> None:
    """Mission seconds each vehicle spends armed."""
    last_s = f.clock.now_s()
    while True:
        await asyncio.sleep(f.clock.wall_s(_FLIGHT_TIME_PERIOD_S))
        now_s = f.clock.now_s()
        for m in f.members:
            if m.link.state.armed:
                m.flight_time_s += now_s - last_s
        last_s = now_s


def outcome(f: Flight) -> FlightOutcome:
    vehicles = []
    for m in f.members:
        s = m.link.state
        landed = s.landed
        if not s.armed and s.last_heard_s is not None:
            # A disarmed multirotor is on the ground, whatever the last (1 Hz)
            # EXTENDED_SYS_STATE still said.
            landed = LandedState.ON_GROUND
        if f.silent(s) and m.role is not Role.DOWN:
            # Silent in the air: where it is, nobody knows. One seen down while heard is
            # down, however soon its link went (the stub stops before the outputs).
            landed = LandedState.UNKNOWN
        vehicles.append(
            VehicleOutcome(
                sysid=m.sysid,
                autopilot=s.autopilot.value,
                role=m.label,
                flight_time_s=m.flight_time_s,
                landed=landed.name.lower(),
                armed=s.armed,
                failsafes=tuple(m.failsafes),
                link_quality_pct=s.link.quality_pct,
                battery_pct=s.battery_pct,
                telemetry_lag_max_s=_lag_max_s(m),
                params_changed=tuple(m.params_changed),
            )
        )
    return FlightOutcome(
        mission=f.mission.name,
        status=f.status,
        phase=f.end_phase or f.phase,
        reason=f.reason or f.status,
        covered=f.coverage.n_covered,
        n_hotspots=f.coverage.n_hotspots,
        duration_s=f.clock.now_s(),
        vehicles=tuple(vehicles),
        out_dir=f.options.out_dir,
        search=None if f.coverage.search is None else metrics.search_tally(f.coverage, f.found),
        setpoint_pauses=f.setpoint_pauses,
        setpoint_gap_max_s=f.setpoint_gap_max_s,
        residual_p=None if f.coverage.search is None else f.coverage.search.residual_p,
        separation_limit_m=f.mission.safety.min_separation_m,
        separation_breaches=f.separation.breaches,
        min_separation_m=f.separation.min_m if math.isfinite(f.separation.min_m) else None,
        closest_pair=f.separation.pair,
        crowded_launch_pairs=f.separation.launched_crowded,
    )


def write_outputs(f: Flight) -> FlightOutcome:
    """metrics.json first (it must exist whatever happens), then the pictures."""
    result = outcome(f)
    out = f.options.out_dir
    extra = {
        "status": result.status,
        "phase": result.phase,
        "reason": result.reason,
        "duration_s": round(result.duration_s, 3),
        "planning_steps": f.step,
        "early_planning_steps": f.early_steps,
        "separation_breaches": f.separation.breaches,
        "separation_holds": f.separation.holds,
        "crowded_launch_pairs": f.separation.launched_crowded,
        "vehicles": [v.to_json() for v in result.vehicles],
        "ignored_sysids": {str(k): v for k, v in f.router.ignored_sysids.items()},
        "signing_rejected": f.router.signing_rejected.counts(),
        "gcs": _gcs_stats(f),
        "return_min_separation_m": (
            None if f.return_min_separation_m is None else round(f.return_min_separation_m, 3)
        ),
        "return_bands_m": list(f.return_alt_m),
    }
    camera = f.router.camera
    extra["camera"] = {
        "reports": camera.received,
        "copies": camera.copies,
        "invalid": camera.invalid,
        "dropped": camera.dropped,
        "hotspots": len(f.camera_hotspots),
        "seen_again": f.camera_seen_again,
        "vehicles": sorted(camera.cameras),
    }
    if f.router.forwards:
        extra["forward"] = [dataclasses.asdict(fw.counts()) for fw in f.router.forwards]
    if f.bridge is not None:
        extra["mqtt"] = dataclasses.asdict(f.bridge.stats)
    if f.coverage.search is not None:
        # The survey never ended by itself: the operator ended the flight, or it failed.
        stop = f.stop_reason or ("operator" if f.abort.is_set() else "failed")
        if f.found is not None:
            extra.update(metrics.search_fields(f.found, f.coverage, stop))
        else:
            extra.update(metrics.stop_fields(f.coverage, stop))
    if f.sorties is not None:
        extra.update(_drop_fields(f))
    run = metrics.run_metrics(
        cov.listed_only(f.coverage),
        f.tracks,
        seed=f.mission.seed,
        cell_m=f.mission.grid.cell_m,
        # The first survey setpoint goes out on the tick of the first survey sample.
        survey_start_s=f.first_survey_sample_s,
        extra=extra,
    )
    # Measured by the watchdog in 3D over every airborne phase, not the survey's tracks.
    run = dataclasses.replace(run, min_separation_m=result.min_separation_m)
    result = dataclasses.replace(
        result,
        survey_time_to_cover_all_s=run.survey_time_to_cover_all_s,
        mission_time_to_cover_all_s=run.mission_time_to_cover_all_s,
    )
    doc = metrics.document(f.mission.name, f.mission.algorithm.name, [run])
    (out / "metrics.json").write_text(metrics.dumps(doc), encoding="utf-8")
    if not f.router.vehicles:
        return result  # nothing heard: no pictures of nothing
    sysids = [m.sysid for m in f.members] or None
    try:
        report.write_heatmap(out / "heatmap.png", f.coverage, title=f.mission.name)
        report.write_placements(
            out / "placements.geojson", f.coverage, f.mission, vehicle_ids=sysids
        )
    except (OSError, ValueError) as exc:
        log.error("could not write the reports: %s", exc)
    log.info("outputs in %s", out)
    return result


def _drop_fields(f: Flight) -> dict[str, Any]:
    """runs[].sensors_placed, sorties, drops[], the times to place all (drops.py)."""
    s = present(f.sorties, "the flight's sorties")
    search = f.coverage.search
    if search is None:
        rows, to_place, truth_xy = f.coverage.hotspots_xy, f.coverage.n_hotspots, None
    else:  # searching: a drop's hotspot is the found one (a detection row), as in simulate
        rows = f.coverage.hotspots_xy[search.row_detection]
        to_place = f.found.truth.count if f.found is not None else len(rows)
        truth_xy = None if f.found is None else f.found.truth.xy
    return drop_fields(
        s.drops,
        f.mission,
        hotspots_xy=rows,
        to_place=to_place,
        survey_start_s=f.first_survey_sample_s,
        truth_xy=truth_xy,
    ) | {"failed_releases": s.failed_releases, "unanswered_releases": s.unanswered_releases}


def _gcs_stats(f: Flight) -> dict[str, float | None]:
    """How well the GCS kept up: setpoint rate, control-tick lateness, telemetry age."""

    def pct(values: Any, q: float, scale: float = 1.0) -> float | None:
        return round(float(np.percentile(list(values), q)) * scale, 3) if values else None

    rate = None
    if f.survey_span_s is not None and f.members:
        span_s = f.survey_span_s[1] - f.survey_span_s[0]
        sent = [m.link.setpoints_sent - f.setpoints_at_start.get(m.sysid, 0) for m in f.members]
        rate = round(float(np.mean(sent)) / span_s, 3) if span_s > 0 else None
    lateness = f.router.tick_lateness_s
    lags = [lag_s for m in f.members if (lag_s := _lag_max_s(m)) is not None]
    return {
        "time_to_airborne_s": None if f.airborne_t_s is None else round(f.airborne_t_s, 3),
        "setpoint_rate_hz": rate,  # per vehicle, mission time, during the survey
        "tick_lateness_ms_p50": pct(lateness, 50, 1000.0),  # wall time
        "tick_lateness_ms_p99": pct(lateness, 99, 1000.0),
        "telemetry_age_s_p99": pct(f.telemetry_age_s, 99),  # mission time
        # Ticks of the GCS late by more than 0.25 s (mission): it could not hold --speedup.
        "stalls": len(f.stalls),
        "stalled_s": round(sum(late_s for _, late_s in f.stalls), 3),
        # Telemetry behind the vehicles' own clock (flight/lag.py; None: no clock heard),
        # the largest over every vehicle, mission seconds; and the warnings of it.
        "telemetry_lag_max_s": _rounded(max(lags, default=None)),
        "telemetry_lag_warnings": f.lag_warnings,
        # Our own setpoint stream stopping (watch.py): the swarm's pauses, every vehicle's
        # gaps in them, and the longest gap, mission seconds.
        "setpoint_pauses": f.setpoint_pauses,
        "setpoint_gaps": f.setpoint_gaps,
        "setpoint_gap_max_s": round(f.setpoint_gap_max_s, 3),
    }


def _lag_max_s(m: Member) -> float | None:
    """The most its telemetry arrived behind its own clock; None if it sent no clock."""
    return None if m.telemetry_lag.clock_s is None else m.telemetry_lag.max_s


def _rounded(value_s: float | None) -> float | None:
    return None if value_s is None else round(value_s, 3)
