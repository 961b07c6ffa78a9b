"""`bee-gcs replay`: a .tlog into the same coverage, metrics and reports as `fly`.

The log is streamed once (memory grows with the tracks kept, not with the file):
`link.tlog.TlogReader` checks every frame's CRC and skips what is not a frame;
this module decodes the few message types it needs, splits them by sysid
(autopilots only: not the GCS, not other components) and accounts coverage and
tracks exactly as `fly` does, through `coverage.advance` and
`metrics.advance_tracks`. docs/REPLAY.md states the definitions (mission time,
which samples count) and where they come from in `fly`.

With `--speed X` the log is re-streamed in X times real time while it is
accounted: raw frames to `--forward URL` (so MAVProxy or QGroundControl see live
vehicles) and the swarm state to `--mqtt URL` through the MQTT bridge.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import math
import time
from array import array
from collections import Counter
from collections.abc import AsyncIterator, Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from bee_gcs import coverage as cov
from bee_gcs import metrics, report
from bee_gcs.errors import InputError, LogError
from bee_gcs.geo import wgs84_to_cell
from bee_gcs.link import codec
from bee_gcs.link.tlog import TlogFrame, TlogReader, decoder, parse_clock_marker
from bee_gcs.link.transport import open_transport
from bee_gcs.link.vehicle import LAND_MODE, RTL_MODE, mode_name
from bee_gcs.mission import Mission
from bee_gcs.model import Autopilot, LandedState

if TYPE_CHECKING:
    from bee_gcs.mqtt import SwarmSnapshot

log = logging.getLogger(__name__)

# A sample counts for coverage and tracks at >= this fraction of survey_altitude_m: the
# threshold `fly` uses for "at survey altitude" (flight._AT_ALTITUDE).
AT_ALTITUDE = 0.9
# Modes in which a vehicle is going home, not surveying (fly stops accounting when it
# sends them home; a return flight over uncovered hotspots does not place sensors).
_RETURN_MODES = frozenset({*RTL_MODE.values(), *LAND_MODE.values(), "SMART_RTL", "AUTO.PRECLAND"})
# Failsafes named by the autopilots' STATUSTEXT; CRITICAL and worse count whatever they say.
_FAILSAFE_WORDS = ("failsafe", "fail-safe")
_SEVERITY_CRITICAL = 2
_EVENTS_KEPT = 200  # per vehicle and list: a log full of warnings stays bounded
_PACE_SLACK_S = 0.002  # do not sleep for less than this (wall seconds)
_SNAPSHOT_PERIOD_S = 0.05  # wall seconds between swarm snapshots handed to the MQTT bridge
_YIELD_EVERY = 256  # frames between yields to the event loop when re-streaming flat out

_ID = codec.message_id
_HEARTBEAT = _ID("HEARTBEAT")
_SYS_STATUS = _ID("SYS_STATUS")
_GLOBAL_POSITION_INT = _ID("GLOBAL_POSITION_INT")
_COMMAND_ACK = _ID("COMMAND_ACK")
_BATTERY_STATUS = _ID("BATTERY_STATUS")
_EXTENDED_SYS_STATE = _ID("EXTENDED_SYS_STATE")
_STATUSTEXT = _ID("STATUSTEXT")
_WANTED = (
    _HEARTBEAT,
    _SYS_STATUS,
    _GLOBAL_POSITION_INT,
    _COMMAND_ACK,
    _BATTERY_STATUS,
    _EXTENDED_SYS_STATE,
    _STATUSTEXT,
)
_BATTERY_REMAINING = 17  # index in BATTERY_STATUS: 3 scalars, voltages[10], then 4 more


@dataclass(frozen=True)
class ReplayOptions:
    """What `bee-gcs replay` writes and streams besides the summary."""

    json_path: Path | None = None
    report_dir: Path | None = None
    speed: float | None = None  # re-stream at this multiple of real time
    forward: str | None = None  # with speed: raw frames to this MAVLink URL
    mqtt: str | None = None  # with speed: swarm state through the MQTT bridge


@dataclass(frozen=True)
class ReplaySummary:
    """The short human summary `bee-gcs replay` prints."""

    tlog: Path
    vehicles: tuple[int, ...]
    records: int
    bad_records: int
    covered: int
    n_hotspots: int
    time_to_cover_all_s: float | None
    duration_s: float

    def __str__(self) -> str:
        ids = ", ".join(str(v) for v in self.vehicles) or "none"
        cover = (
            f"all in {self.time_to_cover_all_s:.1f} s"
            if self.time_to_cover_all_s is not None
            else "not all"
        )
        return (
            f"{self.tlog.name}: {self.records} records ({self.bad_records} bad, skipped), "
            f"{self.duration_s:.1f} s; vehicles {ids}; "
            f"covered {self.covered}/{self.n_hotspots} hotspots, {cover}"
        )


class _Vehicle:
    """Everything one sysid's telemetry has said so far (mutable, owned by the replay)."""

    def __init__(self, sysid: int, index: int, autopilot: Autopilot) -> None:
        self.sysid = sysid
        self.index = index
        self.autopilot = autopilot
        self.custom_mode = -1
        self.mode = "?"
        self.armed = False
        self.armed_since_s: float | None = None
        self.first_armed_s: float | None = None
        self.flight_time_s = 0.0
        self.landed = LandedState.UNKNOWN
        self.battery_pct: float | None = None
        self.lat_deg = math.nan
        self.lon_deg = math.nan
        self.rel_alt_m = math.nan
        self.fresh = False  # a position sample since the last tick
        self.mode_changes: list[tuple[float, str]] = []
        self.failsafes: list[str] = []
        self.rejected_commands: list[str] = []
        self.statustexts = 0
        # The track, one entry per GLOBAL_POSITION_INT: compact columns.
        self.t_s = array("d")
        self.lat = array("d")
        self.lon = array("d")
        self.alt = array("d")
        self.surveying_at = array("b")

    def surveying(self, alt_min_m: float) -> bool:
        return self.armed and self.rel_alt_m >= alt_min_m and self.mode not in _RETURN_MODES

    def note(self, events: list[Any], event: Any) -> None:
        if len(events) < _EVENTS_KEPT:
            events.append(event)


