"""Flight modes: switching between them, and what each makes the vehicle fly.

`apply_behaviour` writes the vehicle's setpoint row in `World` from its mode and
targets; the fleet's dynamics then fly it. RTL goes through climb, return, descend and
land phases (`rtl_progress`).
"""

from __future__ import annotations

import math

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from sitl_stub import dynamics
from sitl_stub.dialect import Behaviour, mode_by_custom, mode_by_name
from sitl_stub.state import Ned, VehicleState

M = mavlink2
ACCEPTED: int = M.MAV_RESULT_ACCEPTED


def set_mode(v: VehicleState, name: str, *, reason: str | None = None) -> int:
    """Switch to mode `name` if the autopilot would; `reason` names a failsafe (which
    tries its modes in turn without announcing each refusal)."""
    d = v.dialect
    mode = mode_by_name(d, name)
    why = None
    if mode.needs_rc and not v.rc_present:
        why = "no RC"
    elif mode.needs_position and not v.position_ok:
        why = "requires position"
    if why is not None:
        if reason is None:
            v.statustext(M.MAV_SEVERITY_WARNING, f"Mode change to {mode.said} failed: {why}")
        return d.refused
    if mode.behaviour is Behaviour.GUIDED and d.guided_needs_stream and not v.setpoints_streaming():
        return d.refused
    if mode.behaviour is Behaviour.RTL and v.home_ned is None and not v.position_ok:
        return d.refused
    if mode.retraces and not v.path_ned:
        return d.refused  # no path recorded, or it overflowed: SmartRTL unavailable
    if reason is not None:
        v.failsafe = reason
    elif mode != v.mode:
        v.failsafe = None
    if mode == v.mode and mode.behaviour is not Behaviour.TAKEOFF:
        return ACCEPTED
    v.mode = mode
    v.target_speed_m_s = None
    v.hold_ned = None
    if mode.behaviour is Behaviour.RTL:
        v.rtl_phase = "return" if mode.retraces else "climb"
        v.rtl_phase_at_s = v.now_s
        v.rtl_target_ned = rtl_target(v)
    if mode.behaviour is Behaviour.GUIDED and not d.guided_needs_stream:
        v.guided_pos = v.guided_vel = None
    apply_behaviour(v)
    return ACCEPTED


def set_mode_custom(v: VehicleState, custom_mode: int) -> int:
    mode = mode_by_custom(v.dialect, custom_mode)
    if mode is None:
        return v.dialect.unknown_mode
    return set_mode(v, mode.name)


def stopping_point(v: VehicleState) -> Ned:
    n, e, d = v.world.pos[v.i]
    vn, ve, vd = v.world.vel[v.i]
    k = 0.5 / 3.0  # v^2 / (2a) with a = 3 m/s^2, per component
    return (n + vn * abs(vn) * k, e + ve * abs(ve) * k, min(d + vd * abs(vd) * k, 0.0))


def write_setpoint(
    v: VehicleState,
    kind: int,
    pos: Ned | None = None,
    vel: Ned | None = None,
    speed_m_s: float | None = None,
    descent_m_s: float | None = None,
) -> None:
    sp = v.world.setpoint
    i = v.i
    sp.kind[i] = kind
    if pos is not None:
        sp.pos_ned[i] = pos
    if vel is not None:
        sp.vel_ned[i] = vel
    sp.max_speed_h_m_s[i] = speed_m_s or v.target_speed_m_s or v.tun.max_speed_m_s
    sp.max_descent_m_s[i] = descent_m_s or v.tun.descent_m_s
    sp.max_climb_m_s[i] = v.tun.climb_m_s


def apply_behaviour(v: VehicleState) -> None:
    """Write this vehicle's setpoint row from its mode and targets."""
    if v.crashed or not v.armed:
        write_setpoint(v, dynamics.MOTORS_OFF)
        return
    n, e, _ = v.world.pos[v.i]
    behaviour = v.mode.behaviour
    if behaviour is Behaviour.GUIDED:
        can_climb = v.in_air or v.dialect.guided_needs_stream or v.taking_off()
        if v.guided_pos is not None and can_climb:
            write_setpoint(v, dynamics.POSITION, pos=v.guided_pos)
        elif v.guided_vel is not None and v.in_air:
            write_setpoint(v, dynamics.VELOCITY, vel=v.guided_vel)
        elif v.in_air:
            v.guided_pos = stopping_point(v)
            write_setpoint(v, dynamics.POSITION, pos=v.guided_pos)
        else:
            write_setpoint(v, dynamics.IDLE, pos=(n, e, 0.0))
    elif behaviour is Behaviour.HOLD:
        if v.hold_ned is None and v.in_air:
            v.hold_ned = stopping_point(v)
        if v.hold_ned is not None and (v.in_air or v.taking_off()):
            write_setpoint(v, dynamics.POSITION, pos=v.hold_ned)
        else:
            write_setpoint(v, dynamics.IDLE, pos=(n, e, 0.0))
    elif behaviour is Behaviour.TAKEOFF:
        home = v.home_or_boot_ned
        target = (n, e, home[2] - (v.takeoff_alt_m or v.tun.takeoff_alt_m))
        if v.hold_ned is None:
            v.hold_ned = target
        write_setpoint(v, dynamics.POSITION, pos=v.hold_ned)
    elif behaviour is Behaviour.LAND:
        write_land(v)
    elif behaviour is Behaviour.RTL:
        write_rtl(v)


