"""COMMAND_LONG / COMMAND_INT, SET_MODE and REQUEST_DATA_STREAM: one ACK per command.

A retry (confirmation > 0 with the same command and parameters) gets the same answer and
has no second effect; a command we do not know gets UNSUPPORTED.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from sitl_stub import arming, modes, payload, telemetry
from sitl_stub.dialect import Behaviour
from sitl_stub.link import Link
from sitl_stub.state import VehicleState

log = logging.getLogger(__name__)

M = mavlink2
ACCEPTED: int = M.MAV_RESULT_ACCEPTED
DENIED: int = M.MAV_RESULT_DENIED
FAILED: int = M.MAV_RESULT_FAILED
UNSUPPORTED: int = M.MAV_RESULT_UNSUPPORTED
IN_PROGRESS: int = M.MAV_RESULT_IN_PROGRESS
TEMPORARILY_REJECTED: int = M.MAV_RESULT_TEMPORARILY_REJECTED
NO_ACK = -1  # a handler's word that no ACK is sent (--release-ack-loss): none is a MAV_RESULT
PROGRESS_UNKNOWN = 255  # COMMAND_ACK.progress of an IN_PROGRESS without a percentage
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


@dataclass(frozen=True)
class Command:
    command: int
    params: tuple[float, float, float, float, float, float, float]
    frame: int | None  # COMMAND_INT only
    confirmation: int
    source: tuple[int, int]  # sender's (sysid, compid): the ACK goes back to it


def _as_int(value: float) -> int:
    """A command parameter as an integer; NaN ("unset", as MAVSDK sends) is 0."""
    return int(value) if math.isfinite(value) else 0


def _source(msg: mavlink2.MAVLink_message) -> tuple[int, int]:
    return (msg.get_srcSystem(), msg.get_srcComponent())


def on_command_long(v: VehicleState, link: Link, msg: mavlink2.MAVLink_message) -> None:
    params = (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6)
    run(v, link, Command(msg.command, (*params, msg.param7), None, msg.confirmation, _source(msg)))


def on_command_int(v: VehicleState, link: Link, msg: mavlink2.MAVLink_message) -> None:
    params = (msg.param1, msg.param2, msg.param3, msg.param4, msg.x / 1e7, msg.y / 1e7)
    run(v, link, Command(msg.command, (*params, msg.z), msg.frame, 0, _source(msg)))


def run(v: VehicleState, link: Link, cmd: Command) -> None:
    """Carry out one command and answer it with exactly one COMMAND_ACK (none, and none to
    its retransmissions, for a release whose ACK `--release-ack-loss` lost)."""
    if cmd.confirmation > 0 and v.last_command is not None:
        last_cmd, last_params, last_result = v.last_command
        if (last_cmd, last_params) == (cmd.command, cmd.params):
            # A retry of what we just did: same answer, no second effect.
            if last_result != NO_ACK:
                _ack(link, cmd.command, last_result, cmd.source)
            return
    handler = COMMANDS.get(cmd.command)
    log.debug("vehicle %d: command %d %s", v.sysid, cmd.command, cmd.params)
    try:
        result = UNSUPPORTED if handler is None else handler(v, link, cmd)
    except (ValueError, OverflowError, KeyError):
        # Exactly one ACK per command, even for parameters we cannot use.
        log.warning("vehicle %d: bad parameters for command %d", v.sysid, cmd.command)
        result = DENIED
    v.last_command = (cmd.command, cmd.params, result)
    if result == NO_ACK:
        return
    _ack(link, cmd.command, result, cmd.source)
    for msg_id in v.after_ack:
        built = telemetry.build(v, msg_id)
        if built is not None:
            link.send(built)
    v.after_ack.clear()


def _ack(link: Link, command: int, result: int, source: tuple[int, int]) -> None:
    progress = PROGRESS_UNKNOWN if result == IN_PROGRESS else 0
    link.send(M.MAVLink_command_ack_message(command, result, progress, 0, source[0], source[1]))


def send_due_release_ack(v: VehicleState) -> None:
    """The final ACK of a release under way, once the gripper has opened."""
    pending = payload.due_ack(v.payload, v.now_s)
    if pending is not None:
        _ack(pending.link, M.MAV_CMD_DO_GRIPPER, pending.result, pending.source)


def on_set_mode(v: VehicleState, link: Link, msg: mavlink2.MAVLink_message) -> None:
    result = modes.set_mode_custom(v, msg.custom_mode)
    _ack(link, v.dialect.set_mode_ack_command, result, _source(msg))


def on_request_data_stream(v: VehicleState, link: Link, msg: mavlink2.MAVLink_message) -> None:
    ids = DATA_STREAMS.get(msg.req_stream_id, ())
    rate = msg.req_message_rate if msg.start_stop else 0
    for msg_id in ids:
        link.set_interval(msg_id, 1.0 / rate if rate > 0 else None, v.now_s)


def _arm(v: VehicleState, _link: Link, cmd: Command) -> int:
    force = _as_int(cmd.params[1]) == FORCE_MAGIC
    if cmd.params[0] >= 0.5:
        return arming.arm(v, force=force)
    return arming.disarm(v, force=force)


def _takeoff(v: VehicleState, _link: Link, cmd: Command) -> int:
    d = v.dialect
    if v.in_air or not v.position_ok or v.mode.name not in d.takeoff_modes:
        return d.refused
    if d.takeoff_needs_armed and not v.armed:
        return d.refused
    alt = cmd.params[6]
    home = v.home_or_boot_ned
    if not math.isfinite(alt) or alt <= 0.0:
        alt_rel = v.tun.takeoff_alt_m
    elif d.takeoff_alt_is_amsl and cmd.frame is None:
        alt_rel = alt - (v.world.home_alt_m - home[2])
    else:
        alt_rel = alt
    v.takeoff_alt_m = max(alt_rel, 1.0)
    if d.takeoff_mode is not None:
        return modes.set_mode(v, d.takeoff_mode)
    n, e, _ = v.world.pos[v.i]
    v.guided_pos, v.guided_vel = (n, e, home[2] - v.takeoff_alt_m), None
    v.hold_ned = v.guided_pos
    v.guided_at_s = v.now_s
    v.takeoff_pending = True
    modes.apply_behaviour(v)
    return ACCEPTED


def _land(v: VehicleState, _link: Link, _cmd: Command) -> int:
    return modes.set_mode(v, v.dialect.land_mode)


def _rtl(v: VehicleState, _link: Link, _cmd: Command) -> int:
    return modes.set_mode(v, v.dialect.rtl_mode)


def _set_mode(v: VehicleState, _link: Link, cmd: Command) -> int:
    if not _as_int(cmd.params[0]) & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
        return v.dialect.unknown_mode
    if v.dialect.autopilot == M.MAV_AUTOPILOT_PX4:
        custom = (_as_int(cmd.params[1]) << 16) | (_as_int(cmd.params[2]) << 24)
    else:
        custom = _as_int(cmd.params[1])
    return modes.set_mode_custom(v, custom)


def _reposition(v: VehicleState, _link: Link, cmd: Command) -> int:
    d = v.dialect
    if not v.position_ok:
        return d.refused
    speed, flags, _, yaw, lat, lon, alt = cmd.params
    change_mode = _as_int(flags) & M.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE
    n0, e0, d0 = v.world.pos[v.i]
    if math.isfinite(lat) and math.isfinite(lon) and (lat != 0.0 or lon != 0.0):
        n, e = v.world.to_ned(lat, lon)
    else:
        n, e = n0, e0
    if math.isfinite(alt):
        relative = cmd.frame in (
            M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
            M.MAV_FRAME_GLOBAL_RELATIVE_ALT,
        )
        down = v.home_or_boot_ned[2] - alt if relative else v.world.home_alt_m - alt
    else:
        down = d0
    if v.mode.behaviour is Behaviour.GUIDED and not d.guided_needs_stream:
        pass
    elif change_mode:
        target = "GUIDED" if not d.guided_needs_stream else d.hold_mode
        if modes.set_mode(v, target) != ACCEPTED:
            return d.refused
    else:
        return DENIED
    if not v.in_air:
        return d.refused
    if math.isfinite(yaw):
        v.yaw_rad = math.radians(yaw)
    if v.mode.behaviour is Behaviour.GUIDED:
        v.guided_pos, v.guided_vel = (n, e, down), None
        v.guided_at_s = v.now_s
    else:
        v.hold_ned = (n, e, down)
    v.target_speed_m_s = speed if speed > 0 else None
    modes.apply_behaviour(v)
    return ACCEPTED


def _change_speed(v: VehicleState, _link: Link, cmd: Command) -> int:
    taken_in = v.dialect.speed_modes
    if taken_in is not None and cmd.params[1] <= 0:
        return DENIED
    if taken_in is not None and v.mode.name not in taken_in:
        return FAILED
    if cmd.params[1] > 0:
        v.target_speed_m_s = cmd.params[1]
        modes.apply_behaviour(v)
    return ACCEPTED


def _set_home(v: VehicleState, _link: Link, cmd: Command) -> int:
    if not v.position_ok:
        return v.dialect.refused
    if cmd.params[0] >= 0.5:
        n, e, _ = v.world.pos[v.i]
    else:
        n, e = v.world.to_ned(cmd.params[4], cmd.params[5])
    v.home_ned = (n, e, 0.0)
    v.after_ack.append(M.MAVLINK_MSG_ID_HOME_POSITION)
    return ACCEPTED


def _fence_enable(v: VehicleState, _link: Link, cmd: Command) -> int:
    name = v.dialect.fence_enable_param
    if name is None:
        return UNSUPPORTED
    v.params[name] = 1.0 if cmd.params[0] >= 0.5 else 0.0
    v.tun = v.dialect.tunables(v.params)
    return ACCEPTED


def _release(v: VehicleState, link: Link, cmd: Command, *, gripper: bool) -> int:
    """A release (module sitl_stub.payload): PX4's gripper answers IN_PROGRESS first."""
    px4 = v.dialect.autopilot == M.MAV_AUTOPILOT_PX4
    if v.payload is not None and v.payload.pending is not None:
        return TEMPORARILY_REJECTED  # PX4: the same action is under way
    n, e, _ = v.world.pos[v.i]
    result = payload.release(v.payload, counts=px4, now_s=v.now_s, where=v.world.to_wgs84(n, e))
    if result == ACCEPTED and v.payload is not None and payload.ack_lost(v.payload):
        return NO_ACK
    if not (px4 and gripper and result == ACCEPTED and v.payload is not None):
        return result
    v.payload.pending = payload.PendingRelease(
        v.now_s + payload.RELEASE_S, link, cmd.source, result
    )
    return IN_PROGRESS


