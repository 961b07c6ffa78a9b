"""The composition root of `bee-gcs fly`: links, planner, failsafes, log and display.

One TaskGroup runs the router (ports, HEARTBEAT, setpoint stream), the tlog
flusher, the display and the phases: connect, preflight, takeoff, survey,
return, done. Every phase has a timeout from the mission and fails with a
message naming the vehicles at fault. Whatever happens, the vehicles that are
in the air are told to come home before the GCS lets go of them, and the
metrics are written with the reason the flight ended.
"""

from __future__ import annotations

import asyncio
import contextlib
import dataclasses
import hashlib
import logging
import os
import signal
import sys
import time
from collections import deque
from collections.abc import AsyncIterator, Awaitable, Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from bee_gcs import coverage as cov
from bee_gcs import metrics, report
from bee_gcs.commands import (
    AddHotspotCommand,
    Command,
    LandCommand,
    PauseCommand,
    RemoveHotspotCommand,
    ResumeCommand,
    RtlCommand,
)
from bee_gcs.display import Display, VehicleRow
from bee_gcs.errors import (
    AbortedError,
    CommandError,
    CommandRejectedError,
    CommandTimeoutError,
    ConnectionUrlError,
    InputError,
    MissionFailedError,
)
from bee_gcs.geo import cell_to_wgs84, wgs84_to_cell
from bee_gcs.link.router import Router, RouterParams
from bee_gcs.link.tlog import TlogWriter, clock_marker_frame
from bee_gcs.link.transport import parse_url
from bee_gcs.link.vehicle import (
    ESTIMATOR_MESSAGE,
    LAND_MODE,
    PLAN_MODE,
    RTL_MODE,
    TELEMETRY_MESSAGES,
    UNUSED_MESSAGES,
    CommandParams,
    VehicleLink,
)
from bee_gcs.mission import Mission
from bee_gcs.model import Autopilot, GlobalSetpoint, LandedState, MissionClock, VehicleState
from bee_gcs.mqtt import CoverageSnapshot, EventKind, MqttBridge, SwarmSnapshot, VehicleSnapshot
from bee_gcs.optimiser import Planner, make_planner

log = logging.getLogger(__name__)

# A vehicle within this many cells of its setpoint has reached it: plan the next step now.
_REACHED_CELLS = 1.0
# Survey altitude reached, for take-off and for coverage (fraction of survey_altitude_m).
_AT_ALTITUDE = 0.9
# PX4 wants setpoints streaming before it accepts OFFBOARD (mission seconds).
_PX4_PRESTREAM_S = 1.0
_ARM_RETRY_S = 1.0
_REJOIN_TRIES = 4
_REJOIN_PAUSE_S = 0.5
_TLOG_FLUSH_S = 0.5  # wall seconds: a crash loses at most this much of the log
_STUB_STOP_S = 5.0
_STUB_READY_S = 30.0
_SITL_SPACING_M = 5.0
_AGES_KEPT = 100_000
# Phases in which the survey is still to come or going on.
_BEFORE_RETURN = frozenset({"connect", "preflight", "takeoff", "survey"})


@dataclass(frozen=True, kw_only=True)
class FlyOptions:
    """How to fly: where the vehicles are, or start the SITL stub; where the outputs go."""

    connect: tuple[str, ...] = ()  # empty: mission.vehicles.connect
    sitl: bool = False
    speedup: float = 1.0
    sitl_autopilot: str = "ardupilot"
    out_dir: Path
    quiet: bool = False
    sitl_args: tuple[str, ...] = ()


@dataclass(frozen=True)
class VehicleOutcome:
    sysid: int
    autopilot: str
    flight_time_s: float
    landed: str  # on_ground | in_air | takeoff | landing | unknown
    armed: bool
    failsafes: tuple[str, ...]
    link_quality_pct: float
    battery_pct: float | None

    def to_json(self) -> dict[str, Any]:
        return {
            "sysid": self.sysid,
            "autopilot": self.autopilot,
            "flight_time_s": round(self.flight_time_s, 3),
            "landed_state": self.landed,
            "armed": self.armed,
            "failsafes": list(self.failsafes),
            "link_quality_pct": round(self.link_quality_pct, 2),
            "battery_pct": self.battery_pct,
        }


@dataclass(frozen=True)
class FlightOutcome:
    """How a flight ended."""

    mission: str
    status: str  # completed | failed | aborted
    phase: str
    reason: str
    covered: int
    n_hotspots: int
    duration_s: float
    vehicles: tuple[VehicleOutcome, ...]
    out_dir: Path

    def __str__(self) -> str:
        down = sum(v.landed == "on_ground" and not v.armed for v in self.vehicles)
        return (
            f"{self.reason}: {self.covered}/{self.n_hotspots} hotspots covered in "
            f"{self.duration_s:.0f} s (mission time); {down}/{len(self.vehicles)} vehicles down"
        )


@dataclass
class _Member:
    """One vehicle's place in this flight (mutable, owned by the flight)."""

    index: int
    link: VehicleLink
    role: str = "ground"  # ground | takeoff | plan | lost | home | down
    failsafes: list[str] = field(default_factory=list)
    home_commanded: bool = False
    flight_time_s: float = 0.0  # mission seconds armed
    covered_xy: np.ndarray = field(default_factory=lambda: np.full(2, np.nan))
    action: asyncio.Task[None] | None = None
    bridge: MqttBridge | None = None

    @property
    def sysid(self) -> int:
        return self.link.sysid

    def note(self, t_s: float, what: str, *, kind: EventKind = "failsafe") -> None:
        """Record a failsafe (metrics.json), log it and tell MQTT."""
        self.failsafes.append(f"{t_s:.1f}s {what}")
        log.warning("vehicle %d: %s", self.sysid, what, extra={"vehicle_id": self.sysid})
        if self.bridge is not None:
            self.bridge.event(kind, t_s=t_s, sysid=self.sysid, message=what)


