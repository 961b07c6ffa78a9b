"""One autopilot: the state plus its logic tick, its inbound dispatch and its streams.

A `Vehicle` owns no socket and no clock. The fleet hands it decoded messages with the
`Link` they came on, calls `tick(now_s)` for its logic and `stream(now_s)` for its
telemetry, and steps the dynamics from the setpoint row the vehicle writes in `World`.
What it does with each message lives in the modules named for it: `commands`,
`parameters`, `setpoints`, `modes`, `arming`, `failsafes`, `telemetry`.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from sitl_stub import (
    arming,
    commands,
    dynamics,
    failsafes,
    mission_protocol,
    modes,
    parameters,
    pilot,
    setpoints,
    telemetry,
)
from sitl_stub.camera import COMPID as CAMERA_COMPID
from sitl_stub.camera import Camera
from sitl_stub.dialect import Behaviour
from sitl_stub.link import Link
from sitl_stub.state import VehicleState

log = logging.getLogger(__name__)

M = mavlink2
STATUSTEXT_BYTES = 50


class Vehicle(VehicleState):
    """One simulated autopilot; index `i` is its row in `World`."""

    def set_params(self, values: dict[str, float]) -> None:
        """Set parameters by name (start-up values); unknown names are an error."""
        parameters.set_params(self, values)

    # ---- inbound ----------------------------------------------------------------

    def handle(self, link: Link, msg: mavlink2.MAVLink_message, now_s: float) -> None:
        """Act on one decoded message from `link`."""
        self.now_s = now_s
        name = msg.get_type()
        handler = _DISPATCH.get(name)
        if handler is None:
            if name not in self.unknown_logged:
                self.unknown_logged.add(name)
                log.debug("vehicle %d ignores %s", self.sysid, name)
            return
        target = getattr(msg, "target_system", 0)
        if target not in (0, self.sysid):
            return
        if getattr(msg, "target_component", 0) not in (0, 1):
            return
        handler(self, link, msg)

    # ---- logic tick ----------------------------------------------------------------

    def tick(self, now_s: float, dt_s: float) -> None:
        """Timers, detections and failsafes; call often (>= 10 Hz of sim time)."""
        self.now_s = now_s
        if self.crashed:
            return
        if self.faults.crashed or self.world.broken[self.i]:
            self._crash()
            return
        if not self.gps_ok and now_s >= self.gps_fix_at_s:
            self.gps_ok = True
            self.statustext(M.MAV_SEVERITY_INFO, self.dialect.text["gps_ok"])
        if not self.position_ok and now_s >= self.position_ok_at_s and self.gps_ok:
            self.position_ok = True
            n, e, _ = self.world.pos[self.i]
            self.home_ned = (n, e, 0.0)
            self.statustext(M.MAV_SEVERITY_INFO, self.dialect.text["ekf_ok"])
            log.debug("vehicle %d ready: GPS fix and position at %.1f s", self.sysid, now_s)
        pilot.tick(self, now_s)
        mission_protocol.tick(self)
        failsafes.drain_battery(self, dt_s)
        failsafes.reload_if_swapped(self)
        commands.send_due_release_ack(self)
        vn, ve, _ = self.world.vel[self.i]
        if self.in_air and not self.yaw_from_setpoint and vn * vn + ve * ve > 1.0:
            self.yaw_rad = math.atan2(ve, vn)  # face the way it flies, as by default
        if self.armed:
            self._detect_air_and_ground(now_s)
        if self.in_air:
            modes.record_path(self)
        if self.camera is not None:
            self.camera.tick(self.world.pos[self.i], self.armed and self.in_air, now_s)
        behaviour = self.mode.behaviour
        if behaviour is Behaviour.RTL and self.in_air:
            self.faults.silence_now(now_s)
            modes.rtl_progress(self)
        elif behaviour is Behaviour.LAND and self.in_air:
            self.faults.silence_now(now_s)  # a ground station's return may end in LAND
            modes.write_land(self)
        elif (
            behaviour is Behaviour.TAKEOFF
            and self.in_air
            and self.hold_ned is not None
            and abs(self.world.pos[self.i][2] - self.hold_ned[2]) < 0.3
        ):
            self.statustext(M.MAV_SEVERITY_INFO, self.dialect.text["takeoff"])
            modes.set_mode(self, self.dialect.hold_mode)
        failsafes.check(self, now_s)
        if self.onboard_log is not None:
            self.onboard_log.sample(self, now_s)

    def _detect_air_and_ground(self, now_s: float) -> None:
        alt = self.alt_m
        vd = self.world.vel[self.i][2]
        if not self.in_air:
            if alt > 0.3:
                self.in_air = True
                self.takeoff_pending = False
                self.on_ground_since_s = None
            elif self.on_ground_since_s is not None:
                landed = self.landed_at_s is not None
                delay = self.tun.disarm_after_land_s if landed else self.tun.disarm_preflight_s
                if now_s - self.on_ground_since_s >= delay:
                    arming.disarm(self, reason="Auto disarm")
            return
        if alt < 0.05 and abs(vd) < 0.1 and self.world.setpoint.pos_ned[self.i][2] >= -0.05:
            self.in_air = False
            self.on_ground_since_s = now_s
            self.landed_at_s = now_s
            self.hold_ned = None
            self.guided_pos = self.guided_vel = None
            self.statustext(M.MAV_SEVERITY_INFO, self.dialect.text["landed"])
            lands = self.mode.behaviour in (Behaviour.LAND, Behaviour.RTL)
            if lands and self.tun.disarm_when_land_mode_completes:
                arming.disarm(self, reason="Auto disarm: landed")
            else:
                modes.apply_behaviour(self)

    def _crash(self) -> None:
        self.crashed = True
        self.armed = False
        self.in_air = False
        modes.write_setpoint(self, dynamics.MOTORS_OFF)
        log.info("vehicle %d crashed", self.sysid)

    # ---- outbound ------------------------------------------------------------------

    def stream(self, now_s: float) -> None:
        """Send whatever is due on every link (heartbeat, streams, queued text)."""
        self.now_s = now_s
        if self.faults.silent(now_s):
            self.text_queue.clear()
            return
        texts = [self._chunks(severity, text) for severity, text in self.text_queue]
        if self.camera is not None:
            self._stream_camera(self.camera, now_s)
        cache: dict[int, mavlink2.MAVLink_message | None] = {}
        for link in self.links:
            if now_s >= link.next_heartbeat_s:
                link.next_heartbeat_s = max(link.next_heartbeat_s + 1.0, now_s)
                link.send(telemetry.heartbeat(self))
            for chunks in texts:
                # MAVLink 1 has no chunk fields: there the text ends at 50 characters.
                for msg in chunks[:1] if link.mavlink1 else chunks:
                    link.send(msg)
            if now_s < link.next_any_due_s:
                continue
            due = link.next_due_s
            for msg_id, due_s in due.items():
                if now_s >= due_s:
                    # Never queue a backlog: one message per tick at most.
                    due[msg_id] = max(due_s + link.interval_s[msg_id], now_s)
                    if msg_id not in cache:
                        cache[msg_id] = telemetry.build(self, msg_id)
                    msg = cache[msg_id]
                    if msg is not None:
                        link.send(msg)
            link.next_any_due_s = min(due.values(), default=math.inf)
        self.text_queue.clear()

    def _chunks(self, severity: int, text: str) -> list[mavlink2.MAVLink_message]:
        """STATUSTEXT for `text`: one message, or (over 50 bytes) chunks sharing an id, as
        ArduPilot and PX4 send long texts over MAVLink 2."""
        raw = text.encode()
        if len(raw) <= STATUSTEXT_BYTES:
            return [M.MAVLink_statustext_message(severity, raw, 0, 0)]
        self.text_id = self.text_id % 65535 + 1
        parts = [raw[k : k + STATUSTEXT_BYTES] for k in range(0, len(raw), STATUSTEXT_BYTES)]
        if len(parts[-1]) == STATUSTEXT_BYTES:
            parts.append(b"")  # a chunk with a NUL says the text has ended
        return [
            M.MAVLink_statustext_message(severity, part, self.text_id, seq)
            for seq, part in enumerate(parts)
        ]

    def _stream_camera(self, camera: Camera, now_s: float) -> None:
        reports = camera.due(now_s)
        if now_s >= camera.next_heartbeat_s:
            camera.next_heartbeat_s = max(camera.next_heartbeat_s + 1.0, now_s)
            reports.insert(0, camera.heartbeat())
        for msg in reports:
            for link in self.links:
                link.send_as(CAMERA_COMPID, msg)


def _on_bad_data(v: VehicleState, link: Link, msg: mavlink2.MAVLink_message) -> None:
    log.debug("vehicle %d: bad data on %s: %s", v.sysid, link.name, msg.reason)


def _on_heartbeat(v: VehicleState, _link: Link, msg: mavlink2.MAVLink_message) -> None:
    param = v.dialect.gcs_sysid_param
    if param is not None:
        # ArduPilot counts only SYSID_MYGCS's heartbeats, whatever type they say
        # (GCS_MAVLINK::handle_heartbeat): another station keeps no failsafe at bay.
        if msg.get_srcSystem() == int(v.params[param]):
            _gcs_alive(v)
    elif msg.type == M.MAV_TYPE_GCS:
        _gcs_alive(v)


def _gcs_alive(v: VehicleState) -> None:
    v.gcs_seen = True
    v.gcs_heartbeat_at_s = v.now_s
    if v.gcs_lost:
        v.gcs_lost = False
        v.statustext(M.MAV_SEVERITY_INFO, "GCS link regained")


_DISPATCH: dict[str, Callable[[VehicleState, Link, mavlink2.MAVLink_message], None]] = {
    "HEARTBEAT": _on_heartbeat,
    "COMMAND_LONG": commands.on_command_long,
    "COMMAND_INT": commands.on_command_int,
    "SET_MODE": commands.on_set_mode,
    "SET_POSITION_TARGET_LOCAL_NED": setpoints.on_position_target_local,
    "SET_POSITION_TARGET_GLOBAL_INT": setpoints.on_position_target_global,
    "REQUEST_DATA_STREAM": commands.on_request_data_stream,
    "PARAM_REQUEST_LIST": parameters.on_param_request_list,
    "PARAM_REQUEST_READ": parameters.on_param_request_read,
    "PARAM_SET": parameters.on_param_set,
    "MISSION_COUNT": mission_protocol.on_mission_count,
    "MISSION_ITEM_INT": mission_protocol.on_mission_item_int,
    "MISSION_REQUEST_LIST": mission_protocol.on_mission_request_list,
    "MISSION_REQUEST_INT": mission_protocol.on_mission_request_int,
    "MISSION_REQUEST": mission_protocol.on_mission_request,
    "MISSION_CLEAR_ALL": mission_protocol.on_mission_clear_all,
    "MISSION_ACK": mission_protocol.on_mission_ack,
    "BAD_DATA": _on_bad_data,
}
