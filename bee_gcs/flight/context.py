"""The state one flight shares between its phases, failsafes, operator and outputs.

`Flight` is mutable and owned by the flight's one TaskGroup: the phases, the
failsafes and the operator's commands change it, the display, MQTT and the
outputs read it. It is given its router and clock when it is made.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import math
from collections import deque
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from bee_gcs import coverage as cov
from bee_gcs import found, metrics
from bee_gcs.flight import lag
from bee_gcs.flight.failsafes import OffboardLoss, Orders, Role, label
from bee_gcs.flight.journal import Resumed
from bee_gcs.flight.sortie_state import SortieState
from bee_gcs.flight.vehicle_params import ParamChange
from bee_gcs.geo import wgs84_to_cell
from bee_gcs.link.router import Router
from bee_gcs.link.tlog import TlogWriter
from bee_gcs.link.vehicle import VehicleLink
from bee_gcs.map.settings import MapSettings
from bee_gcs.mission import Mission
from bee_gcs.model import Autopilot, EventKind, GlobalSetpoint, MissionClock, VehicleState
from bee_gcs.mqtt import MqttBridge
from bee_gcs.mqtt.payloads import JsonScalar
from bee_gcs.truth import Truth

log = logging.getLogger(__name__)

# Telemetry ages kept for the metrics' p99 (a bounded sample of the latest).
_AGES_KEPT = 100_000
_STALLS_KEPT = 1_000


@dataclass(frozen=True, kw_only=True)
class FlyOptions:
    """How to fly: where the vehicles are, or start the SITL stub; where the outputs go."""

    connect: tuple[str, ...] = ()  # empty: mission.vehicles.connect
    forward: tuple[str, ...] = ()  # other ground stations (QGC), as MAVProxy's --out
    sitl: bool = False
    speedup: float = 1.0
    sitl_autopilot: str = "ardupilot"
    out_dir: Path
    quiet: bool = False
    sitl_args: tuple[str, ...] = ()
    map: MapSettings | None = None  # serve the operator's web map
    # Where the hotspots really are (--truth): the ground runs the camera model on telemetry.
    truth: Truth | None = None
    # --resume FLIGHT_DIR: the journal of the flight whose fly died (flight/resume.py).
    resume: Resumed | None = None


@dataclass
class SeparationRecord:
    """What the watchdog saw over the whole flight (mutable, owned by the flight)."""

    min_m: float = math.inf  # smallest 3D distance of two airborne vehicles
    pair: tuple[int, int] | None = None  # the two vehicle ids at that distance
    breaches: int = 0  # times a pair came inside the limit
    holds: int = 0  # times a vehicle of ours was held apart
    inside: set[tuple[int, int]] = field(default_factory=set)  # pairs inside it now
    # Pairs whose launch points were closer than the limit (take-off, phases.py): inside it
    # without a breach until first measured apart (spread.py spreads them), then as any.
    crowded: set[tuple[int, int]] = field(default_factory=set)
    launched_crowded: int = 0  # how many pairs that was at take-off


@dataclass
class Member:
    """One vehicle's place in this flight (mutable, owned by the flight)."""

    index: int
    link: VehicleLink
    clock: MissionClock
    role: Role = Role.GROUND  # failsafes.py decides
    role_mode: str = ""  # with Role.FAILSAFE: the mode its autopilot chose
    failsafes: list[str] = field(default_factory=list)
    # What we told it (failsafes.Orders): the mode we last commanded, whether we armed
    # it, whether we sent it home; commands of ours under way, the modes they may show
    # meanwhile, and until when a command nobody confirms may still be taking effect
    # (mission seconds).
    commanded_mode: str | None = None
    armed_by_us: bool = False
    home_commanded: bool = False
    pending: int = 0
    expected_modes: set[str] = field(default_factory=set)
    settle_until_s: float = 0.0
    # A PX4's own fallback when our setpoints stop (read at preflight; None: not known).
    offboard_loss: OffboardLoss | None = None
    gaps_told: int = 0  # of its link's setpoint gaps, those the watch has counted
    # How far behind its own clock its telemetry arrives (lag.py), and the lag last
    # warned about (watch.py).
    telemetry_lag: lag.LagState = field(default_factory=lag.initial)
    lag_warned_s: float = 0.0
    idle_steps: int = 0  # planning steps spent at an unchanged setpoint without new coverage
    closest_m: float = math.inf  # nearest it came to that setpoint since it was set
    flight_time_s: float = 0.0  # mission seconds armed
    covered_xy: np.ndarray = field(default_factory=lambda: np.full(2, np.nan))
    action: asyncio.Task[None] | None = None
    # Where the separation watchdog holds it, apart from another vehicle (separation.py):
    # the survey gives it no setpoint meanwhile.
    separation_hold: GlobalSetpoint | None = None
    # Its share of the phases (preflight, take-off): cancelled with its action on release.
    work: set[asyncio.Task[None]] = field(default_factory=set)
    bridge: MqttBridge | None = None
    params_changed: list[ParamChange] = field(default_factory=list)  # by preflight's audit
    # The mission's cruise speed once it is airborne: said again after each mode we command.
    cruise_speed_m_s: float | None = None

    @property
    def sysid(self) -> int:
        """The vehicle id (link/identity.py): its sysid, unless another network has it."""
        return self.link.vehicle_id

    @property
    def label(self) -> str:
        """Its role as the table, MQTT and metrics.json show it."""
        return label(self.role, self.role_mode)

    def orders(self, now_s: float) -> Orders:
        settling = self.pending > 0 or now_s < self.settle_until_s or self.busy
        if not settling:
            self.expected_modes.clear()  # what they were waiting for has shown, or not
        return Orders(
            mode=self.commanded_mode,
            armed=self.armed_by_us,
            settling=settling,
            expected=frozenset(self.expected_modes),
            home=self.home_commanded,
        )

    def expect(self, *modes: str) -> None:
        """Our command (or action) under way may show these modes until it settles."""
        self.expected_modes.update(modes)

    @contextlib.contextmanager
    def commanding(self) -> Iterator[None]:
        """A command of ours is under way: its effect is not to be judged as someone else's."""
        self.pending += 1
        try:
            yield
        finally:
            self.pending -= 1

    @property
    def busy(self) -> bool:
        """An action (rejoin, home) of its own is under way."""
        return self.action is not None and not self.action.done()

    def cancel_action(self) -> None:
        if self.action is not None and not self.action.done():
            self.action.cancel()

    def own(self, task: asyncio.Task[None]) -> asyncio.Task[None]:
        """A phase's task for this vehicle alone: cancelled if the vehicle is released."""
        self.work.add(task)
        task.add_done_callback(self.work.discard)
        return task

    def cancel_all(self) -> None:
        """Stop everything under way for this vehicle (but the task calling this)."""
        me = asyncio.current_task()
        for task in (self.action, *self.work):
            if task is not None and task is not me and not task.done():
                task.cancel()

    def note(self, t_s: float, what: str, *, kind: EventKind = "failsafe") -> None:
        """Record a failsafe (metrics.json), log it and tell MQTT."""
        self.failsafes.append(f"{t_s:.1f}s {what}")
        self.tell(t_s, what, kind=kind)

    def tell(
        self,
        t_s: float,
        what: str,
        *,
        kind: EventKind = "failsafe",
        data: Mapping[str, JsonScalar] | None = None,
    ) -> None:
        """Log it and tell MQTT (not a failsafe of the metrics)."""
        log.warning("vehicle %d: %s", self.sysid, what, extra={"vehicle_id": self.sysid})
        if self.bridge is not None:
            self.bridge.event(kind, t_s=t_s, sysid=self.sysid, message=what, data=data)


