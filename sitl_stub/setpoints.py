"""SET_POSITION_TARGET_LOCAL_NED and _GLOBAL_INT: frames, type masks, who obeys them."""

from __future__ import annotations

import logging
import math

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from sitl_stub import modes
from sitl_stub.dialect import Behaviour
from sitl_stub.link import Link
from sitl_stub.state import Ned, VehicleState

log = logging.getLogger(__name__)

M = mavlink2
_POS_IGNORED = 0b111  # type_mask bits: x, y, z ignored
_VEL_IGNORED = 0b111000
_YAW_IGNORED = 1 << 10


def _rotate(x: float, y: float, yaw: float) -> tuple[float, float]:
    return x * math.cos(yaw) - y * math.sin(yaw), x * math.sin(yaw) + y * math.cos(yaw)


def on_position_target_local(v: VehicleState, _link: Link, msg: mavlink2.MAVLink_message) -> None:
    frame = msg.coordinate_frame
    here = (v.world.pos[v.i][0], v.world.pos[v.i][1], v.world.pos[v.i][2])
    if frame == M.MAV_FRAME_LOCAL_NED:
        origin, rot = v.boot_ned, False
    elif frame == M.MAV_FRAME_LOCAL_OFFSET_NED:
        origin, rot = here, False
    elif frame in (M.MAV_FRAME_BODY_NED, M.MAV_FRAME_BODY_OFFSET_NED):
        origin, rot = here, True
    else:
        return
    pos: Ned | None = None
    vel: Ned | None = None
    if msg.type_mask & _POS_IGNORED != _POS_IGNORED:
        x, y = _rotate(msg.x, msg.y, v.yaw_rad) if rot else (msg.x, msg.y)
        pos = (origin[0] + x, origin[1] + y, origin[2] + msg.z)
    if msg.type_mask & _VEL_IGNORED != _VEL_IGNORED:
        vx, vy = _rotate(msg.vx, msg.vy, v.yaw_rad) if rot else (msg.vx, msg.vy)
        vel = (vx, vy, msg.vz)
    yaw_sp = None if msg.type_mask & _YAW_IGNORED else msg.yaw
    _setpoint(v, pos, vel, yaw_sp)


def on_position_target_global(v: VehicleState, _link: Link, msg: mavlink2.MAVLink_message) -> None:
    frame = msg.coordinate_frame
    pos: Ned | None = None
    vel: Ned | None = None
    if msg.type_mask & _POS_IGNORED != _POS_IGNORED:
        n, e = v.world.to_ned(msg.lat_int / 1e7, msg.lon_int / 1e7)
        if frame in (M.MAV_FRAME_GLOBAL_INT, M.MAV_FRAME_GLOBAL):
            down = v.world.home_alt_m - msg.alt
        elif frame in (
            M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
            M.MAV_FRAME_GLOBAL_RELATIVE_ALT,
            M.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT,
            M.MAV_FRAME_GLOBAL_TERRAIN_ALT,
        ):
            down = v.home_or_boot_ned[2] - msg.alt
        else:
            return
        pos = (n, e, down)
    if msg.type_mask & _VEL_IGNORED != _VEL_IGNORED:
        vel = (msg.vx, msg.vy, msg.vz)
    yaw_sp = None if msg.type_mask & _YAW_IGNORED else msg.yaw
    _setpoint(v, pos, vel, yaw_sp)


def _setpoint(v: VehicleState, pos: Ned | None, vel: Ned | None, yaw: float | None) -> None:
    if pos is None and vel is None:
        return
    if not all(math.isfinite(x) for x in (pos or vel or ())):
        log.debug("vehicle %d ignores a setpoint with NaN or inf", v.sysid)
        return  # the autopilots drop these too; one would poison the controller
    v.setpoint_at_s = v.now_s
    if v.dialect.setpoints_only_in_guided and (
        v.mode.behaviour is not Behaviour.GUIDED or not v.in_air
    ):
        return  # ArduCopter: setpoints only steer a vehicle flying in GUIDED
    v.guided_pos, v.guided_vel = (pos, None) if pos is not None else (None, vel)
    v.guided_at_s = v.now_s
    v.yaw_from_setpoint = yaw is not None and math.isfinite(yaw)
    if yaw is not None and v.yaw_from_setpoint:
        v.yaw_rad = yaw
    if v.mode.behaviour is Behaviour.GUIDED:
        modes.apply_behaviour(v)
