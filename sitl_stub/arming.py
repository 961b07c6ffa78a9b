"""Arming and disarming, and the pre-arm checks that refuse it (with their texts)."""

from __future__ import annotations

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from sitl_stub import modes
from sitl_stub.dialect import Behaviour
from sitl_stub.state import VehicleState

M = mavlink2
ACCEPTED: int = M.MAV_RESULT_ACCEPTED
DENIED: int = M.MAV_RESULT_DENIED


def prearm_failure(v: VehicleState) -> str | None:
    """Why arming would be refused now, or None."""
    text = v.dialect.text
    if not v.mode.armable:
        return text["not_armable"]
    # Both autopilots' default arming checks want GPS and EKF in every mode.
    if not v.gps_ok:
        return text["no_fix"]
    if not v.position_ok:
        return text["no_ekf"]
    if v.battery_pct <= v.tun.battery_critical_pct:
        return text["battery"]
    guided = v.mode.behaviour is Behaviour.GUIDED
    if guided and v.dialect.guided_needs_stream and not v.setpoints_streaming():
        return text["no_stream"]
    return None


def arm(v: VehicleState, *, force: bool = False) -> int:
    if v.armed:
        return ACCEPTED
    if v.crashed:
        return DENIED
    reason = None if force else prearm_failure(v)
    if reason is not None:
        v.statustext(M.MAV_SEVERITY_CRITICAL, v.dialect.prearm_prefix + reason)
        return v.dialect.refused
    v.armed = True
    v.on_ground_since_s = v.now_s
    v.landed_at_s = None
    n, e, _ = v.world.pos[v.i]
    if v.position_ok:
        v.home_ned = (n, e, 0.0)
    v.path_ned = [(n, e, 0.0)]  # SMART_RTL's path starts where it armed
    v.statustext(M.MAV_SEVERITY_INFO, v.dialect.text["armed"])
    modes.apply_behaviour(v)
    return ACCEPTED


def disarm(v: VehicleState, *, force: bool = False, reason: str | None = None) -> int:
    if not v.armed:
        return ACCEPTED
    if v.in_air and not force:
        v.statustext(M.MAV_SEVERITY_CRITICAL, v.dialect.text["in_air"])
        return v.dialect.refused
    v.armed = False
    v.takeoff_pending = False
    v.statustext(M.MAV_SEVERITY_INFO, reason or v.dialect.text["disarmed"])
    modes.apply_behaviour(v)
    return ACCEPTED
