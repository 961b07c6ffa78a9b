"""One autopilot: modes, arming, commands, setpoints, streams, parameters, failsafes.

A `Vehicle` owns no socket and no clock. The fleet hands it decoded messages with the
`Link` they came on, calls `tick(now_s)` for its logic and `stream(now_s)` for its
telemetry, and steps the dynamics from the setpoint row the vehicle writes in `World`.
"""

from __future__ import annotations

import logging
import math
import struct
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from sitl_stub import dynamics, telemetry
from sitl_stub.autopilots import (
    Behaviour,
    Dialect,
    ModeSpec,
    Tunables,
    mode_by_custom,
    mode_by_name,
)
from sitl_stub.faults import FaultState

log = logging.getLogger(__name__)

M = mavlink2
ACCEPTED: int = M.MAV_RESULT_ACCEPTED
DENIED: int = M.MAV_RESULT_DENIED
FAILED: int = M.MAV_RESULT_FAILED
UNSUPPORTED: int = M.MAV_RESULT_UNSUPPORTED
EARTH_RADIUS_M = 6378137.0
FORCE_MAGIC = 21196  # COMPONENT_ARM_DISARM param2 that skips the checks

# REQUEST_DATA_STREAM groups, as ArduCopter fills them.
DATA_STREAMS: dict[int, tuple[int, ...]] = {
    M.MAV_DATA_STREAM_EXTENDED_STATUS: (
        M.MAVLINK_MSG_ID_SYS_STATUS,
        M.MAVLINK_MSG_ID_GPS_RAW_INT,
        M.MAVLINK_MSG_ID_POSITION_TARGET_GLOBAL_INT,
        M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE,
    ),
    M.MAV_DATA_STREAM_POSITION: (
        M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
        M.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
    ),
    M.MAV_DATA_STREAM_EXTRA1: (M.MAVLINK_MSG_ID_ATTITUDE,),
    M.MAV_DATA_STREAM_EXTRA2: (M.MAVLINK_MSG_ID_VFR_HUD,),
    M.MAV_DATA_STREAM_EXTRA3: (
        M.MAVLINK_MSG_ID_SYSTEM_TIME,
        M.MAVLINK_MSG_ID_BATTERY_STATUS,
        M.MAVLINK_MSG_ID_EKF_STATUS_REPORT,
    ),
}
DATA_STREAMS[M.MAV_DATA_STREAM_ALL] = tuple(sorted({m for g in DATA_STREAMS.values() for m in g}))

_GOLDEN = 0.6180339887  # spreads phases evenly over [0, 1)
_POS_IGNORED = 0b111  # type_mask bits: x, y, z ignored
_VEL_IGNORED = 0b111000
_YAW_IGNORED = 1 << 10


@dataclass(frozen=True)
class BootParams:
    """How long the sensors take to come up after power-on (sim seconds)."""

    gps_fix_s: float = 8.0
    position_ok_s: float = 20.0

    @classmethod
    def fast(cls) -> BootParams:
        return cls(gps_fix_s=0.3, position_ok_s=0.6)


class World:
    """State shared by all vehicles: the dynamics state and one setpoint row each.

    The fleet steps `state`; vehicles write their own row of `setpoint`. `snap` holds the
    latest state as Python floats for cheap per-message reads.
    """

    def __init__(self, home: tuple[float, float, float], spawn_ned: np.ndarray) -> None:
        self.home_lat_deg, self.home_lon_deg, self.home_alt_m = home
        n = spawn_ned.shape[0]
        self.state = dynamics.initial(spawn_ned)
        self.setpoint = dynamics.Setpoint(
            kind=np.full(n, dynamics.MOTORS_OFF, dtype=np.int8),
            pos_ned=np.array(spawn_ned, dtype=np.float64),
            vel_ned=np.zeros((n, 3)),
            max_speed_h_m_s=np.full(n, 10.0),
            max_climb_m_s=np.full(n, 2.5),
            max_descent_m_s=np.full(n, 1.5),
        )
        self._m_per_deg_lat = math.radians(1.0) * EARTH_RADIUS_M
        self._m_per_deg_lon = self._m_per_deg_lat * math.cos(math.radians(self.home_lat_deg))
        self.refresh()

    def refresh(self) -> None:
        s = self.state
        self.pos: list[list[float]] = s.pos_ned.tolist()
        self.vel: list[list[float]] = s.vel_ned.tolist()
        self.broken: list[bool] = s.broken.tolist()

    def to_wgs84(self, north_m: float, east_m: float) -> tuple[float, float]:
        return (
            self.home_lat_deg + north_m / self._m_per_deg_lat,
            self.home_lon_deg + east_m / self._m_per_deg_lon,
        )

    def to_ned(self, lat_deg: float, lon_deg: float) -> tuple[float, float]:
        return (
            (lat_deg - self.home_lat_deg) * self._m_per_deg_lat,
            (lon_deg - self.home_lon_deg) * self._m_per_deg_lon,
        )


class _Sink:
    """pymavlink wants a file to write to; our links write through `Link.send`."""

    def write(self, data: bytes) -> None:
        raise RuntimeError("write through Link.send")


