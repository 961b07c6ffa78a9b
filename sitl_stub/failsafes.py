"""The autopilot's own failsafes: GCS link lost, battery low and critical, geofence,
PX4's offboard signal lost; and the battery drain that feeds them.

The dialect's parameters choose each action (see `autopilots.Tunables`); a failsafe
switches mode with `reason` set, which `query()["failsafe"]` reports.
"""

from __future__ import annotations

import math

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from sitl_stub import modes
from sitl_stub.autopilots import Behaviour
from sitl_stub.state import VehicleState

M = mavlink2


def drain_battery(v: VehicleState, dt_s: float) -> None:
    if v.armed and v.in_air:
        vn, ve, vd = v.world.vel[v.i]
        v.current_a = 14.0 + 0.4 * math.sqrt(vn * vn + ve * ve) + 2.0 * max(-vd, 0.0)
    elif v.armed:
        v.current_a = 2.0
    else:
        v.current_a = 0.3
    v.consumed_mah += v.current_a * v.faults.battery_drain_factor * dt_s / 3.6
    v.battery_pct = max(0.0, 100.0 - 100.0 * v.consumed_mah / v.tun.battery_capacity_mah)


def check(v: VehicleState, now_s: float) -> None:
    """Fire whichever failsafe's trigger is met now."""
    tun = v.tun
    text = v.dialect.text
    flying = v.armed and v.in_air
    if (
        flying
        and v.gcs_seen
        and not v.gcs_lost
        and now_s - v.gcs_heartbeat_at_s > tun.gcs_timeout_s
    ):
        v.gcs_lost = True
        if tun.gcs_action is not None:
            v.statustext(M.MAV_SEVERITY_CRITICAL, text["gcs_lost"])
            _failsafe_to(v, tun.gcs_action, "gcs")
    if v.battery_stage < 2 and v.battery_pct <= tun.battery_critical_pct:
        v.battery_stage = 2
        if flying and tun.battery_critical_action is not None:
            v.statustext(M.MAV_SEVERITY_CRITICAL, text["battery_critical"])
            _failsafe_to(v, tun.battery_critical_action, "battery_critical")
    elif v.battery_stage < 1 and v.battery_pct <= tun.battery_low_pct:
        v.battery_stage = 1
        if flying and tun.battery_low_action is not None:
            v.statustext(M.MAV_SEVERITY_WARNING, text["battery_low"])
            _failsafe_to(v, tun.battery_low_action, "battery_low")
    if flying and tun.fence_enabled:
        _check_fence(v)
    if (
        v.mode.behaviour is Behaviour.GUIDED
        and v.dialect.guided_needs_stream
        and now_s - v.setpoint_at_s > tun.offboard_loss_s
        and tun.offboard_loss_action is not None
    ):
        v.statustext(M.MAV_SEVERITY_CRITICAL, text["offboard_lost"])
        _failsafe_to(v, tun.offboard_loss_action, "offboard_lost")
    if v.guided_vel is not None and now_s - v.guided_at_s > tun.velocity_setpoint_timeout_s:
        v.guided_vel = None
        modes.apply_behaviour(v)


def _check_fence(v: VehicleState) -> None:
    tun = v.tun
    n, e, d = v.world.pos[v.i]
    home = v.home_or_boot_ned
    outside = math.hypot(n - home[0], e - home[1]) > tun.fence_radius_m
    outside = outside or -d > tun.fence_alt_max_m
    if outside and not v.fence_breached:
        v.fence_breached = True
        if tun.fence_action is not None:
            v.statustext(M.MAV_SEVERITY_CRITICAL, v.dialect.text["fence"])
            _failsafe_to(v, tun.fence_action, "fence")
    elif not outside:
        v.fence_breached = False


def _failsafe_to(v: VehicleState, behaviour: Behaviour, reason: str) -> None:
    d = v.dialect
    mode = {Behaviour.RTL: d.rtl_mode, Behaviour.LAND: d.land_mode}.get(behaviour, d.hold_mode)
    if v.mode.behaviour is Behaviour.LAND and behaviour is not Behaviour.LAND:
        return  # already landing: a failsafe never makes things worse
    if modes.set_mode(v, mode, reason=reason) != modes.ACCEPTED and mode != d.land_mode:
        modes.set_mode(v, d.land_mode, reason=reason)
