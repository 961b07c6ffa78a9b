"""Reading a .tlog's frames into per-vehicle facts, ticks and the reconstruction.

`LogReplay.feed` takes every frame `link.tlog.TlogReader` passes (CRC checked),
decodes the few message types replay needs, splits them by sysid (autopilots
only: not the GCS, not other components) and hands each telemetry tick to the
`Reconstruction`. Mission time: the GCS clock marker if the log starts with
one, else the log start (docs/REPLAY.md).
"""

from __future__ import annotations

import math
from array import array
from collections import Counter
from collections.abc import Callable
from typing import Any

from bee_gcs.coverage import survey_floor_m
from bee_gcs.link import codec
from bee_gcs.link.camera import CAMERA_COMPIDS
from bee_gcs.link.tlog import TlogFrame, decoder, parse_clock_marker, parse_survey_end
from bee_gcs.link.vehicle import LAND_MODE, RTL_MODE, mode_name
from bee_gcs.mission import Mission
from bee_gcs.model import Autopilot, LandedState
from bee_gcs.mqtt.payloads import CoverageSnapshot, SwarmSnapshot, VehicleSnapshot
from bee_gcs.replay.reconstruction import Reconstruction
from bee_gcs.replay.releases import ReleaseLog
from bee_gcs.truth import Truth

# Modes in which a vehicle is going home, not surveying (fly stops accounting when it
# sends them home; a return flight over uncovered hotspots does not place sensors).
_UNKNOWN_HEADING = 65535  # GLOBAL_POSITION_INT.hdg when the vehicle does not know
_RETURN_MODES = frozenset({*RTL_MODE.values(), *LAND_MODE.values(), "SMART_RTL", "AUTO.PRECLAND"})
# Failsafes named by the autopilots' STATUSTEXT; CRITICAL and worse count whatever they say.
_FAILSAFE_WORDS = ("failsafe", "fail-safe")
_SEVERITY_CRITICAL = 2
_EVENTS_KEPT = 200  # per vehicle and list: a log full of warnings stays bounded

_ID = codec.message_id
_HEARTBEAT = _ID("HEARTBEAT")
_SYS_STATUS = _ID("SYS_STATUS")
_GLOBAL_POSITION_INT = _ID("GLOBAL_POSITION_INT")
_COMMAND_ACK = _ID("COMMAND_ACK")
_BATTERY_STATUS = _ID("BATTERY_STATUS")
_EXTENDED_SYS_STATE = _ID("EXTENDED_SYS_STATE")
_STATUSTEXT = _ID("STATUSTEXT")
_CAMERA_TRACKING_GEO_STATUS = _ID("CAMERA_TRACKING_GEO_STATUS")
# Its fields in wire order: lat, lon (degE7) and h_acc (m) first, tracking_status 13th.
_TRACKING_LAT, _TRACKING_LON, _TRACKING_H_ACC, _TRACKING_STATUS = 0, 1, 3, 12
_COMMAND_LONG = _ID("COMMAND_LONG")  # the GCS's, for its releases (releases.py)
WANTED = (  # the message types replay reads
    _COMMAND_LONG,
    _HEARTBEAT,
    _SYS_STATUS,
    _GLOBAL_POSITION_INT,
    _COMMAND_ACK,
    _BATTERY_STATUS,
    _EXTENDED_SYS_STATE,
    _STATUSTEXT,
    _CAMERA_TRACKING_GEO_STATUS,
)
_BATTERY_REMAINING = 17  # index in BATTERY_STATUS: 3 scalars, voltages[10], then 4 more


class VehicleRecord:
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
        self.heading_deg: float | None = None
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

    def role(self, alt_min_m: float) -> str:
        """The part the log shows the vehicle playing (a log cannot tell the plan's intent)."""
        if not self.armed:
            return "down"
        if self.mode in _RETURN_MODES:
            return "returning"
        return "plan" if self.surveying(alt_min_m) else "-"

    def note(self, events: list[Any], event: Any) -> None:
        if len(events) < _EVENTS_KEPT:
            events.append(event)


