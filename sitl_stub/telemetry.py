"""Telemetry messages built from one vehicle's state (what `Vehicle.stream` sends).

Each builder returns the message, or None when the real autopilot would not send it
yet (no position estimate, no home).
"""

from __future__ import annotations

import math
from collections.abc import Callable

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from sitl_stub.arming import prearm_failure
from sitl_stub.dialect import Behaviour
from sitl_stub.state import VehicleState

M = mavlink2

_SENSORS = (
    M.MAV_SYS_STATUS_SENSOR_3D_GYRO
    | M.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    | M.MAV_SYS_STATUS_SENSOR_3D_MAG
    | M.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
    | M.MAV_SYS_STATUS_SENSOR_GPS
    | M.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
    | M.MAV_SYS_STATUS_AHRS
    | M.MAV_SYS_STATUS_SENSOR_BATTERY
)
_EKF_GOOD = (
    M.EKF_ATTITUDE
    | M.EKF_VELOCITY_HORIZ
    | M.EKF_VELOCITY_VERT
    | M.EKF_POS_HORIZ_REL
    | M.EKF_POS_HORIZ_ABS
    | M.EKF_POS_VERT_ABS
    | M.EKF_PRED_POS_HORIZ_REL
    | M.EKF_PRED_POS_HORIZ_ABS
)
_EKF_BOOTING = M.EKF_ATTITUDE | M.EKF_VELOCITY_VERT | M.EKF_POS_VERT_ABS | M.EKF_CONST_POS_MODE


def heartbeat(v: VehicleState) -> mavlink2.MAVLink_message:
    base = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | M.MAV_MODE_FLAG_STABILIZE_ENABLED
    if v.mode.behaviour is not Behaviour.HOLD:
        base |= M.MAV_MODE_FLAG_GUIDED_ENABLED | M.MAV_MODE_FLAG_AUTO_ENABLED
    if v.armed:
        base |= M.MAV_MODE_FLAG_SAFETY_ARMED
    if v.crashed:
        status = M.MAV_STATE_EMERGENCY
    elif v.failsafe is not None and v.armed:
        status = M.MAV_STATE_CRITICAL
    elif v.armed:
        status = M.MAV_STATE_ACTIVE
    elif v.position_ok:
        status = M.MAV_STATE_STANDBY
    else:
        status = M.MAV_STATE_BOOT if v.dialect.sends_ekf_status else M.MAV_STATE_STANDBY
    return M.MAVLink_heartbeat_message(
        M.MAV_TYPE_QUADROTOR, v.dialect.autopilot, base, v.mode.custom_mode, status, 3
    )


def boot_ms(v: VehicleState) -> int:
    return int(v.now_s * 1000.0) & 0xFFFFFFFF


def reported_ned(v: VehicleState) -> tuple[float, float, float]:
    n, e, d = v.world.pos[v.i]
    return n + v.faults.gps_offset_m(v.now_s), e, d


def sys_status(v: VehicleState) -> mavlink2.MAVLink_message:
    health = _SENSORS if v.gps_ok else _SENSORS & ~M.MAV_SYS_STATUS_SENSOR_GPS
    if v.position_ok and prearm_failure(v) is None:
        health |= M.MAV_SYS_STATUS_PREARM_CHECK
    if not v.fence_breached:
        health |= M.MAV_SYS_STATUS_GEOFENCE
    present = _SENSORS | M.MAV_SYS_STATUS_PREARM_CHECK
    if v.tun.fence_enabled:
        present |= M.MAV_SYS_STATUS_GEOFENCE
    return M.MAVLink_sys_status_message(
        present, present, health, 150,
        int(voltage_v(v) * 1000), int(v.current_a * 100), int(v.battery_pct),
        0, 0, 0, 0, 0, 0, 0, 0, 0,
    )  # fmt: skip


def voltage_v(v: VehicleState) -> float:
    return 4 * (3.3 + 0.9 * v.battery_pct / 100.0)