class Flight:
    """Everything one flight knows; see the module docstring for who changes what."""

    def __init__(
        self,
        mission: Mission,
        options: FlyOptions,
        *,
        router: Router,
        clock: MissionClock,
        bridge: MqttBridge | None = None,
    ) -> None:
        self.mission = mission
        self.options = options
        self.router = router
        self.clock = clock
        self.bridge = bridge
        self.phase = "connect"
        self.members: list[Member] = []
        n = mission.vehicles.count
        searching = True if options.truth is not None else None
        self.coverage = cov.for_mission(mission, n_vehicles=n, searching=searching)
        # With a truth, the detector runs here on the measured tracks (no camera on board).
        self.found = None if options.truth is None else found.initial(options.truth, n)
        self.detector = found.detector_rng(mission.seed)
        self.tracks = metrics.initial_tracks(n)
        # Hotspots the vehicles' cameras detected (cells), and reports of one seen again.
        self.camera_hotspots: list[tuple[float, float]] = []
        self.camera_seen_again = 0
        # Each vehicle's landing spot (cells) and return altitude (m), given before arming
        # (flight/plans.py; None and () without a geofence).
        self.landing_xy: np.ndarray | None = None
        self.sorties: SortieState | None = None  # a job of sorties (survey.py sets it)
        self.return_alt_m: tuple[float, ...] = ()
        # The smallest 3D distance between two armed vehicles during the return (homeward.py).
        self.return_min_separation_m: float | None = None
        self.step = 0  # planner steps in the survey (`planning_steps`)
        self.early_steps = 0  # of them, planned before the step period was up
        self.paused = False
        self.status = "completed"
        self.reason = ""
        # Why a searching survey ended (confident, all_found, budget, stalled; '' until it did;
        # operator when the operator ended it first): runs[].stop_reason.
        self.stop_reason = ""
        self.tlog: TlogWriter | None = None  # flight.tlog, for the GCS's own records in it
        self.end_phase = ""
        self.hard_abort = False
        self.airborne_t_s: float | None = None
        self.survey_start_s: float | None = None
        self.first_survey_sample_s: float | None = None
        self.survey_span_s: tuple[float, float] | None = None
        self.setpoints_at_start: dict[int, int] = {}
        self.telemetry_age_s: deque[float] = deque(maxlen=_AGES_KEPT)
        # Late ticks of the GCS itself: (mission time, mission seconds late).
        self.stalls: deque[tuple[float, float]] = deque(maxlen=_STALLS_KEPT)
        self.swarm_silent = False  # every vehicle fell silent at once (watch.py)
        self.lag_warnings = 0  # warnings of telemetry behind the vehicles' clock (watch.py)
        # Gaps in our setpoint streams (watch.py): per vehicle, the pauses of the swarm's
        # stream they make up, the longest, and when the last one ended (mission seconds).
        self.setpoint_gaps = 0
        self.setpoint_pauses = 0
        self.setpoint_gap_max_s = 0.0
        self.setpoint_gap_last_s = -np.inf
        # The pause under way: each vehicle's longest gap in it (told when it is over).
        self.pause_gaps: dict[int, float] = {}
        self.separation = SeparationRecord()  # what the separation watchdog saw
        self.abort = asyncio.Event()
        # Set when the operator sends every vehicle home over MQTT: (mode, what they said).
        self.operator_stop: tuple[str, str] | None = None

    def finish(self, status: str, reason: str, *, phase: str | None = None) -> None:
        self.status = status
        self.reason = reason
        self.end_phase = phase or self.phase

    def known(self) -> list[VehicleLink]:
        """The vehicles heard well enough to know their autopilot."""
        return [v for v in self.router.vehicles.values() if v.autopilot is not Autopilot.UNKNOWN]

    def silence_s(self, state: VehicleState, now_s: float | None = None) -> float:
        """Mission seconds since the vehicle was last heard, less our own stalls since."""
        if state.last_heard_s is None:
            return float("inf")
        t_s = self.clock.now_s() if now_s is None else now_s
        return max(0.0, t_s - state.last_heard_s - self.stalled_since(state.last_heard_s))

    def stalled_since(self, t_s: float) -> float:
        """Mission seconds the GCS itself stalled (its tick came late) after `t_s`."""
        stalled_s = 0.0
        for at_s, late_s in reversed(self.stalls):  # newest first; they are in time order
            if at_s <= t_s:
                break
            stalled_s += late_s
        return stalled_s

    def silent(self, state: VehicleState, now_s: float | None = None) -> bool:
        """Not heard for longer than the mission's link-lost time (our own stalls aside)."""
        return self.silence_s(state, now_s) > self.mission.safety.link_lost_s

    def positions(self) -> np.ndarray:
        """Every member's last measured position in the grid, (n, 2) cells (nan before any)."""
        n = len(self.members)
        lat = np.full(n, np.nan)
        lon = np.full(n, np.nan)
        for m in self.members:
            s = m.link.state
            if s.lat_deg is not None and s.lon_deg is not None:
                lat[m.index], lon[m.index] = s.lat_deg, s.lon_deg
        xy = wgs84_to_cell(self.mission, lat, lon) if n else np.zeros((0, 2))
        return np.asarray(xy, dtype=np.float64).reshape(n, 2)