class LogReplay:
    """Frames in: per-vehicle facts kept here, telemetry ticks handed to `swarm`. No I/O."""

    def __init__(
        self, mission: Mission, *, batch_ticks: int = 256, truth: Truth | None = None
    ) -> None:
        self.mission = mission
        self.swarm = Reconstruction(mission, batch_ticks=batch_ticks, truth=truth)
        self.gcs_sysid = mission.link.gcs_sysid
        # The height from which `fly` counts a vehicle as surveying.
        self.alt_min_m = survey_floor_m(mission.survey_altitude_m)
        self.tick_s = 1.0 / mission.rates.telemetry_hz
        self.vehicles: dict[int, VehicleRecord] = {}
        self.order: list[VehicleRecord] = []  # by index (order of appearance)
        self.t0_unix_s: float | None = None
        self.clock = "log start"
        self.speedup = 1.0
        self.t_s = 0.0
        self.next_tick_s = 0.0
        self.dirty = False
        self.ignored_sysids: Counter[int] = Counter()
        self.ignored_components = 0
        self.logged_stop_reason = ""  # why fly said its search ended, if the log says
        self.releases = ReleaseLog()
        self._decode: dict[int, Callable[[bytes], tuple[Any, ...]]] = {
            _HEARTBEAT: decoder("HEARTBEAT"),
            _SYS_STATUS: decoder("SYS_STATUS"),
            _GLOBAL_POSITION_INT: decoder("GLOBAL_POSITION_INT"),
            _COMMAND_ACK: decoder("COMMAND_ACK"),
            _BATTERY_STATUS: decoder("BATTERY_STATUS"),
            _EXTENDED_SYS_STATE: decoder("EXTENDED_SYS_STATE"),
            _STATUSTEXT: decoder("STATUSTEXT"),
            _CAMERA_TRACKING_GEO_STATUS: decoder("CAMERA_TRACKING_GEO_STATUS"),
            _COMMAND_LONG: decoder("COMMAND_LONG"),
        }
        self._handlers: dict[int, Callable[[VehicleRecord, tuple[Any, ...]], None]] = {
            _HEARTBEAT: self._on_heartbeat,
            _SYS_STATUS: self._on_sys_status,
            _GLOBAL_POSITION_INT: self._on_position,
            _COMMAND_ACK: self._on_command_ack,
            _BATTERY_STATUS: self._on_battery_status,
            _EXTENDED_SYS_STATE: self._on_extended_sys_state,
            _STATUSTEXT: self._on_statustext,
            _CAMERA_TRACKING_GEO_STATUS: self._not_a_camera,
            _COMMAND_LONG: self._on_command_long,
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
        if fr.sysid == self.gcs_sysid and fr.msgid == _STATUSTEXT:
            # fly's own record of why a search ended (link.tlog.survey_end_frame).
            said = parse_survey_end(_text(self._decode[_STATUSTEXT](fr.payload)[1]))
            if said:
                self.logged_stop_reason = said
        if fr.msgid == _COMMAND_LONG:
            if fr.sysid == self.gcs_sysid:
                self.releases.command_long(self._decode[_COMMAND_LONG](fr.payload))
            return
        vehicle = self.vehicles.get(fr.sysid)
        if vehicle is None:
            vehicle = self._admit(fr)
            if vehicle is None:
                return
        if fr.compid in CAMERA_COMPIDS:
            self._on_camera(vehicle, fr)
            return
        if fr.compid != codec.MAV_COMP_ID_AUTOPILOT1:
            self.ignored_components += 1
            return
        handler(vehicle, self._decode[fr.msgid](fr.payload))

    def _not_a_camera(self, v: VehicleRecord, m: tuple[Any, ...]) -> None:
        """A tracking report from the autopilot's own component: not a camera's, as in fly."""
        del v, m
        self.ignored_components += 1

    def _on_camera(self, v: VehicleRecord, fr: TlogFrame) -> None:
        """A vehicle's camera, as fly hears it: its HEARTBEAT says it has one (the ground's
        model stops finding for it) and each active report is a find, taken at the next tick."""
        if fr.msgid == _HEARTBEAT:
            self.swarm.camera_heard(v.index)
            return
        if fr.msgid != _CAMERA_TRACKING_GEO_STATUS:
            self.ignored_components += 1
            return
        m = self._decode[fr.msgid](fr.payload)
        lat, lon = m[_TRACKING_LAT] * 1e-7, m[_TRACKING_LON] * 1e-7
        active = m[_TRACKING_STATUS] == codec.CAMERA_TRACKING_STATUS_FLAGS_ACTIVE
        if not active or (lat == 0 and lon == 0) or abs(lat) > 90.0 or abs(lon) > 180.0:
            self.ignored_components += 1
            return
        h_acc = float(m[_TRACKING_H_ACC])
        self.swarm.camera_report(v.index, lat, lon, h_acc if math.isfinite(h_acc) else 0.0)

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

    def _admit(self, fr: TlogFrame) -> VehicleRecord | None:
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
                vehicle = VehicleRecord(fr.sysid, self.swarm.add_vehicle(fr.sysid), dialect)
                self.vehicles[fr.sysid] = vehicle
                self.order.append(vehicle)
                return vehicle
        if fr.sysid != self.gcs_sysid:
            self.ignored_sysids[fr.sysid] += 1
        return None

    def _on_heartbeat(self, v: VehicleRecord, m: tuple[Any, ...]) -> None:
        custom_mode, _, _, base_mode, *_ = m
        t_s = self.t_s
        armed = bool(base_mode & codec.MAV_MODE_FLAG_SAFETY_ARMED)
        if custom_mode != v.custom_mode:
            v.custom_mode = custom_mode
            v.mode = mode_name(v.autopilot, custom_mode)
            v.note(v.mode_changes, (t_s, v.mode))
        if armed and not v.armed:
            self.releases.armed(v.sysid)
            v.armed_since_s = t_s
            if v.first_armed_s is None:
                v.first_armed_s = t_s
        elif v.armed and not armed and v.armed_since_s is not None:
            v.flight_time_s += t_s - v.armed_since_s
            v.armed_since_s = None
        v.armed = armed

    def _on_position(self, v: VehicleRecord, m: tuple[Any, ...]) -> None:
        _, lat, lon, _, rel_alt, _, _, _, hdg, *_ = m
        if lat == 0 and lon == 0:  # no position yet (ArduPilot before its first fix)
            return
        v.heading_deg = None if hdg == _UNKNOWN_HEADING else hdg * 0.01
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

    def _on_sys_status(self, v: VehicleRecord, m: tuple[Any, ...]) -> None:
        if m[12] >= 0:  # battery_remaining, -1: unknown
            v.battery_pct = float(m[12])

    def _on_battery_status(self, v: VehicleRecord, m: tuple[Any, ...]) -> None:
        if m[_BATTERY_REMAINING] >= 0:
            v.battery_pct = float(m[_BATTERY_REMAINING])

    def _on_extended_sys_state(self, v: VehicleRecord, m: tuple[Any, ...]) -> None:
        try:
            v.landed = LandedState(m[1])
        except ValueError:
            v.landed = LandedState.UNKNOWN

    def _on_command_long(self, v: VehicleRecord, m: tuple[Any, ...]) -> None:
        """A vehicle's own COMMAND_LONG: nothing replay reads (the GCS's are in `feed`)."""

    def _on_command_ack(self, v: VehicleRecord, m: tuple[Any, ...]) -> None:
        command, result, *_ = m
        drop = self.releases.ack(
            v.sysid, command, result, t_s=self.t_s, lat_deg=v.lat_deg, lon_deg=v.lon_deg
        )
        if drop is not None:
            self.swarm.release(drop)
        if result not in (codec.MAV_RESULT_ACCEPTED, codec.MAV_RESULT_IN_PROGRESS):
            what = f"{self.t_s:.1f}s {codec.command_name(command)} {codec.result_name(result)}"
            v.note(v.rejected_commands, what)

    def _on_statustext(self, v: VehicleRecord, m: tuple[Any, ...]) -> None:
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
        self.swarm.tick(
            t_s,
            index=[v.index for v in fresh],
            lat_deg=[v.lat_deg for v in fresh],
            lon_deg=[v.lon_deg for v in fresh],
            surveying=[v.surveying(self.alt_min_m) for v in self.order],
        )

    def finish(self) -> None:
        """The last tick, and the flight time of vehicles still armed at the end of the log."""
        if self.dirty:
            self._tick(self.next_tick_s)
        self.swarm.flush()
        for v in self.order:
            if v.armed and v.armed_since_s is not None:
                v.flight_time_s += self.t_s - v.armed_since_s
                v.armed_since_s = None

    # -- results ---------------------------------------------------------------------------------

    def snapshot(self) -> SwarmSnapshot:
        """The swarm as the log has shown it so far, as the flight hands it to MQTT and the map."""
        vehicles = tuple(
            VehicleSnapshot(
                sysid=v.sysid,
                x=float(self.swarm.positions[v.index, 0]),
                y=float(self.swarm.positions[v.index, 1]),
                lat_deg=None if math.isnan(v.lat_deg) else v.lat_deg,
                lon_deg=None if math.isnan(v.lon_deg) else v.lon_deg,
                rel_alt_m=None if math.isnan(v.rel_alt_m) else v.rel_alt_m,
                battery_pct=v.battery_pct,
                mode=v.mode,
                armed=v.armed,
                role=v.role(self.alt_min_m),
                heading_deg=v.heading_deg,
            )
            for v in self.order
        )
        return SwarmSnapshot(
            t_s=self.t_s,
            phase="replay",
            vehicles=vehicles,
            coverage=CoverageSnapshot.of(self.swarm.coverage, elapsed_s=self.t_s),
        )

    def by_sysid(self) -> list[VehicleRecord]:
        return sorted(self.order, key=lambda v: v.sysid)


def _text(raw: bytes) -> str:
    return raw.split(b"\0", 1)[0].decode("utf-8", errors="replace")