def gps_raw(v: VehicleState) -> mavlink2.MAVLink_message:
    n, e, d = reported_ned(v)
    vn, ve, _ = v.world.vel[v.i]
    if not v.gps_ok:
        return M.MAVLink_gps_raw_int_message(
            int(v.now_s * 1e6), M.GPS_FIX_TYPE_NO_FIX, 0, 0, 0, 9999, 9999, 0, 0, 0
        )
    lat, lon = v.world.to_wgs84(n, e)
    cog = int((math.degrees(math.atan2(ve, vn)) % 360.0) * 100)
    return M.MAVLink_gps_raw_int_message(
        int(v.now_s * 1e6), M.GPS_FIX_TYPE_3D_FIX, int(lat * 1e7), int(lon * 1e7),
        int((v.world.home_alt_m - d) * 1000), 80, 120, int(math.hypot(vn, ve) * 100),
        cog, 14,
    )  # fmt: skip


def global_position(v: VehicleState) -> mavlink2.MAVLink_message | None:
    if not v.position_ok:
        if not v.dialect.sends_ekf_status:
            return None  # PX4 sends no global position without an estimate
        return M.MAVLink_global_position_int_message(boot_ms(v), 0, 0, 0, 0, 0, 0, 0, 0)
    n, e, d = reported_ned(v)
    vn, ve, vd = v.world.vel[v.i]
    lat, lon = v.world.to_wgs84(n, e)
    home = v.home_or_boot_ned
    hdg = int((math.degrees(v.yaw_rad) % 360.0) * 100)
    return M.MAVLink_global_position_int_message(
        boot_ms(v), int(lat * 1e7), int(lon * 1e7),
        int((v.world.home_alt_m - d) * 1000), int((home[2] - d) * 1000),
        int(vn * 100), int(ve * 100), int(vd * 100), hdg,
    )  # fmt: skip


def local_position(v: VehicleState) -> mavlink2.MAVLink_message | None:
    if not v.position_ok:
        return None
    n, e, d = reported_ned(v)
    vn, ve, vd = v.world.vel[v.i]
    b = v.boot_ned
    return M.MAVLink_local_position_ned_message(
        boot_ms(v), n - b[0], e - b[1], d - b[2], vn, ve, vd
    )


def attitude(v: VehicleState) -> mavlink2.MAVLink_message:
    yaw = math.atan2(math.sin(v.yaw_rad), math.cos(v.yaw_rad))
    return M.MAVLink_attitude_message(boot_ms(v), 0.0, 0.0, yaw, 0.0, 0.0, 0.0)


def vfr_hud(v: VehicleState) -> mavlink2.MAVLink_message:
    vn, ve, vd = v.world.vel[v.i]
    speed = math.hypot(vn, ve)
    throttle = 50 if v.in_air else (10 if v.armed else 0)
    heading = int(math.degrees(v.yaw_rad) % 360.0)
    alt = v.world.home_alt_m - v.world.pos[v.i][2]
    return M.MAVLink_vfr_hud_message(speed, speed, heading, throttle, alt, -vd)


def battery_status(v: VehicleState) -> mavlink2.MAVLink_message:
    cell_mv = int(voltage_v(v) * 250)
    voltages = [cell_mv] * 4 + [65535] * 6
    return M.MAVLink_battery_status_message(
        0, M.MAV_BATTERY_FUNCTION_ALL, M.MAV_BATTERY_TYPE_LIPO, 32767, voltages,
        int(v.current_a * 100), int(v.consumed_mah), -1, int(v.battery_pct),
        time_remaining(v), charge_state(v),
    )  # fmt: skip


def time_remaining(v: VehicleState) -> int:
    """BATTERY_STATUS.time_remaining: seconds left at the present current; 0 unknown."""
    if v.current_a <= 0.0:
        return 0
    capacity = v.endurance_mah or v.tun.battery_capacity_mah
    return max(0, int((capacity - v.consumed_mah) * 3.6 / v.current_a))


def charge_state(v: VehicleState) -> int:
    if v.battery_pct <= v.tun.battery_critical_pct:
        return int(M.MAV_BATTERY_CHARGE_STATE_CRITICAL)
    if v.battery_pct <= v.tun.battery_low_pct:
        return int(M.MAV_BATTERY_CHARGE_STATE_LOW)
    return int(M.MAV_BATTERY_CHARGE_STATE_OK)