def _gripper(v: VehicleState, link: Link, cmd: Command) -> int:
    if _as_int(cmd.params[1]) != payload.GRIPPER_RELEASE:
        return ACCEPTED if v.payload is not None else FAILED  # grab: nothing to count
    return _release(v, link, cmd, gripper=True)


def _set_servo(v: VehicleState, link: Link, cmd: Command) -> int:
    if not v.dialect.set_servo:
        return UNSUPPORTED
    channel = _as_int(cmd.params[0])
    if channel in v.dialect.motor_channels:
        v.statustext(M.MAV_SEVERITY_INFO, f"ServoRelayEvent: Channel {channel} is already in use")
        return FAILED
    if v.payload is None:
        return ACCEPTED  # a servo output with nothing on it
    return _release(v, link, cmd, gripper=False)


def _set_message_interval(v: VehicleState, link: Link, cmd: Command) -> int:
    msg_id, interval_us = _as_int(cmd.params[0]), cmd.params[1]
    if msg_id not in telemetry.BUILDERS:
        return UNSUPPORTED
    if interval_us == 0:
        hz = v.dialect.default_streams_hz.get(msg_id)
        link.set_interval(msg_id, 1.0 / hz if hz else None, v.now_s)
    elif interval_us < 0:
        link.set_interval(msg_id, None, v.now_s)
    else:
        link.set_interval(msg_id, interval_us / 1e6, v.now_s)
    return ACCEPTED