class Link:
    """One MAVLink session of one vehicle (a UDP peer or a TCP connection): its own
    codec (sequence numbers, signing state, parser) and its own stream rates."""

    def __init__(
        self,
        name: str,
        write: Callable[[bytes], None],
        *,
        sysid: int,
        streams_hz: dict[int, float],
        signing_key: bytes | None,
        now_s: float,
        phase: float = 0.0,
    ) -> None:
        self.name = name
        self.write = write
        self.codec = mavlink2.MAVLink(_Sink(), srcSystem=sysid, srcComponent=1)
        self.codec.robust_parsing = True
        if signing_key is not None:
            self.codec.signing.secret_key = signing_key
            self.codec.signing.sign_outgoing = True
            self.codec.signing.link_id = 0
            self.codec.signing.timestamp = _signing_timestamp()
            # As ArduPilot: only RADIO_STATUS may come unsigned.
            self.codec.signing.allow_unsigned_callback = _allow_unsigned
        self.interval_s: dict[int, float] = {}
        self.next_due_s: dict[int, float] = {}
        self.next_any_due_s = math.inf
        # Spread the links' streams over their periods (`phase` in [0, 1)), as vehicles
        # that booted at different times would, so that N vehicles do not send in bursts.
        for k, (msg_id, hz) in enumerate(sorted(streams_hz.items())):
            self.set_interval(msg_id, 1.0 / hz, now_s + (phase + k * _GOLDEN) % 1.0 / hz)
        self.next_heartbeat_s = now_s + phase
        self.rejected = 0

    def set_interval(self, msg_id: int, interval_s: float | None, now_s: float) -> None:
        """Stream `msg_id` every `interval_s` (None: stop)."""
        if interval_s is None or interval_s <= 0.0 or not math.isfinite(interval_s):
            self.interval_s.pop(msg_id, None)
            self.next_due_s.pop(msg_id, None)
        else:
            self.interval_s[msg_id] = interval_s
            self.next_due_s[msg_id] = now_s
        self.next_any_due_s = min(self.next_due_s.values(), default=math.inf)

    def send(self, msg: mavlink2.MAVLink_message) -> None:
        frame = msg.pack(self.codec)
        self.codec.seq = (self.codec.seq + 1) % 256
        self.write(frame)

    def parse(self, data: bytes) -> list[mavlink2.MAVLink_message]:
        msgs = self.codec.parse_buffer(data) or []
        signing = self.codec.signing
        self.rejected = signing.reject_count + signing.badsig_count
        return msgs


def _allow_unsigned(_codec: mavlink2.MAVLink, msg_id: int) -> bool:
    return bool(msg_id == M.MAVLINK_MSG_ID_RADIO_STATUS)


def _signing_timestamp() -> int:
    # MAVLink signing time: 10 us units since 2015-01-01 (wall clock, not sim time:
    # a peer rejects timestamps that go back across restarts).
    return int((time.time() - 1420070400) * 100_000)


@dataclass
class _Command:
    command: int
    params: tuple[float, float, float, float, float, float, float]
    frame: int | None  # COMMAND_INT only
    confirmation: int
    source: tuple[int, int]  # sender's (sysid, compid): the ACK goes back to it


def _as_int(value: float) -> int:
    """A command parameter as an integer; NaN ("unset", as MAVSDK sends) is 0."""
    return int(value) if math.isfinite(value) else 0


def _encode_param(value: float, mav_type: int, bytewise: bool) -> float:
    if mav_type == M.MAV_PARAM_TYPE_REAL32 or not bytewise:
        return float(value)
    return float(struct.unpack("<f", struct.pack("<i", int(value)))[0])


def _decode_param(value: float, mav_type: int, bytewise: bool) -> float:
    if mav_type == M.MAV_PARAM_TYPE_REAL32 or not bytewise:
        return float(value)
    return float(struct.unpack("<i", struct.pack("<f", value))[0])