def extended_sys_state(v: VehicleState) -> mavlink2.MAVLink_message:
    if not v.in_air:
        landed = M.MAV_LANDED_STATE_ON_GROUND
    elif v.mode.behaviour is Behaviour.LAND or (
        v.mode.behaviour is Behaviour.RTL and v.rtl_phase == "land"
    ):
        landed = M.MAV_LANDED_STATE_LANDING
    elif v.mode.behaviour is Behaviour.TAKEOFF:
        landed = M.MAV_LANDED_STATE_TAKEOFF
    else:
        landed = M.MAV_LANDED_STATE_IN_AIR
    return M.MAVLink_extended_sys_state_message(M.MAV_VTOL_STATE_MC, landed)


def home_position(v: VehicleState) -> mavlink2.MAVLink_message | None:
    if v.home_ned is None:
        return None
    n, e, d = v.home_ned
    lat, lon = v.world.to_wgs84(n, e)
    b = v.boot_ned
    return M.MAVLink_home_position_message(
        int(lat * 1e7), int(lon * 1e7), int((v.world.home_alt_m - d) * 1000),
        n - b[0], e - b[1], d - b[2], [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0,
        int(v.now_s * 1e6),
    )  # fmt: skip


def ekf_status(v: VehicleState) -> mavlink2.MAVLink_message | None:
    if not v.dialect.sends_ekf_status:
        return None
    flags = _EKF_GOOD if v.position_ok else _EKF_BOOTING
    return M.MAVLink_ekf_status_report_message(flags, 0.1, 0.1, 0.1, 0.1, 0.0, 0.0)


def position_target_global(v: VehicleState) -> mavlink2.MAVLink_message:
    sp = v.world.setpoint
    n, e, d = sp.pos_ned[v.i].tolist()
    lat, lon = v.world.to_wgs84(n, e)
    home = v.home_or_boot_ned
    vn, ve, vd = sp.vel_ned[v.i].tolist()
    return M.MAVLink_position_target_global_int_message(
        boot_ms(v), M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, 0b110111111000,
        int(lat * 1e7), int(lon * 1e7), home[2] - d, vn, ve, vd, 0, 0, 0, v.yaw_rad, 0,
    )  # fmt: skip


def position_target_local(v: VehicleState) -> mavlink2.MAVLink_message:
    sp = v.world.setpoint
    n, e, d = sp.pos_ned[v.i].tolist()
    vn, ve, vd = sp.vel_ned[v.i].tolist()
    b = v.boot_ned
    return M.MAVLink_position_target_local_ned_message(
        boot_ms(v), M.MAV_FRAME_LOCAL_NED, 0b110111111000,
        n - b[0], e - b[1], d - b[2], vn, ve, vd, 0, 0, 0, v.yaw_rad, 0,
    )  # fmt: skip


def system_time(v: VehicleState) -> mavlink2.MAVLink_message:
    return M.MAVLink_system_time_message(0, boot_ms(v))


def autopilot_version(v: VehicleState) -> mavlink2.MAVLink_message:
    d = v.dialect
    return M.MAVLink_autopilot_version_message(
        d.capabilities, d.flight_sw_version, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8,
        0x1209, 0x5740, 0x5354_5542_0000 + v.sysid,
    )  # fmt: skip


BUILDERS: dict[int, Callable[[VehicleState], mavlink2.MAVLink_message | None]] = {
    M.MAVLINK_MSG_ID_HEARTBEAT: heartbeat,
    M.MAVLINK_MSG_ID_SYS_STATUS: sys_status,
    M.MAVLINK_MSG_ID_GPS_RAW_INT: gps_raw,
    M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: global_position,
    M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: local_position,
    M.MAVLINK_MSG_ID_ATTITUDE: attitude,
    M.MAVLINK_MSG_ID_VFR_HUD: vfr_hud,
    M.MAVLINK_MSG_ID_BATTERY_STATUS: battery_status,
    M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: extended_sys_state,
    M.MAVLINK_MSG_ID_HOME_POSITION: home_position,
    M.MAVLINK_MSG_ID_EKF_STATUS_REPORT: ekf_status,
    M.MAVLINK_MSG_ID_POSITION_TARGET_GLOBAL_INT: position_target_global,
    M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED: position_target_local,
    M.MAVLINK_MSG_ID_SYSTEM_TIME: system_time,
    M.MAVLINK_MSG_ID_AUTOPILOT_VERSION: autopilot_version,
}


def build(v: VehicleState, msg_id: int) -> mavlink2.MAVLink_message | None:
    builder = BUILDERS.get(msg_id)
    return None if builder is None else builder(v)