def _get_message_interval(_v: VehicleState, link: Link, cmd: Command) -> int:
    msg_id = _as_int(cmd.params[0])
    interval = link.interval_s.get(msg_id)
    us = -1 if interval is None else round(interval * 1e6)
    if msg_id == M.MAVLINK_MSG_ID_HEARTBEAT:
        us = 1_000_000
    link.send(M.MAVLink_message_interval_message(msg_id, us))
    return ACCEPTED


def _request_message(v: VehicleState, _link: Link, cmd: Command) -> int:
    msg_id = _as_int(cmd.params[0])
    if msg_id not in telemetry.BUILDERS:
        return UNSUPPORTED
    if msg_id == M.MAVLINK_MSG_ID_HOME_POSITION and v.home_ned is None:
        return FAILED
    v.after_ack.append(msg_id)
    return ACCEPTED


def _request_autopilot_version(v: VehicleState, _link: Link, _cmd: Command) -> int:
    v.after_ack.append(M.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
    return ACCEPTED


COMMANDS: dict[int, Callable[[VehicleState, Link, Command], int]] = {
    M.MAV_CMD_COMPONENT_ARM_DISARM: _arm,
    M.MAV_CMD_NAV_TAKEOFF: _takeoff,
    M.MAV_CMD_NAV_LAND: _land,
    M.MAV_CMD_NAV_RETURN_TO_LAUNCH: _rtl,
    M.MAV_CMD_DO_SET_MODE: _set_mode,
    M.MAV_CMD_DO_REPOSITION: _reposition,
    M.MAV_CMD_DO_CHANGE_SPEED: _change_speed,
    M.MAV_CMD_DO_SET_HOME: _set_home,
    M.MAV_CMD_DO_FENCE_ENABLE: _fence_enable,
    M.MAV_CMD_DO_GRIPPER: _gripper,
    M.MAV_CMD_DO_SET_SERVO: _set_servo,
    M.MAV_CMD_SET_MESSAGE_INTERVAL: _set_message_interval,
    M.MAV_CMD_GET_MESSAGE_INTERVAL: _get_message_interval,
    M.MAV_CMD_REQUEST_MESSAGE: _request_message,
    M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: _request_autopilot_version,
}