class Vehicle:
    """One simulated autopilot; index `i` is its row in `World`."""

    def __init__(
        self,
        i: int,
        *,
        sysid: int,
        dialect: Dialect,
        world: World,
        boot: BootParams,
        faults: FaultState,
        rng: np.random.Generator,
    ) -> None:
        self.i = i
        self.sysid = sysid
        self.dialect = dialect
        self.world = world
        self.faults = faults
        self.links: list[Link] = []
        self.params: dict[str, float] = {p.name: float(p.default) for p in dialect.params}
        self.params[dialect.sysid_param] = float(sysid)
        self._param_specs = {p.name: p for p in dialect.params}
        self._param_names = sorted(self.params)
        self.tun: Tunables = dialect.tunables(self.params)
        jitter = float(rng.uniform(0.9, 1.1))
        self.gps_fix_at_s = boot.gps_fix_s * jitter
        self.position_ok_at_s = boot.position_ok_s * jitter
        self.gps_ok = False
        self.position_ok = False
        self.boot_ned = tuple(world.pos[i])  # LOCAL_POSITION_NED origin
        self.home_ned: tuple[float, float, float] | None = None

        self.mode: ModeSpec = mode_by_name(dialect, dialect.boot_mode)
        self.armed = False
        self.in_air = False
        self.landed_at_s: float | None = None
        self.on_ground_since_s: float | None = 0.0
        self.crashed = False
        self.failsafe: str | None = None
        self.battery_pct = 100.0
        self.consumed_mah = 0.0
        self.current_a = 0.0
        self.yaw_rad = 0.0
        self.yaw_from_setpoint = False

        # Targets, in the fleet NED frame.
        self.hold_ned: tuple[float, float, float] | None = None
        self.guided_pos: tuple[float, float, float] | None = None
        self.guided_vel: tuple[float, float, float] | None = None
        self.guided_at_s = -math.inf
        self.setpoint_at_s = -math.inf  # last SET_POSITION_TARGET_* (PX4 offboard signal)
        self.target_speed_m_s: float | None = None
        self.takeoff_alt_m = 0.0
        self.takeoff_pending = False  # ArduCopter: NAV_TAKEOFF accepted, not yet airborne
        self.rtl_phase = ""
        self.rtl_phase_at_s = 0.0

        self.gcs_seen = False
        self._gcs_sysids: set[int] = set()
        self.gcs_heartbeat_at_s = -math.inf
        self.gcs_lost = False
        self.battery_stage = 0  # 0 ok, 1 low handled, 2 critical handled
        self.fence_breached = False

        self._last_command: tuple[int, tuple[float, ...], int] | None = None
        self._after_ack: list[int] = []
        self._unknown_logged: set[str] = set()
        self._text_queue: list[tuple[int, str]] = []
        self._now_s = 0.0
        self._apply_limits()

    # ---- state the outside world may read ------------------------------------------

    def truth(self) -> dict[str, object]:
        """The vehicle's true state, for tests (stub.query)."""
        n, e, d = self.world.pos[self.i]
        lat, lon = self.world.to_wgs84(n, e)
        home = self.home_ned or self.boot_ned
        return {
            "sysid": self.sysid,
            "autopilot": self.dialect.name,
            "mode": self.mode.name,
            "armed": self.armed,
            "in_air": self.in_air,
            "landed": not self.in_air,
            "crashed": self.crashed,
            "lat_deg": lat,
            "lon_deg": lon,
            "alt_m": -d,
            "alt_amsl_m": self.world.home_alt_m - d,
            "north_m": n,
            "east_m": e,
            "local_ned_m": [n - self.boot_ned[0], e - self.boot_ned[1], d - self.boot_ned[2]],
            "vel_ned_m_s": list(self.world.vel[self.i]),
            "home_lat_deg": self.world.to_wgs84(home[0], home[1])[0],
            "home_lon_deg": self.world.to_wgs84(home[0], home[1])[1],
            "battery_pct": self.battery_pct,
            "gps_ok": self.gps_ok,
            "position_ok": self.position_ok,
            "failsafe": self.failsafe,
            "rtl_phase": self.rtl_phase,
            "silent": self.faults.silent(self._now_s),
            "rejected_unsigned": sum(link.rejected for link in self.links),
            "dropped_in": self.faults.dropped_in,
            "dropped_out": self.faults.dropped_out,
            "corrupted": self.faults.corrupted,
            "sim_time_s": self._now_s,
            "params": dict(self.params),
        }

    @property
    def alt_m(self) -> float:
        return -self.world.pos[self.i][2]

    # ---- inbound ----------------------------------------------------------------

    def handle(self, link: Link, msg: mavlink2.MAVLink_message, now_s: float) -> None:
        """Act on one decoded message from `link`."""
        self._now_s = now_s
        name = msg.get_type()
        if self.dialect.gcs_alive_on_any_message and msg.get_srcSystem() in self._gcs_sysids:
            self._gcs_alive()
        handler = _DISPATCH.get(name)
        if handler is None:
            if name not in self._unknown_logged:
                self._unknown_logged.add(name)
                log.debug("vehicle %d ignores %s", self.sysid, name)
            return
        target = getattr(msg, "target_system", 0)
        if target not in (0, self.sysid):
            return
        if getattr(msg, "target_component", 0) not in (0, 1):
            return
        handler(self, link, msg)

    def _on_bad_data(self, link: Link, msg: mavlink2.MAVLink_message) -> None:
        log.debug("vehicle %d: bad data on %s: %s", self.sysid, link.name, msg.reason)

    def _on_heartbeat(self, _link: Link, msg: mavlink2.MAVLink_message) -> None:
        if msg.type == M.MAV_TYPE_GCS:
            self._gcs_sysids.add(msg.get_srcSystem())
            self._gcs_alive()

    def _gcs_alive(self) -> None:
        self.gcs_seen = True
        self.gcs_heartbeat_at_s = self._now_s
        if self.gcs_lost:
            self.gcs_lost = False
            self.statustext(M.MAV_SEVERITY_INFO, "GCS link regained")

    def _on_command_long(self, link: Link, msg: mavlink2.MAVLink_message) -> None:
        params = (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6)
        source = (msg.get_srcSystem(), msg.get_srcComponent())
        cmd = _Command(msg.command, (*params, msg.param7), None, msg.confirmation, source)
        self._run_command(link, cmd)

    def _on_command_int(self, link: Link, msg: mavlink2.MAVLink_message) -> None:
        params = (msg.param1, msg.param2, msg.param3, msg.param4, msg.x / 1e7, msg.y / 1e7)
        source = (msg.get_srcSystem(), msg.get_srcComponent())
        cmd = _Command(msg.command, (*params, msg.z), msg.frame, 0, source)
        self._run_command(link, cmd)

    def _run_command(self, link: Link, cmd: _Command) -> None:
        if cmd.confirmation > 0 and self._last_command is not None:
            last_cmd, last_params, last_result = self._last_command
            if (last_cmd, last_params) == (cmd.command, cmd.params):
                # A retry of what we just did: same answer, no second effect.
                self._ack(link, cmd.command, last_result, cmd.source)
                return
        handler = _COMMANDS.get(cmd.command)
        log.debug("vehicle %d: command %d %s", self.sysid, cmd.command, cmd.params)
        try:
            result = UNSUPPORTED if handler is None else handler(self, link, cmd)
        except (ValueError, OverflowError, KeyError):
            # Exactly one ACK per command, even for parameters we cannot use.
            log.warning("vehicle %d: bad parameters for command %d", self.sysid, cmd.command)
            result = DENIED
        self._last_command = (cmd.command, cmd.params, result)
        self._ack(link, cmd.command, result, cmd.source)
        for msg_id in self._after_ack:
            built = self.build(msg_id)
            if built is not None:
                link.send(built)
        self._after_ack.clear()

    def _ack(self, link: Link, command: int, result: int, source: tuple[int, int]) -> None:
        link.send(M.MAVLink_command_ack_message(command, result, 0, 0, source[0], source[1]))

    def _on_set_mode(self, link: Link, msg: mavlink2.MAVLink_message) -> None:
        result = self._set_mode_custom(msg.custom_mode)
        source = (msg.get_srcSystem(), msg.get_srcComponent())
        self._ack(link, self.dialect.set_mode_ack_command, result, source)

    def _on_request_data_stream(self, link: Link, msg: mavlink2.MAVLink_message) -> None:
        ids = DATA_STREAMS.get(msg.req_stream_id, ())
        rate = msg.req_message_rate if msg.start_stop else 0
        for msg_id in ids:
            link.set_interval(msg_id, 1.0 / rate if rate > 0 else None, self._now_s)

    def _on_position_target_local(self, _link: Link, msg: mavlink2.MAVLink_message) -> None:
        frame = msg.coordinate_frame
        n, e, d = self.world.pos[self.i]
        yaw = self.yaw_rad
        if frame == M.MAV_FRAME_LOCAL_NED:
            origin = self.boot_ned
            rot = False
        elif frame == M.MAV_FRAME_LOCAL_OFFSET_NED:
            origin, rot = (n, e, d), False
        elif frame in (M.MAV_FRAME_BODY_NED, M.MAV_FRAME_BODY_OFFSET_NED):
            origin, rot = (n, e, d), True
        else:
            return
        pos = vel = None
        if msg.type_mask & _POS_IGNORED != _POS_IGNORED:
            x, y = (msg.x, msg.y)
            if rot:
                x, y = x * math.cos(yaw) - y * math.sin(yaw), x * math.sin(yaw) + y * math.cos(yaw)
            pos = (origin[0] + x, origin[1] + y, origin[2] + msg.z)
        if msg.type_mask & _VEL_IGNORED != _VEL_IGNORED:
            vx, vy = msg.vx, msg.vy
            if rot:
                vx, vy = (
                    vx * math.cos(yaw) - vy * math.sin(yaw),
                    vx * math.sin(yaw) + vy * math.cos(yaw),
                )
            vel = (vx, vy, msg.vz)
        yaw_sp = None if msg.type_mask & _YAW_IGNORED else msg.yaw
        self._setpoint(pos, vel, yaw_sp)

    def _on_position_target_global(self, _link: Link, msg: mavlink2.MAVLink_message) -> None:
        frame = msg.coordinate_frame
        pos = vel = None
        if msg.type_mask & _POS_IGNORED != _POS_IGNORED:
            n, e = self.world.to_ned(msg.lat_int / 1e7, msg.lon_int / 1e7)
            if frame in (M.MAV_FRAME_GLOBAL_INT, M.MAV_FRAME_GLOBAL):
                down = self.world.home_alt_m - msg.alt
            elif frame in (
                M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                M.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                M.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT,
                M.MAV_FRAME_GLOBAL_TERRAIN_ALT,
            ):
                home = self.home_ned or self.boot_ned
                down = home[2] - msg.alt
            else:
                return
            pos = (n, e, down)
        if msg.type_mask & _VEL_IGNORED != _VEL_IGNORED:
            vel = (msg.vx, msg.vy, msg.vz)
        yaw_sp = None if msg.type_mask & _YAW_IGNORED else msg.yaw
        self._setpoint(pos, vel, yaw_sp)

    def _setpoint(
        self,
        pos: tuple[float, float, float] | None,
        vel: tuple[float, float, float] | None,
        yaw: float | None,
    ) -> None:
        if pos is None and vel is None:
            return
        if not all(math.isfinite(x) for x in (pos or vel or ())):
            log.debug("vehicle %d ignores a setpoint with NaN or inf", self.sysid)
            return  # the autopilots drop these too; one would poison the controller
        self.setpoint_at_s = self._now_s
        if self.dialect.setpoints_only_in_guided and (
            self.mode.behaviour is not Behaviour.GUIDED or not self.in_air
        ):
            return  # ArduCopter: setpoints only steer a vehicle flying in GUIDED
        self.guided_pos, self.guided_vel = (pos, None) if pos is not None else (None, vel)
        self.guided_at_s = self._now_s
        self.yaw_from_setpoint = yaw is not None and math.isfinite(yaw)
        if yaw is not None and self.yaw_from_setpoint:
            self.yaw_rad = yaw
        if self.mode.behaviour is Behaviour.GUIDED:
            self._apply_behaviour()

    def _on_param_request_list(self, link: Link, _msg: mavlink2.MAVLink_message) -> None:
        for index, name in enumerate(self._param_names):
            link.send(self._param_value(name, index))

    def _on_param_request_read(self, link: Link, msg: mavlink2.MAVLink_message) -> None:
        if msg.param_index >= 0:
            if msg.param_index >= len(self._param_names):
                return
            name = self._param_names[msg.param_index]
        else:
            name = _param_id(msg.param_id)
            if name not in self.params:
                return
        link.send(self._param_value(name, self._param_names.index(name)))

    def _on_param_set(self, _link: Link, msg: mavlink2.MAVLink_message) -> None:
        name = _param_id(msg.param_id)
        spec = self._param_specs.get(name)
        if spec is None:
            return
        value = _decode_param(msg.param_value, msg.param_type, self.dialect.params_bytewise)
        if spec.mav_type != M.MAV_PARAM_TYPE_REAL32:
            value = float(round(value))
        self.params[name] = value
        self.tun = self.dialect.tunables(self.params)
        self._apply_limits()
        # Everyone listening learns the new value, as the real ones broadcast it.
        for link in self.links:
            link.send(self._param_value(name, self._param_names.index(name)))

    def set_params(self, values: dict[str, float]) -> None:
        """Set parameters by name (start-up values); unknown names are an error."""
        unknown = sorted(set(values) - set(self.params))
        if unknown:
            raise ValueError(f"{self.dialect.name} has no parameter {', '.join(unknown)}")
        self.params.update(values)
        self.tun = self.dialect.tunables(self.params)
        self._apply_limits()

    def _param_value(self, name: str, index: int) -> mavlink2.MAVLink_message:
        spec = self._param_specs[name]
        value = _encode_param(self.params[name], spec.mav_type, self.dialect.params_bytewise)
        return M.MAVLink_param_value_message(
            name.encode(), value, spec.mav_type, len(self._param_names), index
        )

    # ---- commands ------------------------------------------------------------------

    def _cmd_arm(self, _link: Link, cmd: _Command) -> int:
        force = _as_int(cmd.params[1]) == FORCE_MAGIC
        if cmd.params[0] >= 0.5:
            return self.arm(force=force)
        return self.disarm(force=force)

    def arm(self, *, force: bool = False) -> int:
        if self.armed:
            return ACCEPTED
        if self.crashed:
            return DENIED
        reason = None if force else self.prearm_failure()
        if reason is not None:
            self.statustext(M.MAV_SEVERITY_CRITICAL, self.dialect.prearm_prefix + reason)
            return self.dialect.refused
        self.armed = True
        self.on_ground_since_s = self._now_s
        self.landed_at_s = None
        n, e, _ = self.world.pos[self.i]
        if self.position_ok:
            self.home_ned = (n, e, 0.0)
        self.statustext(M.MAV_SEVERITY_INFO, self.dialect.text["armed"])
        self._apply_behaviour()
        return ACCEPTED

    def prearm_failure(self) -> str | None:
        text = self.dialect.text
        if not self.mode.armable:
            return text["not_armable"]
        # Both autopilots' default arming checks want GPS and EKF in every mode.
        if not self.gps_ok:
            return text["no_fix"]
        if not self.position_ok:
            return text["no_ekf"]
        if self.battery_pct <= self.tun.battery_critical_pct:
            return text["battery"]
        guided = self.mode.behaviour is Behaviour.GUIDED
        if guided and self.dialect.guided_needs_stream and not self._setpoints_streaming():
            return text["no_stream"]
        return None

    def disarm(self, *, force: bool = False, reason: str | None = None) -> int:
        if not self.armed:
            return ACCEPTED
        if self.in_air and not force:
            self.statustext(M.MAV_SEVERITY_CRITICAL, self.dialect.text["in_air"])
            return self.dialect.refused
        self.armed = False
        self.takeoff_pending = False
        self.statustext(M.MAV_SEVERITY_INFO, reason or self.dialect.text["disarmed"])
        self._apply_behaviour()
        return ACCEPTED

    def _cmd_takeoff(self, _link: Link, cmd: _Command) -> int:
        d = self.dialect
        if self.in_air or not self.position_ok or self.mode.name not in d.takeoff_modes:
            return d.refused
        if d.takeoff_needs_armed and not self.armed:
            return d.refused
        alt = cmd.params[6]
        home = self.home_ned or self.boot_ned
        if not math.isfinite(alt) or alt <= 0.0:
            alt_rel = self.tun.takeoff_alt_m
        elif d.takeoff_alt_is_amsl and cmd.frame is None:
            alt_rel = alt - (self.world.home_alt_m - home[2])
        else:
            alt_rel = alt
        self.takeoff_alt_m = max(alt_rel, 1.0)
        if d.takeoff_mode is not None:
            return self.set_mode(d.takeoff_mode)
        n, e, _ = self.world.pos[self.i]
        self.guided_pos, self.guided_vel = (n, e, home[2] - self.takeoff_alt_m), None
        self.hold_ned = self.guided_pos
        self.guided_at_s = self._now_s
        self.takeoff_pending = True
        self._apply_behaviour()
        return ACCEPTED

    def _cmd_land(self, _link: Link, _cmd: _Command) -> int:
        return self.set_mode(self.dialect.land_mode)

    def _cmd_rtl(self, _link: Link, _cmd: _Command) -> int:
        return self.set_mode(self.dialect.rtl_mode)

    def _cmd_set_mode(self, _link: Link, cmd: _Command) -> int:
        if not _as_int(cmd.params[0]) & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return self.dialect.unknown_mode
        if self.dialect.autopilot == M.MAV_AUTOPILOT_PX4:
            custom = (_as_int(cmd.params[1]) << 16) | (_as_int(cmd.params[2]) << 24)
        else:
            custom = _as_int(cmd.params[1])
        return self._set_mode_custom(custom)

    def _set_mode_custom(self, custom_mode: int) -> int:
        mode = mode_by_custom(self.dialect, custom_mode)
        if mode is None:
            return self.dialect.unknown_mode
        return self.set_mode(mode.name)

    def set_mode(self, name: str, *, reason: str | None = None) -> int:
        mode = mode_by_name(self.dialect, name)
        if mode.needs_position and not self.position_ok:
            self.statustext(
                M.MAV_SEVERITY_WARNING, f"Mode change to {name} failed: requires position"
            )
            return self.dialect.refused
        if (
            mode.behaviour is Behaviour.GUIDED
            and self.dialect.guided_needs_stream
            and not self._setpoints_streaming()
        ):
            return self.dialect.refused
        if mode.behaviour is Behaviour.RTL and self.home_ned is None and not self.position_ok:
            return self.dialect.refused
        if reason is not None:
            self.failsafe = reason
        elif mode != self.mode:
            self.failsafe = None
        if mode == self.mode and mode.behaviour is not Behaviour.TAKEOFF:
            return ACCEPTED
        self.mode = mode
        self.target_speed_m_s = None
        self.hold_ned = None
        if mode.behaviour is Behaviour.RTL:
            self.rtl_phase = "climb"
            self.rtl_phase_at_s = self._now_s
        if mode.behaviour is Behaviour.GUIDED and not self.dialect.guided_needs_stream:
            self.guided_pos = self.guided_vel = None
        self._apply_behaviour()
        return ACCEPTED

    def _cmd_reposition(self, _link: Link, cmd: _Command) -> int:
        if not self.position_ok:
            return self.dialect.refused
        speed, flags, _, yaw, lat, lon, alt = cmd.params
        change_mode = _as_int(flags) & M.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE
        n0, e0, d0 = self.world.pos[self.i]
        if math.isfinite(lat) and math.isfinite(lon) and (lat != 0.0 or lon != 0.0):
            n, e = self.world.to_ned(lat, lon)
        else:
            n, e = n0, e0
        if math.isfinite(alt):
            relative = cmd.frame in (
                M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                M.MAV_FRAME_GLOBAL_RELATIVE_ALT,
            )
            home = self.home_ned or self.boot_ned
            d = home[2] - alt if relative else self.world.home_alt_m - alt
        else:
            d = d0
        if self.mode.behaviour is Behaviour.GUIDED and not self.dialect.guided_needs_stream:
            pass
        elif change_mode:
            target = "GUIDED" if not self.dialect.guided_needs_stream else self.dialect.hold_mode
            if self.set_mode(target) != ACCEPTED:
                return self.dialect.refused
        else:
            return DENIED
        if not self.in_air:
            return self.dialect.refused
        if math.isfinite(yaw):
            self.yaw_rad = math.radians(yaw)
        if self.mode.behaviour is Behaviour.GUIDED:
            self.guided_pos, self.guided_vel = (n, e, d), None
            self.guided_at_s = self._now_s
        else:
            self.hold_ned = (n, e, d)
        self.target_speed_m_s = speed if speed > 0 else None
        self._apply_behaviour()
        return ACCEPTED

    def _cmd_change_speed(self, _link: Link, cmd: _Command) -> int:
        if cmd.params[1] > 0:
            self.target_speed_m_s = cmd.params[1]
            self._apply_behaviour()
        return ACCEPTED

    def _cmd_set_home(self, _link: Link, cmd: _Command) -> int:
        if not self.position_ok:
            return self.dialect.refused
        if cmd.params[0] >= 0.5:
            n, e, _ = self.world.pos[self.i]
        else:
            n, e = self.world.to_ned(cmd.params[4], cmd.params[5])
        self.home_ned = (n, e, 0.0)
        self._after_ack.append(M.MAVLINK_MSG_ID_HOME_POSITION)
        return ACCEPTED

    def _cmd_fence_enable(self, _link: Link, cmd: _Command) -> int:
        name = self.dialect.fence_enable_param
        if name is None:
            return UNSUPPORTED
        self.params[name] = 1.0 if cmd.params[0] >= 0.5 else 0.0
        self.tun = self.dialect.tunables(self.params)
        return ACCEPTED

    def _cmd_set_message_interval(self, link: Link, cmd: _Command) -> int:
        msg_id, interval_us = _as_int(cmd.params[0]), cmd.params[1]
        if msg_id not in telemetry.BUILDERS:
            return UNSUPPORTED
        if interval_us == 0:
            hz = self.dialect.default_streams_hz.get(msg_id)
            link.set_interval(msg_id, 1.0 / hz if hz else None, self._now_s)
        elif interval_us < 0:
            link.set_interval(msg_id, None, self._now_s)
        else:
            link.set_interval(msg_id, interval_us / 1e6, self._now_s)
        return ACCEPTED

    def _cmd_get_message_interval(self, link: Link, cmd: _Command) -> int:
        msg_id = _as_int(cmd.params[0])
        interval = link.interval_s.get(msg_id)
        us = -1 if interval is None else round(interval * 1e6)
        if msg_id == M.MAVLINK_MSG_ID_HEARTBEAT:
            us = 1_000_000
        link.send(M.MAVLink_message_interval_message(msg_id, us))
        return ACCEPTED

    def _cmd_request_message(self, _link: Link, cmd: _Command) -> int:
        msg_id = _as_int(cmd.params[0])
        if msg_id not in telemetry.BUILDERS:
            return UNSUPPORTED
        if msg_id == M.MAVLINK_MSG_ID_HOME_POSITION and self.home_ned is None:
            return FAILED
        self._after_ack.append(msg_id)
        return ACCEPTED

    def _cmd_request_autopilot_version(self, _link: Link, _cmd: _Command) -> int:
        self._after_ack.append(M.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
        return ACCEPTED

    # ---- behaviour -----------------------------------------------------------------

    def _setpoints_streaming(self) -> bool:
        return self._now_s - self.setpoint_at_s <= self.tun.offboard_loss_s or (
            self.tun.offboard_loss_s == math.inf and self.setpoint_at_s > -math.inf
        )

    def _apply_limits(self) -> None:
        sp = self.world.setpoint
        sp.max_climb_m_s[self.i] = self.tun.climb_m_s
        sp.max_descent_m_s[self.i] = self.tun.descent_m_s
        sp.max_speed_h_m_s[self.i] = self.target_speed_m_s or self.tun.max_speed_m_s

    def _stopping_point(self) -> tuple[float, float, float]:
        n, e, d = self.world.pos[self.i]
        vn, ve, vd = self.world.vel[self.i]
        k = 0.5 / 3.0  # v^2 / (2a) with a = 3 m/s^2, per component
        return (n + vn * abs(vn) * k, e + ve * abs(ve) * k, min(d + vd * abs(vd) * k, 0.0))

    def _write_setpoint(
        self,
        kind: int,
        pos: tuple[float, float, float] | None = None,
        vel: tuple[float, float, float] | None = None,
        speed_m_s: float | None = None,
        descent_m_s: float | None = None,
    ) -> None:
        sp = self.world.setpoint
        i = self.i
        sp.kind[i] = kind
        if pos is not None:
            sp.pos_ned[i] = pos
        if vel is not None:
            sp.vel_ned[i] = vel
        sp.max_speed_h_m_s[i] = speed_m_s or self.target_speed_m_s or self.tun.max_speed_m_s
        sp.max_descent_m_s[i] = descent_m_s or self.tun.descent_m_s
        sp.max_climb_m_s[i] = self.tun.climb_m_s

    def _apply_behaviour(self) -> None:
        """Write this vehicle's setpoint row from its mode and targets."""
        if self.crashed or not self.armed:
            self._write_setpoint(dynamics.MOTORS_OFF)
            return
        n, e, _ = self.world.pos[self.i]
        behaviour = self.mode.behaviour
        if behaviour is Behaviour.GUIDED:
            can_climb = self.in_air or self.dialect.guided_needs_stream or self._taking_off()
            if self.guided_pos is not None and can_climb:
                self._write_setpoint(dynamics.POSITION, pos=self.guided_pos)
            elif self.guided_vel is not None and self.in_air:
                self._write_setpoint(dynamics.VELOCITY, vel=self.guided_vel)
            elif self.in_air:
                self.guided_pos = self._stopping_point()
                self._write_setpoint(dynamics.POSITION, pos=self.guided_pos)
            else:
                self._write_setpoint(dynamics.IDLE, pos=(n, e, 0.0))
        elif behaviour is Behaviour.HOLD:
            if self.hold_ned is None and self.in_air:
                self.hold_ned = self._stopping_point()
            if self.hold_ned is not None and (self.in_air or self._taking_off()):
                self._write_setpoint(dynamics.POSITION, pos=self.hold_ned)
            else:
                self._write_setpoint(dynamics.IDLE, pos=(n, e, 0.0))
        elif behaviour is Behaviour.TAKEOFF:
            home = self.home_ned or self.boot_ned
            target = (n, e, home[2] - (self.takeoff_alt_m or self.tun.takeoff_alt_m))
            if self.hold_ned is None:
                self.hold_ned = target
            self._write_setpoint(dynamics.POSITION, pos=self.hold_ned)
        elif behaviour is Behaviour.LAND:
            self._write_land()
        elif behaviour is Behaviour.RTL:
            self._write_rtl()

    def _taking_off(self) -> bool:
        return self.takeoff_pending and self.armed

    def _write_land(self) -> None:
        n, e, d = self.world.pos[self.i]
        if not self.in_air:
            self._write_setpoint(dynamics.IDLE, pos=(n, e, 0.0))
            return
        slow = -d < self.tun.land_slow_below_m
        descent = self.tun.land_speed_m_s if slow else self.tun.descent_m_s
        if self.hold_ned is None:
            self.hold_ned = (n, e, 5.0)
        self._write_setpoint(dynamics.POSITION, pos=self.hold_ned, descent_m_s=descent)

    def _write_rtl(self) -> None:
        n, e, d = self.world.pos[self.i]
        home = self.home_ned or self.boot_ned
        tun = self.tun
        if not self.in_air:
            self._write_setpoint(dynamics.IDLE, pos=(n, e, 0.0))
            return
        phase = self.rtl_phase
        if phase == "climb":
            self._write_setpoint(dynamics.POSITION, pos=(n, e, min(d, -tun.rtl_alt_m)))
        elif phase == "return":
            self._write_setpoint(
                dynamics.POSITION, pos=(home[0], home[1], d), speed_m_s=tun.rtl_speed_m_s
            )
        elif phase == "descend":
            alt = tun.rtl_descend_alt_m if tun.rtl_descend_alt_m > 0 else -d
            self._write_setpoint(dynamics.POSITION, pos=(home[0], home[1], -min(alt, -d)))
        else:  # land
            slow = -d < tun.land_slow_below_m
            descent = tun.land_speed_m_s if slow else tun.descent_m_s
            self._write_setpoint(
                dynamics.POSITION, pos=(home[0], home[1], 5.0), descent_m_s=descent
            )

    def _rtl_progress(self) -> None:
        n, e, d = self.world.pos[self.i]
        home = self.home_ned or self.boot_ned
        tun = self.tun
        phase = self.rtl_phase
        nxt = phase
        if phase == "climb" and -d >= tun.rtl_alt_m - 0.5:
            nxt = "return"
        elif phase == "return" and math.hypot(n - home[0], e - home[1]) < 1.0:
            nxt = "descend"
        elif phase == "descend":
            done_alt = tun.rtl_descend_alt_m <= 0 or -d <= tun.rtl_descend_alt_m + 0.5
            if done_alt and self._now_s - self.rtl_phase_at_s >= tun.rtl_loiter_s:
                nxt = "land"
        if nxt != phase:
            self.rtl_phase = nxt
            self.rtl_phase_at_s = self._now_s
            self._apply_behaviour()
        elif phase in ("land", "return"):
            self._apply_behaviour()

    # ---- logic tick ----------------------------------------------------------------

    def tick(self, now_s: float, dt_s: float) -> None:
        """Timers, detections and failsafes; call often (>= 10 Hz of sim time)."""
        self._now_s = now_s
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
        self._battery(dt_s)
        vn, ve, _ = self.world.vel[self.i]
        if self.in_air and not self.yaw_from_setpoint and vn * vn + ve * ve > 1.0:
            self.yaw_rad = math.atan2(ve, vn)  # face the way it flies, as by default
        if self.armed:
            self._detect_air_and_ground(now_s)
        if self.mode.behaviour is Behaviour.RTL and self.in_air:
            self._rtl_progress()
        elif self.mode.behaviour is Behaviour.LAND and self.in_air:
            self._write_land()
        elif (
            self.mode.behaviour is Behaviour.TAKEOFF
            and self.in_air
            and self.hold_ned is not None
            and abs(self.world.pos[self.i][2] - self.hold_ned[2]) < 0.3
        ):
            self.statustext(M.MAV_SEVERITY_INFO, self.dialect.text["takeoff"])
            self.set_mode(self.dialect.hold_mode)
        self._failsafes(now_s)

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
                    self.disarm(reason="Auto disarm")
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
                self.disarm(reason="Auto disarm: landed")
            else:
                self._apply_behaviour()

    def _battery(self, dt_s: float) -> None:
        if self.armed and self.in_air:
            vn, ve, vd = self.world.vel[self.i]
            self.current_a = 14.0 + 0.4 * math.sqrt(vn * vn + ve * ve) + 2.0 * max(-vd, 0.0)
        elif self.armed:
            self.current_a = 2.0
        else:
            self.current_a = 0.3
        used_mah = self.current_a * self.faults.battery_drain_factor * dt_s / 3.6
        self.consumed_mah += used_mah
        self.battery_pct = max(
            0.0, 100.0 - 100.0 * self.consumed_mah / self.tun.battery_capacity_mah
        )

    def _failsafes(self, now_s: float) -> None:
        tun = self.tun
        text = self.dialect.text
        flying = self.armed and self.in_air
        if (
            flying
            and self.gcs_seen
            and not self.gcs_lost
            and now_s - self.gcs_heartbeat_at_s > tun.gcs_timeout_s
        ):
            self.gcs_lost = True
            if tun.gcs_action is not None:
                self.statustext(M.MAV_SEVERITY_CRITICAL, text["gcs_lost"])
                self._failsafe_to(tun.gcs_action, "gcs")
        if self.battery_stage < 2 and self.battery_pct <= tun.battery_critical_pct:
            self.battery_stage = 2
            if flying and tun.battery_critical_action is not None:
                self.statustext(M.MAV_SEVERITY_CRITICAL, text["battery_critical"])
                self._failsafe_to(tun.battery_critical_action, "battery_critical")
        elif self.battery_stage < 1 and self.battery_pct <= tun.battery_low_pct:
            self.battery_stage = 1
            if flying and tun.battery_low_action is not None:
                self.statustext(M.MAV_SEVERITY_WARNING, text["battery_low"])
                self._failsafe_to(tun.battery_low_action, "battery_low")
        if flying and tun.fence_enabled:
            n, e, d = self.world.pos[self.i]
            home = self.home_ned or self.boot_ned
            outside = math.hypot(n - home[0], e - home[1]) > tun.fence_radius_m
            outside = outside or -d > tun.fence_alt_max_m
            if outside and not self.fence_breached:
                self.fence_breached = True
                if tun.fence_action is not None:
                    self.statustext(M.MAV_SEVERITY_CRITICAL, text["fence"])
                    self._failsafe_to(tun.fence_action, "fence")
            elif not outside:
                self.fence_breached = False
        if (
            self.mode.behaviour is Behaviour.GUIDED
            and self.dialect.guided_needs_stream
            and now_s - self.setpoint_at_s > tun.offboard_loss_s
            and tun.offboard_loss_action is not None
        ):
            self.statustext(M.MAV_SEVERITY_CRITICAL, text["offboard_lost"])
            self._failsafe_to(tun.offboard_loss_action, "offboard_lost")
        if (
            self.guided_vel is not None
            and now_s - self.guided_at_s > tun.velocity_setpoint_timeout_s
        ):
            self.guided_vel = None
            self._apply_behaviour()

    def _failsafe_to(self, behaviour: Behaviour, reason: str) -> None:
        d = self.dialect
        mode = {Behaviour.RTL: d.rtl_mode, Behaviour.LAND: d.land_mode}.get(behaviour, d.hold_mode)
        if self.mode.behaviour is Behaviour.LAND and behaviour is not Behaviour.LAND:
            return  # already landing: a failsafe never makes things worse
        if self.set_mode(mode, reason=reason) != ACCEPTED and mode != d.land_mode:
            self.set_mode(d.land_mode, reason=reason)

    def _crash(self) -> None:
        self.crashed = True
        self.armed = False
        self.in_air = False
        self._write_setpoint(dynamics.MOTORS_OFF)
        log.info("vehicle %d crashed", self.sysid)

    # ---- outbound ------------------------------------------------------------------

    def statustext(self, severity: int, text: str) -> None:
        self._text_queue.append((severity, text))

    def stream(self, now_s: float) -> None:
        """Send whatever is due on every link (heartbeat, streams, queued text)."""
        self._now_s = now_s
        if self.faults.silent(now_s):
            self._text_queue.clear()
            return
        texts = self._text_queue
        cache: dict[int, mavlink2.MAVLink_message | None] = {}
        for link in self.links:
            if now_s >= link.next_heartbeat_s:
                link.next_heartbeat_s = max(link.next_heartbeat_s + 1.0, now_s)
                link.send(telemetry.heartbeat(self))
            for severity, text in texts:
                link.send(M.MAVLink_statustext_message(severity, text.encode()[:50], 0, 0))
            if now_s < link.next_any_due_s:
                continue
            due = link.next_due_s
            for msg_id, due_s in due.items():
                if now_s >= due_s:
                    # Never queue a backlog: one message per tick at most.
                    due[msg_id] = max(due_s + link.interval_s[msg_id], now_s)
                    if msg_id not in cache:
                        cache[msg_id] = self.build(msg_id)
                    msg = cache[msg_id]
                    if msg is not None:
                        link.send(msg)
            link.next_any_due_s = min(due.values(), default=math.inf)
        texts.clear()

    def build(self, msg_id: int) -> mavlink2.MAVLink_message | None:
        builder = telemetry.BUILDERS.get(msg_id)
        return None if builder is None else builder(self)


def _param_id(raw: bytes | str) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", errors="replace")
    return raw.split("\x00", 1)[0]


_DISPATCH: dict[str, Callable[[Vehicle, Link, mavlink2.MAVLink_message], None]] = {
    "HEARTBEAT": Vehicle._on_heartbeat,
    "COMMAND_LONG": Vehicle._on_command_long,
    "COMMAND_INT": Vehicle._on_command_int,
    "SET_MODE": Vehicle._on_set_mode,
    "SET_POSITION_TARGET_LOCAL_NED": Vehicle._on_position_target_local,
    "SET_POSITION_TARGET_GLOBAL_INT": Vehicle._on_position_target_global,
    "REQUEST_DATA_STREAM": Vehicle._on_request_data_stream,
    "PARAM_REQUEST_LIST": Vehicle._on_param_request_list,
    "PARAM_REQUEST_READ": Vehicle._on_param_request_read,
    "PARAM_SET": Vehicle._on_param_set,
    "BAD_DATA": Vehicle._on_bad_data,
}

_COMMANDS: dict[int, Callable[[Vehicle, Link, _Command], int]] = {
    M.MAV_CMD_COMPONENT_ARM_DISARM: Vehicle._cmd_arm,
    M.MAV_CMD_NAV_TAKEOFF: Vehicle._cmd_takeoff,
    M.MAV_CMD_NAV_LAND: Vehicle._cmd_land,
    M.MAV_CMD_NAV_RETURN_TO_LAUNCH: Vehicle._cmd_rtl,
    M.MAV_CMD_DO_SET_MODE: Vehicle._cmd_set_mode,
    M.MAV_CMD_DO_REPOSITION: Vehicle._cmd_reposition,
    M.MAV_CMD_DO_CHANGE_SPEED: Vehicle._cmd_change_speed,
    M.MAV_CMD_DO_SET_HOME: Vehicle._cmd_set_home,
    M.MAV_CMD_DO_FENCE_ENABLE: Vehicle._cmd_fence_enable,
    M.MAV_CMD_SET_MESSAGE_INTERVAL: Vehicle._cmd_set_message_interval,
    M.MAV_CMD_GET_MESSAGE_INTERVAL: Vehicle._cmd_get_message_interval,
    M.MAV_CMD_REQUEST_MESSAGE: Vehicle._cmd_request_message,
    M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: Vehicle._cmd_request_autopilot_version,
}
