"""The autopilot's own failsafes: GCS link lost, battery low and critical, geofence,
PX4's offboard signal lost; and the battery drain that feeds them.

The dialect's parameters choose each action (see `dialect.Tunables`); a failsafe
switches mode with `reason` set, which `query()["failsafe"]` reports.
"""

from __future__ import annotations

import math

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from sitl_stub import modes
from sitl_stub.dialect import Action, Behaviour, mode_by_name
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
    capacity = v.endurance_mah or v.tun.battery_capacity_mah
    v.battery_pct = max(0.0, 100.0 - 100.0 * v.consumed_mah / capacity)


def reload_if_swapped(v: VehicleState) -> None:
    """`--swap-s` seconds disarmed on the ground: a full battery and a full payload."""
    if v.swap is None or not v.swap.due(armed=v.armed, in_air=v.in_air, now_s=v.now_s):
        return
    v.consumed_mah = 0.0
    v.battery_pct = 100.0
    v.battery_stage = 0
    if v.payload is not None:
        v.payload.sensors_left = v.payload.params.sensors
        v.payload.reloads += 1


def check(v: VehicleState, now_s: float) -> None:
    """Fire whichever failsafe's trigger is met now."""
    tun = v.tun
    flying = v.armed and v.in_air
    # PX4 ignores a lost data link while it lands (failsafe.cpp: dll_loss_ignored_land).
    landing = v.mode.behaviour is Behaviour.LAND
    # Silence as of its last read of its sockets, not across a catch-up after a stall
    # of its own process (a loaded machine): the GCS's frames wait in them meanwhile.
    heard_s = min(now_s, v.inputs_read_s)
    lost = flying and v.gcs_seen and heard_s - v.gcs_heartbeat_at_s > tun.gcs_timeout_s
    if lost and not v.gcs_lost and not (landing and v.dialect.guided_needs_stream):
        v.gcs_lost = True
        if tun.gcs_action:
            _failsafe_to(v, tun.gcs_action, "gcs", M.MAV_SEVERITY_CRITICAL)
    if v.battery_stage < 2 and v.battery_pct <= tun.battery_critical_pct:
        v.battery_stage = 2
        if flying:
            _failsafe_to(
                v, tun.battery_critical_action, "battery_critical", M.MAV_SEVERITY_CRITICAL
            )
    elif v.battery_stage < 1 and v.battery_pct <= tun.battery_low_pct:
        v.battery_stage = 1
        if flying:
            _failsafe_to(v, tun.battery_low_action, "battery_low", M.MAV_SEVERITY_WARNING)
    polygons = tun.fence_polygons and v.fence_shapes
    if flying and (tun.fence_enabled or (polygons and v.dialect.fence_enable_param is None)):
        _check_fence(v)
    if (
        v.mode.behaviour is Behaviour.GUIDED
        and v.dialect.guided_needs_stream
        and heard_s - v.setpoint_at_s > tun.offboard_loss_s
        and tun.offboard_loss_action
    ):
        _failsafe_to(v, tun.offboard_loss_action, "offboard_lost", M.MAV_SEVERITY_CRITICAL)
    if v.guided_vel is not None and now_s - v.guided_at_s > tun.velocity_setpoint_timeout_s:
        v.guided_vel = None
        modes.apply_behaviour(v)


def _check_fence(v: VehicleState) -> None:
    tun = v.tun
    n, e, d = v.world.pos[v.i]
    home = v.home_or_boot_ned
    outside = math.hypot(n - home[0], e - home[1]) > tun.fence_radius_m
    outside = outside or -d > tun.fence_alt_max_m
    if tun.fence_polygons and v.fence_shapes:
        inclusions = [s for s in v.fence_shapes if s.inclusion]
        outside = outside or any(not s.contains(n, e) for s in inclusions)
        outside = outside or any(s.contains(n, e) for s in v.fence_shapes if not s.inclusion)
    if outside and not v.fence_breached:
        v.fence_breached = True
        if tun.fence_action:
            _failsafe_to(v, tun.fence_action, "fence", M.MAV_SEVERITY_CRITICAL)
    elif not outside:
        v.fence_breached = False


def _failsafe_to(v: VehicleState, action: Action, reason: str, severity: int) -> None:
    """Take the first mode of `action` the vehicle accepts (LAND as the last resort) and
    say so; with no action, only say what happened (as a warning)."""
    d = v.dialect
    text = d.text[reason]
    if not action:
        v.statustext(severity, text)
        return
    if (
        v.mode.behaviour is Behaviour.LAND
        and mode_by_name(d, action[0]).behaviour is not Behaviour.LAND
    ):
        return  # already landing: a failsafe never makes things worse
    for name in (*action, d.land_mode):
        if modes.set_mode(v, name, reason=reason) == modes.ACCEPTED:
            v.statustext(severity, text + d.failsafe_suffix.format(mode=mode_by_name(d, name).said))
            return