class _Replay:
    """The accounting, without I/O: frames in; coverage, tracks and per-vehicle facts out."""

    def __init__(self, mission: Mission, *, batch_ticks: int = 256) -> None:
        self.mission = mission
        # Ticks wait in `_pending` until this many, so that their positions are converted
        # to cells in one vectorised call (1 when streaming: positions are live).
        self._batch_ticks = batch_ticks
        self._pending: list[tuple[float, list[int], list[float], list[float], list[bool]]] = []
        self.gcs_sysid = mission.link.gcs_sysid
        self.alt_min_m = AT_ALTITUDE * mission.survey_altitude_m
        self.tick_s = 1.0 / mission.rates.telemetry_hz
        self.coverage = cov.for_mission(mission, n_vehicles=0)
        self.tracks = metrics.initial_tracks(0)
        self.vehicles: dict[int, _Vehicle] = {}
        self.order: list[_Vehicle] = []  # by index (order of appearance)
        self.positions = np.zeros((0, 2))  # (n, 2) cells at the last tick, nan before any
        self.t0_unix_s: float | None = None
        self.clock = "log start"
        self.speedup = 1.0
        self.t_s = 0.0
        self.next_tick_s = 0.0
        self.dirty = False
        self.survey_start_s: float | None = None
        self.ignored_sysids: Counter[int] = Counter()
        self.ignored_components = 0
        self.covered_events: list[tuple[float, int, int]] = []  # (t_s, hotspot, sysid)
        self._decode: dict[int, Callable[[bytes], tuple[Any, ...]]] = {
            _HEARTBEAT: decoder("HEARTBEAT"),
            _SYS_STATUS: decoder("SYS_STATUS"),
            _GLOBAL_POSITION_INT: decoder("GLOBAL_POSITION_INT"),
            _COMMAND_ACK: decoder("COMMAND_ACK"),
            _BATTERY_STATUS: decoder("BATTERY_STATUS"),
            _EXTENDED_SYS_STATE: decoder("EXTENDED_SYS_STATE"),
            _STATUSTEXT: decoder("STATUSTEXT"),
        }
        self._handlers: dict[int, Callable[[_Vehicle, tuple[Any, ...]], None]] = {
            _HEARTBEAT: self._on_heartbeat,
            _SYS_STATUS: self._on_sys_status,
            _GLOBAL_POSITION_INT: self._on_position,
            _COMMAND_ACK: self._on_command_ack,
            _BATTERY_STATUS: self._on_battery_status,
            _EXTENDED_SYS_STATE: self._on_extended_sys_state,
            _STATUSTEXT: self._on_statustext,
        }

    # -- frames in ------------------------------------------------------------------------------

    def feed(self, fr: TlogFrame) -> None:
        """Account one frame (any type; those replay does not read are ignored)."""
        handler = self._handlers.get(fr.msgid)
        if handler is None:
            return
        t0_unix_s = self.t0_unix_s if self.t0_unix_s is not None else self._start_clock(fr)
        t_s = (fr.t_unix_s - t0_unix_s) * self.speedup
        if t_s >= self.next_tick_s:
            if self.dirty:
                self._tick(self.next_tick_s)
            self.next_tick_s = (math.floor(t_s / self.tick_s) + 1) * self.tick_s
        self.t_s = t_s
        vehicle = self.vehicles.get(fr.sysid)
        if vehicle is None:
            vehicle = self._admit(fr)
            if vehicle is None:
                return
        if fr.compid != codec.MAV_COMP_ID_AUTOPILOT1:
            self.ignored_components += 1
            return
        handler(vehicle, self._decode[fr.msgid](fr.payload))

    def _start_clock(self, fr: TlogFrame) -> float:
        """Mission time 0: the GCS clock marker if the log starts with one, else the log start."""
        self.t0_unix_s = fr.t_unix_s
        if fr.msgid == _STATUSTEXT and fr.sysid == self.gcs_sysid:
            text = _text(self._decode[_STATUSTEXT](fr.payload)[1])
            speedup = parse_clock_marker(text)
            if speedup is not None:
                self.clock = "bee-gcs mission clock"
                self.speedup = speedup
        return fr.t_unix_s

    def _admit(self, fr: TlogFrame) -> _Vehicle | None:
        """A new vehicle on an autopilot's HEARTBEAT; other unknown sysids are ignored."""
        if fr.msgid == _HEARTBEAT and fr.sysid != self.gcs_sysid:
            hb = self._decode[_HEARTBEAT](fr.payload)
            _, mav_type, autopilot, *_ = hb
            if (
                fr.compid == codec.MAV_COMP_ID_AUTOPILOT1
                and mav_type != codec.MAV_TYPE_GCS
                and autopilot != codec.MAV_AUTOPILOT_INVALID
            ):
                dialect = {
                    codec.MAV_AUTOPILOT_ARDUPILOTMEGA: Autopilot.ARDUPILOT,
                    codec.MAV_AUTOPILOT_PX4: Autopilot.PX4,
                }.get(autopilot, Autopilot.UNKNOWN)
                vehicle = _Vehicle(fr.sysid, len(self.order), dialect)
                self.vehicles[fr.sysid] = vehicle
                self.order.append(vehicle)
                self.positions = np.vstack([self.positions, [[np.nan, np.nan]]])
                t = self.tracks
                self.tracks = metrics.TrackStats(
                    last_xy=np.vstack([t.last_xy, [[np.nan, np.nan]]]),
                    path_length_cells=np.append(t.path_length_cells, 0.0),
                    min_separation_cells=t.min_separation_cells,
                )
                return vehicle
        if fr.sysid != self.gcs_sysid:
            self.ignored_sysids[fr.sysid] += 1
        return None

    def _on_heartbeat(self, v: _Vehicle, m: tuple[Any, ...]) -> None:
        custom_mode, _, _, base_mode, *_ = m
        t_s = self.t_s
        armed = bool(base_mode & codec.MAV_MODE_FLAG_SAFETY_ARMED)
        if custom_mode != v.custom_mode:
            v.custom_mode = custom_mode
            v.mode = mode_name(v.autopilot, custom_mode)
            v.note(v.mode_changes, (t_s, v.mode))
        if armed and not v.armed:
            v.armed_since_s = t_s
            if v.first_armed_s is None:
                v.first_armed_s = t_s
        elif v.armed and not armed and v.armed_since_s is not None:
            v.flight_time_s += t_s - v.armed_since_s
            v.armed_since_s = None
        v.armed = armed

    def _on_position(self, v: _Vehicle, m: tuple[Any, ...]) -> None:
        _, lat, lon, _, rel_alt, *_ = m
        if lat == 0 and lon == 0:  # no position yet (ArduPilot before its first fix)
            return
        v.lat_deg = lat * 1e-7
        v.lon_deg = lon * 1e-7
        v.rel_alt_m = rel_alt * 1e-3
        v.fresh = True
        self.dirty = True
        v.t_s.append(self.t_s)
        v.lat.append(v.lat_deg)
        v.lon.append(v.lon_deg)
        v.alt.append(v.rel_alt_m)
        v.surveying_at.append(v.surveying(self.alt_min_m))

    def _on_sys_status(self, v: _Vehicle, m: tuple[Any, ...]) -> None:
        if m[12] >= 0:  # battery_remaining, -1: unknown
            v.battery_pct = float(m[12])

    def _on_battery_status(self, v: _Vehicle, m: tuple[Any, ...]) -> None:
        if m[_BATTERY_REMAINING] >= 0:
            v.battery_pct = float(m[_BATTERY_REMAINING])

    def _on_extended_sys_state(self, v: _Vehicle, m: tuple[Any, ...]) -> None:
        try:
            v.landed = LandedState(m[1])
        except ValueError:
            v.landed = LandedState.UNKNOWN

    def _on_command_ack(self, v: _Vehicle, m: tuple[Any, ...]) -> None:
        command, result, *_ = m
        if result not in (codec.MAV_RESULT_ACCEPTED, codec.MAV_RESULT_IN_PROGRESS):
            what = f"{self.t_s:.1f}s {codec.command_name(command)} {codec.result_name(result)}"
            v.note(v.rejected_commands, what)

    def _on_statustext(self, v: _Vehicle, m: tuple[Any, ...]) -> None:
        severity, raw, *_ = m
        text = _text(raw)
        v.statustexts += 1
        lower = text.lower()
        if severity <= _SEVERITY_CRITICAL or any(w in lower for w in _FAILSAFE_WORDS):
            v.note(v.failsafes, f"{self.t_s:.1f}s {text}")

    # -- coverage, every telemetry period like fly ----------------------------------------------

    def _tick(self, t_s: float) -> None:
        """Note one tick: who has a new position, where, and who is surveying now."""
        self.dirty = False
        fresh = [v for v in self.order if v.fresh]
        for v in fresh:
            v.fresh = False
        self._pending.append(
            (
                t_s,
                [v.index for v in fresh],
                [v.lat_deg for v in fresh],
                [v.lon_deg for v in fresh],
                [v.surveying(self.alt_min_m) for v in self.order],
            )
        )
        if len(self._pending) >= self._batch_ticks:
            self.flush()

    def flush(self) -> None:
        """Account the pending ticks, their positions converted to cells in one call."""
        if not self._pending:
            return
        lat = [x for tick in self._pending for x in tick[2]]
        lon = [x for tick in self._pending for x in tick[3]]
        xy = wgs84_to_cell(self.mission, lat, lon).reshape(-1, 2) if lat else np.zeros((0, 2))
        row = 0
        n = len(self.order)
        for t_s, index, _, _, surveying in self._pending:
            ends = self.positions.copy()
            ends[index] = xy[row : row + len(index)]
            row += len(index)
            active = np.zeros(n, dtype=np.bool_)
            active[: len(surveying)] = surveying  # vehicles heard after the tick: not yet
            self._account(t_s, ends, active)
        self._pending.clear()

    def _account(self, t_s: float, ends: np.ndarray, surveying: np.ndarray) -> None:
        """One tick of fly's `_account`: each vehicle's segment since the last tick.

        Once every hotspot is covered nothing more is accounted: there fly's survey ends.
        """
        finite = np.all(np.isfinite(ends), axis=1)
        if self.coverage.all_covered and self.coverage.n_hotspots:
            self.positions = np.where(finite[:, None], ends, self.positions)
            return
        start_ok = np.all(np.isfinite(self.positions), axis=1)
        surveying = surveying & finite
        if surveying.any():
            if self.survey_start_s is None:
                self.survey_start_s = t_s
            before = self.coverage.covered
            active = surveying & start_ok
            if active.any():
                self.coverage = cov.advance(
                    self.coverage,
                    np.where(start_ok[:, None], self.positions, ends),
                    ends,
                    t_s=t_s,
                    step=self._step(t_s),
                    active=active,
                )
                for k in np.flatnonzero(self.coverage.covered & ~before):
                    sysid = self.order[int(self.coverage.covered_by[k])].sysid
                    self.covered_events.append((t_s, int(k), sysid))
            self.tracks = metrics.advance_tracks(self.tracks, ends, active=surveying)
        self.positions = np.where(finite[:, None], ends, self.positions)

    def _step(self, t_s: float) -> int:
        """Planning steps of the mission's nominal period since the survey began."""
        start = self.survey_start_s if self.survey_start_s is not None else t_s
        return 1 + int((t_s - start) // self.mission.step_period_s)

    def finish(self) -> None:
        """The last tick, and the flight time of vehicles still armed at the end of the log."""
        if self.dirty:
            self._tick(self.next_tick_s)
        self.flush()
        for v in self.order:
            if v.armed and v.armed_since_s is not None:
                v.flight_time_s += self.t_s - v.armed_since_s
                v.armed_since_s = None

    # -- results ---------------------------------------------------------------------------------

    def by_sysid(self) -> list[_Vehicle]:
        return sorted(self.order, key=lambda v: v.sysid)

    def tracks_for_report(self) -> list[report.Track]:
        out = []
        for v in self.by_sysid():
            lat = np.frombuffer(v.lat, dtype=np.float64) if len(v.lat) else np.zeros(0)
            lon = np.frombuffer(v.lon, dtype=np.float64) if len(v.lon) else np.zeros(0)
            xy = wgs84_to_cell(self.mission, lat, lon).reshape(-1, 2) if lat.size else None
            out.append(
                report.Track(
                    vehicle_id=v.sysid,
                    t_s=np.array(v.t_s, dtype=np.float64),
                    xy=np.zeros((0, 2)) if xy is None else xy,
                    lat_deg=lat.copy(),
                    lon_deg=lon.copy(),
                    rel_alt_m=np.array(v.alt, dtype=np.float64),
                    surveying=np.array(v.surveying_at, dtype=np.bool_),
                )
            )
        return out

    def run_metrics(self, source: dict[str, Any]) -> metrics.RunMetrics:
        """The metrics run, vehicles in sysid order (as fly orders them)."""
        ordered = self.by_sysid()
        perm = [v.index for v in ordered]
        tracks = metrics.TrackStats(
            last_xy=self.tracks.last_xy[perm],
            path_length_cells=self.tracks.path_length_cells[perm],
            min_separation_cells=self.tracks.min_separation_cells,
        )
        c = self.coverage
        hotspots = [
            {
                "hotspot": k,
                "covered": bool(c.covered[k]),
                "t_s": round(float(c.covered_t_s[k]), 3) if c.covered[k] else None,
                "vehicle": self.order[int(c.covered_by[k])].sysid if c.covered[k] else None,
            }
            for k in range(c.n_hotspots)
        ]
        extra = {
            "source": source,
            "duration_s": round(self.t_s, 3),
            "vehicles": [
                {
                    "sysid": v.sysid,
                    "autopilot": v.autopilot.value,
                    "flight_time_s": round(v.flight_time_s, 3),
                    "first_armed_s": None if v.first_armed_s is None else round(v.first_armed_s, 3),
                    "landed_state": v.landed.name.lower(),
                    "armed": v.armed,
                    "battery_pct": v.battery_pct,
                    "position_samples": len(v.t_s),
                    "mode_changes": [{"t_s": round(t, 3), "mode": m} for t, m in v.mode_changes],
                    "failsafes": list(v.failsafes),
                    "rejected_commands": list(v.rejected_commands),
                    "statustexts": v.statustexts,
                }
                for v in ordered
            ],
            "hotspots": hotspots,
            "ignored_sysids": {str(k): n for k, n in sorted(self.ignored_sysids.items())},
        }
        return metrics.run_metrics(
            c, tracks, seed=self.mission.seed, cell_m=self.mission.grid.cell_m, extra=extra
        )


def _text(raw: bytes) -> str:
    return raw.split(b"\0", 1)[0].decode("utf-8", errors="replace")


# -- the edges: file, streams, outputs -------------------------------------------------------


async def replay(tlog_path: Path, mission: Mission, options: ReplayOptions) -> ReplaySummary:
    """Replay `tlog_path` against `mission`; write what `options` ask; return the summary.

    Raises LogError (an InputError) when the file holds no vehicle's telemetry at all.
    """
    _check(options)
    _check_file(tlog_path)
    streaming = options.speed is not None
    reader = TlogReader(tlog_path, wanted=None if options.forward else _WANTED)
    state = _Replay(mission, batch_ticks=1 if streaming else 256)
    try:
        if streaming:
            await _stream(reader, state, options)
        else:
            for fr in reader:
                state.feed(fr)
    except OSError as exc:
        raise LogError(str(tlog_path), f"cannot read: {exc.strerror or exc}") from exc
    state.finish()
    if reader.records == 0:
        raise LogError(
            str(tlog_path),
            f"no valid MAVLink frame in {reader.bytes_read} bytes (not a .tlog?)",
        )
    if not state.order:
        raise LogError(
            str(tlog_path), f"no autopilot HEARTBEAT among {reader.records} valid frames"
        )
    log.info(
        "%s: vehicles %s; mission clock: %s (speedup %g)",
        tlog_path,
        ", ".join(f"{v.sysid} ({v.autopilot.value})" for v in state.by_sysid()),
        state.clock,
        state.speedup,
    )
    if not streaming:
        for t_s, k, sysid in state.covered_events:
            log.info("hotspot %d covered by vehicle %d at %.1f s", k, sysid, t_s)
    if reader.bad_records:
        log.warning(
            "%s: %d bad records (%d bytes) skipped",
            tlog_path,
            reader.bad_records,
            reader.bad_bytes,
        )
    if reader.timestamps_backwards:
        log.warning(
            "%s: %d records went back in time (kept at the latest time)",
            tlog_path,
            reader.timestamps_backwards,
        )
    source = {
        "tlog": str(tlog_path),
        "records": reader.records,
        "bad_records": reader.bad_records,
        "bad_bytes": reader.bad_bytes,
        "unknown_messages": reader.unknown_messages,
        "timestamps_backwards": reader.timestamps_backwards,
        "ignored_components": state.ignored_components,
        "clock": state.clock,
        "speedup": state.speedup,
    }
    run = state.run_metrics(source)
    doc = metrics.document(mission.name, mission.algorithm.name, [run])
    if options.json_path is not None:
        options.json_path.parent.mkdir(parents=True, exist_ok=True)
        options.json_path.write_text(metrics.dumps(doc), encoding="utf-8")
    if options.report_dir is not None:
        _write_report(options.report_dir, state, doc)
    return ReplaySummary(
        tlog=tlog_path,
        vehicles=tuple(v.sysid for v in state.by_sysid()),
        records=reader.records,
        bad_records=reader.bad_records,
        covered=run.covered,
        n_hotspots=run.n_hotspots,
        time_to_cover_all_s=run.time_to_cover_all_s,
        duration_s=state.t_s,
    )


def _check_file(path: Path) -> None:
    if not path.is_file():
        raise LogError(str(path), "no such file" if not path.exists() else "not a file")


def _check(options: ReplayOptions) -> None:
    if options.speed is not None and not (math.isfinite(options.speed) and options.speed > 0):
        raise InputError(f"--speed: must be > 0 (got {options.speed:g})")
    if options.speed is None:
        for flag, value in (("--forward", options.forward), ("--mqtt", options.mqtt)):
            if value is not None:
                raise InputError(f"{flag}: re-streaming needs --speed X (e.g. --speed 1)")
    if options.forward is not None:
        from bee_gcs.link.transport import parse_url

        parse_url(options.forward)  # ConnectionUrlError (an InputError) names the URL
    if options.mqtt is not None:
        from bee_gcs.mqtt import parse_url as parse_mqtt_url

        parse_mqtt_url(options.mqtt, field="--mqtt")


async def _stream(reader: TlogReader, state: _Replay, options: ReplayOptions) -> None:
    """Feed the frames at `speed` times the pace they were logged, forwarding as we go."""
    assert options.speed is not None
    speed = options.speed
    bridge = None
    if options.mqtt is not None:
        from bee_gcs.mqtt import MqttBridge

        bridge = MqttBridge(
            options.mqtt,
            mission_name=state.mission.name,
            grid=state.mission.grid,
            origin=state.mission.origin,
            state_rate_hz=state.mission.mqtt.state_rate_hz,
        )
    async with _open_forward(options.forward) as send, asyncio.TaskGroup() as tg:
        background = []
        if bridge is not None:
            background.append(tg.create_task(bridge.run(), name="replay.mqtt"))
        try:
            wall0 = time.monotonic()
            first_unix_s: float | None = None
            published = 0
            next_update_s = 0.0
            for n, fr in enumerate(reader):
                if first_unix_s is None:
                    first_unix_s = fr.t_unix_s
                ahead_s = (fr.t_unix_s - first_unix_s) / speed - (time.monotonic() - wall0)
                if ahead_s > _PACE_SLACK_S:
                    await asyncio.sleep(ahead_s)
                elif n % _YIELD_EVERY == 0:
                    await asyncio.sleep(0)  # behind schedule: still let the bridge run
                if send is not None and fr.sysid != state.gcs_sysid:
                    send(fr.frame)
                state.feed(fr)
                if len(state.covered_events) > published:
                    for t_s, k, sysid in state.covered_events[published:]:
                        log.info("hotspot %d covered by vehicle %d at %.1f s", k, sysid, t_s)
                        if bridge is None:
                            continue
                        bridge.event(
                            "hotspot_covered",
                            t_s=t_s,
                            sysid=sysid,
                            message=f"hotspot {k} covered",
                            data={"hotspot": k},
                        )
                    published = len(state.covered_events)
                if bridge is not None and time.monotonic() >= next_update_s:
                    bridge.update(_snapshot(state))  # the bridge samples the latest anyway
                    next_update_s = time.monotonic() + _SNAPSHOT_PERIOD_S
            if bridge is not None:
                bridge.update(_snapshot(state))
        finally:
            for task in background:
                task.cancel()


def _snapshot(state: _Replay) -> SwarmSnapshot:
    from bee_gcs.mqtt import CoverageSnapshot, SwarmSnapshot, VehicleSnapshot

    vehicles = tuple(
        VehicleSnapshot(
            sysid=v.sysid,
            x=float(state.positions[v.index, 0]),
            y=float(state.positions[v.index, 1]),
            lat_deg=None if math.isnan(v.lat_deg) else v.lat_deg,
            lon_deg=None if math.isnan(v.lon_deg) else v.lon_deg,
            rel_alt_m=None if math.isnan(v.rel_alt_m) else v.rel_alt_m,
            battery_pct=v.battery_pct,
            mode=v.mode,
            armed=v.armed,
            role="plan" if v.surveying(state.alt_min_m) else "-",
        )
        for v in state.order
    )
    return SwarmSnapshot(
        t_s=state.t_s,
        phase="replay",
        vehicles=vehicles,
        coverage=CoverageSnapshot.of(state.coverage, elapsed_s=state.t_s),
    )


@contextlib.asynccontextmanager
async def _open_forward(url: str | None) -> AsyncIterator[Callable[[bytes], None] | None]:
    """A send function for raw frames to a MAVLink URL through the link's transport."""
    if url is None:
        yield None
        return
    async with open_transport(url) as port:
        if not port.initial_addresses:
            raise InputError(f"--forward: {url}: needs a destination, e.g. udpout:HOST:PORT")
        address = port.initial_addresses[0]
        # Nothing is attached to the port: what the destination sends back is discarded.

        def send(frame: bytes) -> None:
            port.send(frame, address)

        yield send


# -- the report folder -----------------------------------------------------------------------


def _write_report(folder: Path, state: _Replay, doc: dict[str, Any]) -> None:
    """Every report file, then index.html, which shows only those that were written."""
    folder.mkdir(parents=True, exist_ok=True)
    mission = state.mission
    c = state.coverage
    ids = [v.sysid for v in state.order]  # by coverage index
    tracks = state.tracks_for_report()
    title = f"{mission.name}: replay of {Path(doc['runs'][0]['source']['tlog']).name}"
    writers: list[tuple[str, str, Callable[[Path], None]]] = [
        ("metrics.json", "the metrics JSON", lambda p: _write_text(p, metrics.dumps(doc))),
        (
            "heatmap.png",
            "vehicle entries per cell, hotspots covered (filled) and missed (hollow)",
            lambda p: report.write_heatmap(p, c, title=mission.name),
        ),
        (
            "tracks.png",
            "tracks over the hotspots (solid: at survey altitude)",
            lambda p: report.write_tracks_plot(p, c, tracks, title=mission.name),
        ),
        (
            "coverage.png",
            "hotspots covered over mission time",
            lambda p: report.write_coverage_plot(
                p, c, end_s=state.t_s, vehicle_ids=ids, title=mission.name
            ),
        ),
        (
            "placements.geojson",
            "sensor placements (GeoJSON)",
            lambda p: report.write_placements(p, c, mission, vehicle_ids=ids),
        ),
        ("tracks.csv", "every position sample", lambda p: report.write_tracks_csv(p, tracks)),
    ]
    files = []
    for name, caption, write in writers:
        try:
            write(folder / name)
        except (OSError, ValueError) as exc:
            log.error("could not write %s: %s", folder / name, exc)
            continue
        files.append((name, caption))
    run = doc["runs"][0]
    source = run["source"]
    summary = {
        "mission": mission.name,
        "log": source["tlog"],
        "records": source["records"],
        "bad records skipped": source["bad_records"],
        "timestamps going backwards": source["timestamps_backwards"],
        "mission clock": f"{source['clock']} (speedup {source['speedup']:g})",
        "duration (s)": run["duration_s"],
        "covered": f"{run['covered']}/{run['n_hotspots']}",
        "time to cover all (s)": run["time_to_cover_all_s"],
        "path length (m)": [round(v, 1) for v in run["path_length_m"]],
        "minimum separation (m)": run["min_separation_m"],
    }
    tables = {
        "Vehicles": (
            ("sysid", "autopilot", "flight time (s)", "samples", "modes", "failsafes"),
            [
                (
                    v["sysid"],
                    v["autopilot"],
                    v["flight_time_s"],
                    v["position_samples"],
                    " > ".join(m["mode"] for m in v["mode_changes"]),
                    "; ".join(v["failsafes"]),
                )
                for v in run["vehicles"]
            ],
        ),
        "Hotspots": (
            ("hotspot", "x", "y", "weight", "covered at (s)", "by vehicle"),
            [
                (h["hotspot"], *_xy_weight(mission, h["hotspot"]), h["t_s"], h["vehicle"])
                for h in run["hotspots"]
            ],
        ),
    }
    report.write_index(
        folder / "index.html", title=title, summary=summary, tables=tables, files=files
    )


def _write_text(path: Path, text: str) -> None:
    path.write_text(text, encoding="utf-8")


def _xy_weight(mission: Mission, k: int) -> Iterable[float]:
    h = mission.hotspots[k]
    return (h.x, h.y, h.weight)