async def fly(mission: Mission, options: FlyOptions) -> FlightOutcome:
    """Fly `mission`; write flight.tlog, metrics.json, heatmap.png and placements.geojson.

    Raises MissionFailedError (a phase failed or timed out) or AbortedError
    (SIGINT/SIGTERM) after the outputs are written.
    """
    if options.speedup <= 0:
        raise InputError(f"--speedup must be > 0 (got {options.speedup})")
    # Bad input is rejected before anything connects; building the planner can also
    # take a while, which must not happen with vehicles in the air.
    planner = make_planner(mission.algorithm.name, mission, np.random.default_rng(mission.seed))
    for url in options.connect:
        try:
            parse_url(url)
        except ConnectionUrlError as exc:
            raise InputError(f"--connect {exc}") from exc
    signing_key = _signing_key(mission)
    bridge = MqttBridge.from_mission(mission)  # a bad mqtt.url fails here, before anything
    options.out_dir.mkdir(parents=True, exist_ok=True)
    flight = _Flight(mission, options, planner=planner, signing_key=signing_key, bridge=bridge)
    with TlogWriter(options.out_dir / "flight.tlog") as tlog:
        # The first record marks when the mission clock read 0 and its speedup, so a
        # replay of a sped-up flight lands on the same mission times as the flight.
        zero_unix_s = time.time() - (time.monotonic() - flight.clock.start_monotonic_s)
        tlog.write(
            clock_marker_frame(gcs_sysid=mission.link.gcs_sysid, speedup=options.speedup),
            t_unix_s=zero_unix_s,
        )
        flight.router = Router(flight.router_params(), clock=flight.clock, tlog=tlog)
        try:
            try:
                await flight.run(tlog)
            except BaseExceptionGroup as group:
                raise _leaf(group) from None
        except asyncio.CancelledError:
            if not flight.hard_abort:
                raise
            current = asyncio.current_task()
            if current is not None:
                current.uncancel()
            flight.finish("aborted", "aborted by the operator (second signal: RTL sent)")
        except MissionFailedError as exc:
            flight.finish("failed", exc.reason, phase=exc.phase)
        except AbortedError as exc:
            flight.finish("aborted", str(exc))
        except BaseException as exc:
            flight.finish("failed", f"internal error: {exc!r}")
            raise
        finally:
            tlog.flush()
            outcome = flight.write_outputs()
    if outcome.status == "failed":
        raise MissionFailedError(outcome.phase, outcome.reason)
    if outcome.status == "aborted":
        raise AbortedError(outcome.reason)
    return outcome


def _leaf(group: BaseExceptionGroup[BaseException]) -> BaseException:
    """The exception that ended the flight, out of the task groups' wrapping."""
    leaves: list[BaseException] = []

    def walk(exc: BaseException) -> None:
        if isinstance(exc, BaseExceptionGroup):
            for inner in exc.exceptions:
                walk(inner)
        else:
            leaves.append(exc)

    walk(group)
    for wanted in (AbortedError, MissionFailedError):
        for exc in leaves:
            if isinstance(exc, wanted):
                return exc
    return leaves[0] if leaves else group


def _signing_key(mission: Mission) -> bytes | None:
    """The 32-byte key from the environment variable the mission names (MAVProxy: sha256 of it)."""
    name = mission.link.signing_key_env
    if name is None:
        return None
    value = os.environ.get(name)
    if not value:
        raise InputError(f"link.signing_key_env: environment variable {name} is not set")
    try:
        key = bytes.fromhex(value)
    except ValueError:
        key = b""
    return key if len(key) == 32 else hashlib.sha256(value.encode()).digest()