def _descent_m_s(v: VehicleState, alt_m: float) -> float:
    return v.tun.land_speed_m_s if alt_m < v.tun.land_slow_below_m else v.tun.descent_m_s


def write_land(v: VehicleState) -> None:
    n, e, d = v.world.pos[v.i]
    if not v.in_air:
        write_setpoint(v, dynamics.IDLE, pos=(n, e, 0.0))
        return
    if v.hold_ned is None:
        v.hold_ned = (n, e, 5.0)
    write_setpoint(v, dynamics.POSITION, pos=v.hold_ned, descent_m_s=_descent_m_s(v, -d))


def rtl_target(v: VehicleState) -> Ned:
    """Home, or the nearest rally point (ArduPilot AP_Rally; PX4 RTL_TYPE), chosen as RTL
    starts: each vehicle with a rally point of its own lands there."""
    home = v.home_or_boot_ned
    if not (v.tun.rtl_to_rally and v.rally_ned):
        return home
    n, e, _ = v.world.pos[v.i]
    choices = [*v.rally_ned, home] if v.tun.rtl_rally_or_home else list(v.rally_ned)
    return min(choices, key=lambda p: math.hypot(p[0] - n, p[1] - e))


def write_rtl(v: VehicleState) -> None:
    n, e, d = v.world.pos[v.i]
    home = v.rtl_target_ned or v.home_or_boot_ned
    tun = v.tun
    if not v.in_air:
        write_setpoint(v, dynamics.IDLE, pos=(n, e, 0.0))
        return
    phase = v.rtl_phase
    if phase == "climb":
        write_setpoint(v, dynamics.POSITION, pos=(n, e, min(d, -tun.rtl_alt_m)))
    elif phase == "return" and v.mode.retraces and v.path_ned:
        write_setpoint(v, dynamics.POSITION, pos=v.path_ned[-1], speed_m_s=tun.cruise_speed_m_s)
    elif phase == "return":
        write_setpoint(v, dynamics.POSITION, pos=(home[0], home[1], d), speed_m_s=tun.rtl_speed_m_s)
    elif phase == "descend":
        alt = tun.rtl_descend_alt_m if tun.rtl_descend_alt_m > 0 else -d
        write_setpoint(v, dynamics.POSITION, pos=(home[0], home[1], -min(alt, -d)))
    else:  # land
        write_setpoint(
            v, dynamics.POSITION, pos=(home[0], home[1], 5.0), descent_m_s=_descent_m_s(v, -d)
        )


PATH_SPACING_M = 2.0
PATH_POINTS = 300


def record_path(v: VehicleState) -> None:
    """Add where the vehicle is to SMART_RTL's path (while it flies other modes)."""
    if v.path_ned is None or v.mode.behaviour is Behaviour.RTL:
        return
    n, e, d = v.world.pos[v.i]
    if not v.path_ned or math.dist(v.path_ned[-1], (n, e, d)) >= PATH_SPACING_M:
        if len(v.path_ned) >= PATH_POINTS:
            v.path_ned = None  # ArduCopter: "SmartRTL deactivated: buffer full"
            return
        v.path_ned.append((n, e, d))


def rtl_progress(v: VehicleState) -> None:
    n, e, d = v.world.pos[v.i]
    home = v.rtl_target_ned or v.home_or_boot_ned
    tun = v.tun
    phase = v.rtl_phase
    nxt = phase
    if phase == "climb" and -d >= tun.rtl_alt_m - 0.5:
        nxt = "return"
    elif phase == "return" and v.mode.retraces and v.path_ned:
        if math.dist(v.path_ned[-1], (n, e, d)) < 1.0:
            v.path_ned.pop()  # on to the point before it
            apply_behaviour(v)
        return
    elif phase == "return" and math.hypot(n - home[0], e - home[1]) < 1.0:
        nxt = "descend"
    elif phase == "descend":
        done_alt = tun.rtl_descend_alt_m <= 0 or -d <= tun.rtl_descend_alt_m + 0.5
        if done_alt and v.now_s - v.rtl_phase_at_s >= tun.rtl_loiter_s:
            nxt = "land"
    if nxt != phase:
        v.rtl_phase = nxt
        v.rtl_phase_at_s = v.now_s
        apply_behaviour(v)
    elif phase in ("land", "return"):
        apply_behaviour(v)