class _Flight:
    def __init__(
        self,
        mission: Mission,
        options: FlyOptions,
        *,
        planner: Planner,
        signing_key: bytes | None,
        bridge: MqttBridge | None = None,
    ) -> None:
        self.mission = mission
        self._planner = planner
        self._bridge = bridge
        self._paused = False
        self._survey_start_s: float | None = None
        self._first_survey_sample_s: float | None = None
        self.options = options
        self.clock = MissionClock(speedup=options.speedup)
        self._signing_key = signing_key
        self.router: Router
        self.phase = "connect"
        self.members: list[_Member] = []
        n = mission.vehicles.count
        self.coverage = cov.for_mission(mission, n_vehicles=n)
        self.tracks = metrics.initial_tracks(n)
        self.step = 0
        self.status = "completed"
        self.reason = ""
        self.end_phase = ""
        self.hard_abort = False
        self.airborne_t_s: float | None = None
        self._survey_span_s: tuple[float, float] | None = None
        self._setpoints_at_start: dict[int, int] = {}
        self._telemetry_age_s: deque[float] = deque(maxlen=_AGES_KEPT)
        self._abort = asyncio.Event()
        # Set when the operator sends every vehicle home over MQTT: (mode, what they said).
        self._operator_stop: tuple[str, str] | None = None
        self._signals = 0
        self._command = CommandParams(
            timeout_s=mission.timeouts.command_s, retries=mission.timeouts.command_retries
        )
        self._display = Display(quiet=options.quiet, interactive=sys.stderr.isatty())

    def router_params(self) -> RouterParams:
        m = self.mission
        return RouterParams(
            gcs_sysid=m.link.gcs_sysid,
            sysids=m.vehicles.sysids,
            max_vehicles=m.vehicles.count,
            heartbeat_hz=m.rates.heartbeat_hz,
            setpoint_hz=m.rates.setpoint_hz,
            signing_key=self._signing_key,
            command=self._command,
        )

    # -- the whole flight --------------------------------------------------------------------

    async def run(self, tlog: TlogWriter) -> None:
        urls = self._urls()
        async with self.router.open(urls), contextlib.AsyncExitStack() as stack:
            if self.options.sitl:
                await stack.enter_async_context(self._stub())
            with self._signal_handlers():
                try:
                    async with asyncio.TaskGroup() as tg:
                        background = [
                            tg.create_task(self.router.run(), name="link.router"),
                            tg.create_task(_flush_every(tlog, _TLOG_FLUSH_S), name="tlog.flush"),
                            tg.create_task(self._display.run(self._rows), name="display"),
                            tg.create_task(self._time_flights(), name="flight.times"),
                        ]
                        if self._bridge is not None:
                            background += [
                                tg.create_task(self._bridge.run(), name="mqtt"),
                                tg.create_task(self._mqtt_state(self._bridge), name="mqtt.state"),
                                tg.create_task(
                                    self._mqtt_commands(self._bridge), name="mqtt.commands"
                                ),
                            ]
                        try:
                            await self._supervise()
                        finally:
                            for task in background:
                                task.cancel()
                finally:
                    self._last_resort()

    def _urls(self) -> tuple[str, ...]:
        if self.options.sitl:
            # Our own ephemeral port first; the stub is told to send there.
            return ("udpin:127.0.0.1:0",)
        return self.options.connect or self.mission.vehicles.connect

    async def _supervise(self) -> None:
        """Run the phases; on the operator's abort, stop them and bring everyone down."""
        async with asyncio.TaskGroup() as tg:
            phases = tg.create_task(self._phases(), name="flight.phases")
            aborted = tg.create_task(self._abort.wait(), name="flight.abort")
            await asyncio.wait({phases, aborted}, return_when=asyncio.FIRST_COMPLETED)
            if phases.done():
                aborted.cancel()
                return
            phases.cancel()
        # The phases task is cancelled (its own errors are dropped: the operator decided).
        self.phase = "abort"
        mode = "land" if self.mission.safety.on_abort == "land" else "rtl"
        how = ""
        if self._operator_stop is not None:  # over MQTT: in the mode the operator asked for
            mode, said = self._operator_stop
            how = f" over MQTT ({said})"
        log.warning("abort%s: every vehicle in the air goes home (%s)", how, mode)
        await self._come_home(mode=mode)
        await self._wait_down(timeout_s=self.mission.timeouts.return_s, phase="abort")
        raise AbortedError(f"aborted by the operator{how}; every vehicle is down")

    async def _phases(self) -> None:
        t, limits = self.mission.timeouts, self.mission.limits
        await self._timed("connect", t.connect_s, self._connect)
        await self._timed("preflight", t.preflight_s, self._preflight)
        try:
            await self._timed("takeoff", t.takeoff_s, self._takeoff)
            self.airborne_t_s = self.clock.now_s()
            self.phase = "survey"
            log.info(
                "phase survey (until covered, %g s or %d steps)",
                limits.max_flight_time_s,
                limits.max_steps,
            )
            self.reason = await self._survey(self._planner)
            log.info("survey over: %s", self.reason)
        finally:
            # Whatever ended the survey (or the take-off), the vehicles come home; on the
            # operator's abort the supervisor does that, in the mode the mission asks for.
            if not self._abort.is_set():
                self.phase = "return"
                await self._come_home(mode="rtl")
        await self._wait_down(timeout_s=t.return_s, phase="return")
        self.phase = "done"

    async def _timed(
        self, phase: str, timeout_s: float, body: Callable[[], Awaitable[str]]
    ) -> None:
        self.phase = phase
        log.info("phase %s (timeout %g s)", phase, timeout_s)
        try:
            try:
                async with asyncio.timeout(self.clock.wall_s(timeout_s)):
                    await body()
            except* CommandError as group:
                reasons = "; ".join(str(e) for e in group.exceptions)
                raise MissionFailedError(phase, reasons) from None
        except TimeoutError:
            waiting = self._waiting_for(phase)
            raise MissionFailedError(phase, f"timed out after {timeout_s:g} s: {waiting}") from None

    # -- phases --------------------------------------------------------------------------------

    async def _connect(self) -> str:
        count = self.mission.vehicles.count
        while len(self._known()) < count:
            self.router.new_vehicle.clear()
            await self.router.new_vehicle.wait()
        links = sorted(self._known(), key=lambda link: link.sysid)[:count]
        self.members = [_Member(i, link, bridge=self._bridge) for i, link in enumerate(links)]
        for m in self.members:
            log.info("vehicle %d: %s", m.sysid, m.link.state.autopilot.value)
        return "connected"

    def _known(self) -> list[VehicleLink]:
        return [v for v in self.router.vehicles.values() if v.autopilot is not Autopilot.UNKNOWN]

    async def _preflight(self) -> str:
        async with asyncio.TaskGroup() as tg:
            for m in self.members:
                tg.create_task(self._prepare(m), name=f"vehicle[{m.sysid}].preflight")
        return "ready"

    async def _prepare(self, m: _Member) -> None:
        link, rates = m.link, self.mission.rates
        wanted = [(name, hz or rates.telemetry_hz) for name, hz in TELEMETRY_MESSAGES.items()]
        if link.autopilot in ESTIMATOR_MESSAGE:
            wanted.append((ESTIMATOR_MESSAGE[link.autopilot], 1.0))
        requests = [link.request_interval(name, hz) for name, hz in wanted]
        requests += [link.stop_stream(name) for name in UNUSED_MESSAGES.get(link.autopilot, ())]
        for request in requests:
            try:
                await request
            except CommandError as exc:
                # PX4 streams most of these anyway; a refusal is not fatal, silence below is.
                log.info("%s", exc)
        await link.wait_for(lambda s: not self._not_ready(s), timeout_s=None)

    def _not_ready(self, s: VehicleState) -> list[str]:
        """Why a vehicle may not take off yet (empty: ready)."""
        why = []
        if s.gps_fix < 3:
            why.append(f"no 3D fix (fix type {s.gps_fix})")
        if not s.estimator_ready:
            why.append("estimator has no absolute position")
        if s.lat_deg is None:
            why.append("no GLOBAL_POSITION_INT")
        if s.battery_pct is None:
            why.append("no battery level")
        elif s.battery_pct < self.mission.safety.min_battery_pct:
            why.append(f"battery {s.battery_pct:.0f}% < {self.mission.safety.min_battery_pct:g}%")
        if s.armed:
            why.append("already armed")
        return why

    async def _takeoff(self) -> str:
        self._check_launch_spacing()
        async with asyncio.TaskGroup() as tg:
            for m in self.members:
                tg.create_task(self._launch(m), name=f"vehicle[{m.sysid}].takeoff")
        return "airborne"

    def _check_launch_spacing(self) -> None:
        xy = self._positions()
        d_m = np.linalg.norm(xy[:, None, :] - xy[None, :, :], axis=2) * self.mission.grid.cell_m
        np.fill_diagonal(d_m, np.inf)
        if d_m.size and d_m.min() < self.mission.safety.min_separation_m:
            i, j = np.unravel_index(int(np.argmin(d_m)), d_m.shape)
            log.warning(
                "vehicles %d and %d stand %.1f m apart (< %g m): they climb straight up",
                self.members[i].sysid,
                self.members[j].sysid,
                d_m[i, j],
                self.mission.safety.min_separation_m,
            )

    async def _launch(self, m: _Member) -> None:
        """Climb straight up from where the vehicle stands, in the plan's mode."""
        link, alt_m = m.link, self.mission.survey_altitude_m
        s = link.state
        assert s.lat_deg is not None and s.lon_deg is not None
        here = GlobalSetpoint(s.lat_deg, s.lon_deg, alt_m)
        m.role = "takeoff"
        if link.autopilot is Autopilot.PX4:
            link.setpoint = here  # streamed by the router before and after OFFBOARD
            await asyncio.sleep(self.clock.wall_s(_PX4_PRESTREAM_S))
            await link.set_mode(PLAN_MODE[Autopilot.PX4])
            await self._arm(m)
        else:
            await link.set_mode(PLAN_MODE[Autopilot.ARDUPILOT])
            await self._arm(m)
            # ArduCopter disarms on the ground after a few seconds: take off at once.
            await link.takeoff(alt_m)
        await link.wait_for(
            lambda st: (st.rel_alt_m or 0.0) >= _AT_ALTITUDE * alt_m, timeout_s=None
        )
        link.setpoint = here
        m.role = "plan"
        log.info("vehicle %d at %.0f m", m.sysid, link.state.rel_alt_m or 0.0)

    async def _arm(self, m: _Member) -> None:
        """Arm, retrying while the autopilot refuses for now (pre-arm checks still settling)."""
        while True:
            try:
                await m.link.arm()
                return
            except CommandRejectedError as exc:
                reasons = [t for t in m.link.statustexts if "arm" in t.lower()]
                log.warning("%s%s", exc, f" ({reasons[-1]})" if reasons else "")
                if exc.result not in ("TEMPORARILY_REJECTED", "FAILED"):
                    raise
            except CommandTimeoutError as exc:
                # No ACK or no armed HEARTBEAT yet (a busy link): arming again is harmless.
                log.warning("%s; again", exc)
            await asyncio.sleep(self.clock.wall_s(_ARM_RETRY_S))

    async def _survey(self, planner: Planner) -> str:
        """Plan from measured positions until the hotspots are covered or a limit is reached."""
        async with asyncio.TaskGroup() as actions:
            try:
                return await self._survey_loop(planner, actions)
            finally:
                for m in self.members:  # the return phase takes over from here
                    if m.action is not None:
                        m.action.cancel()

    async def _survey_loop(self, planner: Planner, actions: asyncio.TaskGroup) -> str:
        mission, limits = self.mission, self.mission.limits
        tick_s = 1.0 / mission.rates.telemetry_hz
        start_s = self.clock.now_s()
        next_plan_s = start_s
        setpoints = self._positions()
        for m in self.members:
            m.covered_xy = setpoints[m.index].copy()
        self._setpoints_at_start = {m.sysid: m.link.setpoints_sent for m in self.members}
        self._survey_start_s = start_s
        while True:
            # Sleep first: take in what arrived while we computed before judging ages.
            await asyncio.sleep(self.clock.wall_s(tick_s))
            now_s = self.clock.now_s()
            self._survey_span_s = (start_s, now_s)
            positions = self._positions()
            self._account(positions, now_s)
            self._telemetry_age_s.extend(
                now_s - m.link.state.position_t_s
                for m in self.members
                if m.role == "plan" and m.link.state.position_t_s is not None
            )
            self._failsafes(now_s, actions)
            active = np.array([m.role == "plan" for m in self.members])
            if self.coverage.all_covered:
                return "all hotspots covered"
            if now_s - start_s >= limits.max_flight_time_s:
                return f"flight time limit ({limits.max_flight_time_s:g} s) reached"
            if self.step >= limits.max_steps:
                return f"step limit ({limits.max_steps}) reached"
            if not active.any() and not any(m.role == "lost" for m in self.members):
                return "no vehicle left in the plan"
            reached = np.linalg.norm(positions - setpoints, axis=1) <= _REACHED_CELLS
            if self._paused:
                continue  # holding where the pause found them
            if active.any() and (now_s >= next_plan_s or bool(reached[active].all())):
                setpoints = await self._plan(planner, positions, active)
                next_plan_s = now_s + mission.step_period_s

    async def _plan(
        self, planner: Planner, positions: np.ndarray, active: np.ndarray
    ) -> np.ndarray:
        rows = np.where(np.isfinite(positions), positions, np.asarray(self.mission.start))
        # A step of a large swarm takes tens of ms: in a worker thread, so the setpoint
        # stream and the telemetry keep their pace meanwhile. Nothing else plans or
        # touches the coverage while we wait.
        step = await asyncio.to_thread(planner.step, rows, self.coverage, active)
        planned = np.asarray(step, dtype=np.float64)
        margin = self.mission.safety.geofence_margin_cells
        planned[:, 0] = np.clip(planned[:, 0], margin, self.mission.grid.size_x - 1 - margin)
        planned[:, 1] = np.clip(planned[:, 1], margin, self.mission.grid.size_y - 1 - margin)
        lat, lon = cell_to_wgs84(self.mission, planned)
        for m in self.members:
            # Not sent home, and no pause, while we planned: a pause's hold point stands.
            if active[m.index] and m.role == "plan" and not self._paused:
                m.link.setpoint = GlobalSetpoint(
                    float(lat[m.index]), float(lon[m.index]), self.mission.survey_altitude_m
                )
        self.step += 1
        return planned

    def _positions(self) -> np.ndarray:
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

    def _account(self, positions: np.ndarray, now_s: float) -> None:
        """Coverage and tracks from the measured segments since the last tick."""
        alt_min = _AT_ALTITUDE * self.mission.survey_altitude_m
        starts = np.array([m.covered_xy for m in self.members]).reshape(-1, 2)
        surveying = np.array(
            [
                m.role == "plan"
                and (m.link.state.rel_alt_m or 0.0) >= alt_min
                and np.all(np.isfinite(positions[m.index]))
                and np.all(np.isfinite(starts[m.index]))
                for m in self.members
            ]
        )
        if surveying.any():
            if self._first_survey_sample_s is None:
                self._first_survey_sample_s = now_s
            # Steps in the metrics are nominal step periods since the first survey sample,
            # as in replay (and as the unit of time in simulate); re-plans are `planning_steps`.
            step = 1 + int((now_s - self._first_survey_sample_s) // self.mission.step_period_s)
            before = self.coverage.covered
            self.coverage = cov.advance(
                self.coverage, starts, positions, t_s=now_s, step=step, active=surveying
            )
            if self._bridge is not None:
                for k in np.flatnonzero(self.coverage.covered & ~before):
                    x, y = (float(v) for v in self.coverage.hotspots_xy[k])
                    by = self.members[int(self.coverage.covered_by[k])].sysid
                    self._bridge.event(
                        "hotspot_covered",
                        t_s=now_s,
                        sysid=by,
                        message=f"hotspot {k} covered",
                        data={"index": int(k), "x": x, "y": y},
                    )
        airborne = np.array([not m.link.state.on_ground for m in self.members])
        finite = np.all(np.isfinite(positions), axis=1)
        self.tracks = metrics.advance_tracks(self.tracks, positions, active=airborne & finite)
        for m in self.members:
            if finite[m.index]:
                m.covered_xy = positions[m.index].copy()

    # -- failsafes -----------------------------------------------------------------------------

    def _failsafes(self, now_s: float, actions: asyncio.TaskGroup) -> None:
        safety = self.mission.safety
        for m in self.members:
            s = m.link.state
            busy = m.action is not None and not m.action.done()
            silent = s.age_s(now_s) > safety.link_lost_s
            if m.role == "plan" and silent:
                m.role = "lost"
                m.note(
                    now_s,
                    f"link lost (silent {s.age_s(now_s):.1f} s): out of the plan",
                    kind="vehicle_lost",
                )
            elif m.role == "lost" and not silent:
                if s.on_ground:
                    m.role = "down"
                    m.note(now_s, "link back, on the ground")
                elif not busy:
                    m.note(now_s, "link back: rejoining the plan", kind="vehicle_rejoined")
                    m.action = actions.create_task(
                        self._rejoin(m, now_s), name=f"vehicle[{m.sysid}].rejoin"
                    )
            elif (
                m.role == "plan"
                and s.battery_pct is not None
                and (s.battery_pct < safety.reserve_battery_pct)
            ):
                m.role = "home"
                m.note(now_s, f"battery {s.battery_pct:.0f}% < reserve: going home")
                m.action = actions.create_task(self._send_home(m), name=f"vehicle[{m.sysid}].home")
            elif m.role == "plan" and s.on_ground:
                m.role = "down"
                m.note(now_s, f"on the ground during the survey ({s.mode})")
            elif m.role == "plan" and s.mode != PLAN_MODE[s.autopilot] and not busy:
                # PX4 drops out of OFFBOARD when its stream stalls; a pilot may switch modes.
                if s.mode in (RTL_MODE[s.autopilot], LAND_MODE[s.autopilot]):
                    m.role = "home"
                    m.home_commanded = True
                    m.note(now_s, f"left the plan on its own ({s.mode}): going home")
                else:
                    m.note(now_s, f"left the plan ({s.mode}): bringing it back")
                    m.role = "lost"
                    m.action = actions.create_task(
                        self._rejoin(m, now_s), name=f"vehicle[{m.sysid}].rejoin"
                    )

    async def _rejoin(self, m: _Member, now_s: float) -> None:
        """Back into the plan's mode; home if the vehicle will not go."""
        plan_mode = PLAN_MODE[m.link.autopilot]
        for attempt in range(_REJOIN_TRIES):
            if m.link.state.mode == plan_mode:
                m.role = "plan"
                return
            try:
                await m.link.set_mode(plan_mode)
            except CommandRejectedError as exc:
                # PX4 refuses OFFBOARD until it has seen setpoints again: they are streaming.
                if exc.result != "TEMPORARILY_REJECTED" or attempt == _REJOIN_TRIES - 1:
                    m.note(now_s, f"cannot rejoin ({exc}): going home")
                    break
                await asyncio.sleep(self.clock.wall_s(_REJOIN_PAUSE_S))
            except CommandError as exc:
                m.note(now_s, f"cannot rejoin ({exc}): going home")
                break
        else:
            m.role = "plan"
            return
        m.role = "home"
        await self._send_home(m)

    async def _send_home(self, m: _Member, *, mode: str = "rtl") -> None:
        """RTL (or LAND), confirmed; if refused, the other one; never raises."""
        link = m.link
        m.home_commanded = True
        link.setpoint = None
        first, second = (RTL_MODE, LAND_MODE) if mode == "rtl" else (LAND_MODE, RTL_MODE)
        for table in (first, second):
            name = table[link.autopilot]
            try:
                await link.set_mode(name)
                log.info("vehicle %d: %s", m.sysid, name)
                return
            except CommandError as exc:
                log.warning("%s", exc)
        link.send_mode_unconfirmed(first[link.autopilot])

    async def _disarm(self, m: _Member) -> None:
        """Disarm on the ground; if refused (it is flying after all), land it."""
        m.home_commanded = True
        try:
            await m.link.disarm()
        except CommandError as exc:
            log.warning("%s: landing instead", exc)
            await self._send_home(m, mode="land")

    async def _come_home(self, *, mode: str) -> None:
        """Every vehicle not on the ground (or not known to be) goes home, all at once."""
        async with asyncio.TaskGroup() as tg:
            for m in self.members:
                if m.role == "home" and m.home_commanded:
                    continue  # already on its way (battery, the operator, its own failsafe)
                if m.action is not None and not m.action.done():
                    m.action.cancel()
                s = m.link.state
                silent = s.age_s(self.clock.now_s()) > self.mission.safety.link_lost_s
                if s.on_ground and not silent:
                    m.link.setpoint = None
                    if s.armed:  # armed but never left the ground (a failed take-off)
                        tg.create_task(self._disarm(m), name=f"vehicle[{m.sysid}].disarm")
                    continue
                if silent:
                    # Nobody would confirm: say it a few times and let its own failsafe do the rest.
                    table = LAND_MODE if mode == "land" else RTL_MODE
                    m.link.setpoint = None
                    for _ in range(3):
                        m.link.send_mode_unconfirmed(table[m.link.autopilot])
                    m.home_commanded = True
                    continue
                m.role = "home"
                tg.create_task(self._send_home(m, mode=mode), name=f"vehicle[{m.sysid}].home")

    async def _wait_down(self, *, timeout_s: float, phase: str) -> None:
        """Until every vehicle we can hear is landed and disarmed."""
        self.phase = phase
        try:
            async with asyncio.timeout(self.clock.wall_s(timeout_s)):
                for m in self.members:
                    await m.link.wait_for(
                        lambda s: (
                            not s.armed
                            or s.age_s(self.clock.now_s()) > self.mission.safety.link_lost_s
                        ),
                        timeout_s=None,
                    )
                    if not m.link.state.armed:
                        m.role = "down"
        except TimeoutError:
            up = [m.sysid for m in self.members if m.link.state.armed]
            raise MissionFailedError(
                phase, f"vehicles {up} still armed after {timeout_s:g} s"
            ) from None
        lost = [m.sysid for m in self.members if m.link.state.armed]
        if lost:
            log.warning("vehicles %s silent; last seen armed (RTL was sent)", lost)

    def _waiting_for(self, phase: str) -> str:
        """Who a timed-out phase was waiting for, and why."""
        if phase == "connect":
            heard = sorted(v.sysid for v in self._known())
            want = self.mission.vehicles.sysids
            missing = (
                f"missing sysids {sorted(set(want) - set(heard))}"
                if want
                else f"heard {len(heard)} of {self.mission.vehicles.count} vehicles"
            )
            return f"{missing} (heard {heard})"
        parts = []
        for m in self.members:
            s = m.link.state
            if phase == "preflight" and (why := self._not_ready(s)):
                parts.append(f"vehicle {m.sysid}: {', '.join(why)}")
            elif phase == "takeoff" and m.role != "plan":
                parts.append(
                    f"vehicle {m.sysid}: {s.mode}, {'armed' if s.armed else 'disarmed'}, "
                    f"{s.rel_alt_m or 0.0:.1f} m"
                )
        return "; ".join(parts) or "no progress"

    def _last_resort(self) -> None:
        """Whatever went wrong: nobody stays in the air without a command to come home."""
        for m in self.members:
            s = m.link.state
            if s.armed and not m.home_commanded:
                log.error("vehicle %d still armed at exit: sending RTL", m.sysid)
                for _ in range(3):
                    m.link.send_mode_unconfirmed(RTL_MODE[m.link.autopilot])
                m.home_commanded = True

    # -- signals -------------------------------------------------------------------------------

    @contextlib.contextmanager
    def _signal_handlers(self) -> Any:
        loop = asyncio.get_running_loop()
        main = asyncio.current_task()
        installed = []

        def on_signal(signum: int) -> None:
            self._signals += 1
            if self._signals == 1:
                log.warning(
                    "%s: every vehicle comes home; again to exit at once",
                    signal.Signals(signum).name,
                )
                self._abort.set()
                return
            log.error("second signal: RTL again and exit now")
            for m in self.members:
                m.link.send_mode_unconfirmed(RTL_MODE[m.link.autopilot])
                m.home_commanded = True
            self.hard_abort = True
            if main is not None:
                main.cancel()

        for sig in (signal.SIGINT, signal.SIGTERM):
            try:
                loop.add_signal_handler(sig, on_signal, sig)
                installed.append(sig)
            except (NotImplementedError, RuntimeError):  # not the main thread / not Unix
                log.debug("cannot handle %s here", sig)
        try:
            yield
        finally:
            for sig in installed:
                loop.remove_signal_handler(sig)

    # -- the stub ------------------------------------------------------------------------------

    @contextlib.asynccontextmanager
    async def _stub(self) -> AsyncIterator[None]:
        """`python -m sitl_stub` at the mission's start, sending to our own UDP port."""
        local = self.router.ports[0].local_address
        assert local is not None
        mission = self.mission
        lat, lon = cell_to_wgs84(mission, np.asarray(mission.start, dtype=np.float64))
        args = [
            sys.executable,
            "-m",
            "sitl_stub",
            "--vehicles",
            str(mission.vehicles.count),
            "--autopilot",
            self.options.sitl_autopilot,
            "--gcs",
            f"udpout:127.0.0.1:{local[1]}",
            "--speedup",
            f"{self.options.speedup:g}",
            f"--home={float(lat):.8f},{float(lon):.8f},{mission.origin.alt_m:g}",
            # Side by side with room to spare: they must never come closer than the safe distance.
            "--spacing",
            f"{max(_SITL_SPACING_M, 1.5 * mission.safety.min_separation_m):g}",
            *self.options.sitl_args,
        ]
        log_path = self.options.out_dir / "sitl.log"
        with log_path.open("wb") as errors:
            proc = await asyncio.create_subprocess_exec(
                *args,
                "--exit-on-stdin-eof",  # if the GCS dies, so does the stub
                stdin=asyncio.subprocess.PIPE,
                stdout=asyncio.subprocess.PIPE,
                stderr=errors,
                start_new_session=True,  # the operator's Ctrl-C is for the GCS only
            )
            log.info("SITL stub started (pid %d, log %s)", proc.pid, log_path)
            try:
                await self._stub_ready(proc)
                yield
            finally:
                if proc.returncode is None:
                    proc.terminate()
                    try:
                        async with asyncio.timeout(_STUB_STOP_S):
                            await proc.wait()
                    except TimeoutError:
                        proc.kill()
                        await proc.wait()

    async def _stub_ready(self, proc: asyncio.subprocess.Process) -> None:
        """Until the stub prints READY (wall time: its start-up is not mission time)."""
        assert proc.stdout is not None
        try:
            async with asyncio.timeout(_STUB_READY_S):
                while line := await proc.stdout.readline():
                    if line.startswith(b"READY"):
                        return
        except TimeoutError:
            pass
        raise MissionFailedError(
            "connect", f"the SITL stub did not start (see {self.options.out_dir / 'sitl.log'})"
        )

    # -- outputs -------------------------------------------------------------------------------

    def finish(self, status: str, reason: str, *, phase: str | None = None) -> None:
        self.status = status
        self.reason = reason
        self.end_phase = phase or self.phase

    def outcome(self) -> FlightOutcome:
        vehicles = []
        for m in self.members:
            s = m.link.state
            landed = s.landed
            if not s.armed and s.last_heard_s is not None:
                # A disarmed multirotor is on the ground, whatever the last (1 Hz)
                # EXTENDED_SYS_STATE still said.
                landed = LandedState.ON_GROUND
            if s.age_s(self.clock.now_s()) > self.mission.safety.link_lost_s:
                landed = LandedState.UNKNOWN
            vehicles.append(
                VehicleOutcome(
                    sysid=m.sysid,
                    autopilot=s.autopilot.value,
                    flight_time_s=m.flight_time_s,
                    landed=landed.name.lower(),
                    armed=s.armed,
                    failsafes=tuple(m.failsafes),
                    link_quality_pct=s.link.quality_pct,
                    battery_pct=s.battery_pct,
                )
            )
        return FlightOutcome(
            mission=self.mission.name,
            status=self.status,
            phase=self.end_phase or self.phase,
            reason=self.reason or self.status,
            covered=self.coverage.n_covered,
            n_hotspots=self.coverage.n_hotspots,
            duration_s=self.clock.now_s(),
            vehicles=tuple(vehicles),
            out_dir=self.options.out_dir,
        )

    def write_outputs(self) -> FlightOutcome:
        """metrics.json first (it must exist whatever happens), then the pictures."""
        outcome = self.outcome()
        out = self.options.out_dir
        extra = {
            "status": outcome.status,
            "phase": outcome.phase,
            "reason": outcome.reason,
            "duration_s": round(outcome.duration_s, 3),
            "planning_steps": self.step,
            "vehicles": [v.to_json() for v in outcome.vehicles],
            "ignored_sysids": {str(k): v for k, v in self.router.ignored_sysids.items()},
            "gcs": self._gcs_stats(),
        }
        if self._bridge is not None:
            extra["mqtt"] = dataclasses.asdict(self._bridge.stats)
        run = metrics.run_metrics(
            self.coverage,
            self.tracks,
            seed=self.mission.seed,
            cell_m=self.mission.grid.cell_m,
            extra=extra,
        )
        doc = metrics.document(self.mission.name, self.mission.algorithm.name, [run])
        (out / "metrics.json").write_text(metrics.dumps(doc), encoding="utf-8")
        sysids = [m.sysid for m in self.members] or None
        try:
            report.write_heatmap(out / "heatmap.png", self.coverage, title=self.mission.name)
            report.write_placements(
                out / "placements.geojson", self.coverage, self.mission, vehicle_ids=sysids
            )
        except (OSError, ValueError) as exc:
            log.error("could not write the reports: %s", exc)
        log.info("outputs in %s", out)
        return outcome

    def _gcs_stats(self) -> dict[str, float | None]:
        """How well the GCS kept up: setpoint rate, control-tick lateness, telemetry age."""

        def pct(values: Any, q: float, scale: float = 1.0) -> float | None:
            return round(float(np.percentile(list(values), q)) * scale, 3) if values else None

        rate = None
        if self._survey_span_s is not None and self.members:
            span_s = self._survey_span_s[1] - self._survey_span_s[0]
            sent = [
                m.link.setpoints_sent - self._setpoints_at_start.get(m.sysid, 0)
                for m in self.members
            ]
            rate = round(float(np.mean(sent)) / span_s, 3) if span_s > 0 else None
        lateness = self.router.tick_lateness_s
        return {
            "time_to_airborne_s": None
            if self.airborne_t_s is None
            else round(self.airborne_t_s, 3),
            "setpoint_rate_hz": rate,  # per vehicle, mission time, during the survey
            "tick_lateness_ms_p50": pct(lateness, 50, 1000.0),  # wall time
            "tick_lateness_ms_p99": pct(lateness, 99, 1000.0),
            "telemetry_age_s_p99": pct(self._telemetry_age_s, 99),  # mission time
        }

    # -- MQTT (observability plus operator commands; the bridge never raises) ----------------

    async def _mqtt_state(self, bridge: MqttBridge) -> None:
        period_s = 1.0 / self.mission.mqtt.state_rate_hz
        while True:
            now_s = self.clock.now_s()
            positions = self._positions()
            since = now_s if self._survey_start_s is None else self._survey_start_s
            bridge.update(
                SwarmSnapshot(
                    t_s=now_s,
                    phase=self.phase,
                    vehicles=tuple(
                        VehicleSnapshot.of(m.link.state, xy=positions[m.index], role=m.role)
                        for m in self.members
                    ),
                    coverage=CoverageSnapshot.of(self.coverage, elapsed_s=now_s - since),
                )
            )
            await asyncio.sleep(self.clock.wall_s(period_s))

    async def _mqtt_commands(self, bridge: MqttBridge) -> None:
        async with asyncio.TaskGroup() as tg:
            async for command in bridge.commands():
                reason = self._obey(command, tg)
                bridge.ack(command, accepted=not reason, reason=reason)

    def _obey(self, command: Command, tg: asyncio.TaskGroup) -> str:
        """Carry out an operator's command; the reason it is refused, or ''."""
        now_s = self.clock.now_s()
        if isinstance(command, PauseCommand | ResumeCommand):
            if self.phase != "survey":
                return f"only during the survey (phase {self.phase})"
            if isinstance(command, ResumeCommand):
                if not self._paused:
                    return "not paused"
                self._paused = False
                return ""
            self._paused = True
            for m in self.members:  # hold where they are
                s = m.link.state
                if m.role == "plan" and s.lat_deg is not None and s.lon_deg is not None:
                    m.link.setpoint = GlobalSetpoint(
                        s.lat_deg, s.lon_deg, self.mission.survey_altitude_m
                    )
            return ""
        if isinstance(command, RtlCommand | LandCommand):
            mode = "rtl" if isinstance(command, RtlCommand) else "land"
            if command.sysid is None and self.phase in _BEFORE_RETURN:
                # Everyone home is the operator ending the flight, as Ctrl-C does: the
                # phases stop (a take-off too) and the flight ends "aborted".
                if not self._abort.is_set():
                    self._operator_stop = (mode, f"{mode}, command {command.id!r}")
                    self._abort.set()
                return ""
            targets = [m for m in self.members if command.sysid in (None, m.sysid)]
            if not targets:
                return f"vehicle {command.sysid} is not in this flight"
            for m in targets:
                if m.link.state.on_ground:
                    continue
                if m.action is not None and not m.action.done():
                    m.action.cancel()
                m.role = "home"
                m.note(now_s, f"operator: {mode}")
                m.action = tg.create_task(
                    self._send_home(m, mode=mode), name=f"vehicle[{m.sysid}].{mode}"
                )
            return ""
        hotspots = isinstance(command, AddHotspotCommand | RemoveHotspotCommand)
        if hotspots and self.phase not in _BEFORE_RETURN:
            return f"the survey is over (phase {self.phase})"
        if isinstance(command, AddHotspotCommand):
            self.coverage = cov.with_hotspot(self.coverage, command.x, command.y, command.weight)
            log.info("hotspot added at (%g, %g), weight %g", command.x, command.y, command.weight)
            return ""
        if isinstance(command, RemoveHotspotCommand):
            n = self.coverage.n_hotspots
            if command.index is not None:
                index = command.index
            elif command.x is not None and command.y is not None and n:
                d = np.linalg.norm(self.coverage.hotspots_xy - [command.x, command.y], axis=1)
                index = int(np.argmin(d))
                if d[index] > self.mission.cover_radius:
                    return f"no hotspot within {self.mission.cover_radius:g} cells of that point"
            else:
                return "give index, or x and y"
            if not 0 <= index < n:
                return f"no hotspot {index} (there are {n})"
            self.coverage = cov.without_hotspot(self.coverage, index)
            log.info("hotspot %d removed", index)
            return ""
        return f"unknown command {command.name}"

    # -- display ---------------------------------------------------------------------------------

    def _rows(self) -> tuple[str, float, list[VehicleRow]]:
        """What the display shows: phase, coverage fraction, one row per vehicle."""
        rows = []
        now_s = self.clock.now_s()
        links = [m.link for m in self.members] or list(self.router.vehicles.values())
        roles = {m.sysid: m.role for m in self.members}
        for link in links:
            s = link.state
            sp = link.setpoint
            distance_m = None
            if sp is not None and s.lat_deg is not None and s.lon_deg is not None:
                here = wgs84_to_cell(self.mission, s.lat_deg, s.lon_deg)
                there = wgs84_to_cell(self.mission, sp.lat_deg, sp.lon_deg)
                distance_m = float(np.linalg.norm(here - there)) * self.mission.grid.cell_m
            rows.append(
                VehicleRow(
                    sysid=s.sysid,
                    role=roles.get(s.sysid, "-"),
                    mode=s.mode,
                    armed=s.armed,
                    rel_alt_m=s.rel_alt_m,
                    battery_pct=s.battery_pct,
                    link_pct=s.link.quality_pct,
                    age_s=s.age_s(now_s),
                    to_setpoint_m=distance_m,
                )
            )
        n = max(self.coverage.n_hotspots, 1)
        return self.phase, self.coverage.n_covered / n, rows

    async def _time_flights(self) -> None:
        """Mission seconds each vehicle spends armed."""
        period_s = 0.25
        last_s = self.clock.now_s()
        while True:
            await asyncio.sleep(self.clock.wall_s(period_s))
            now_s = self.clock.now_s()
            for m in self.members:
                if m.link.state.armed:
                    m.flight_time_s += now_s - last_s
            last_s = now_s


async def _flush_every(tlog: TlogWriter, period_s: float) -> None:
    while True:
        await asyncio.sleep(period_s)
        tlog.flush()
