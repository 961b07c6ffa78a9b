"""The two autopilot dialects as data: modes, parameters, streams, command results.

Everything that differs between ArduCopter 4.x and PX4 lives in these tables; the
behaviour in vehicle.py reads them and never branches on the autopilot's name.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from sitl_stub.dialect import Action, Behaviour, Dialect, ModeSpec, Tunables
from sitl_stub.param_tables import ARDU_PARAMS, PX4_PARAMS


def _px4_mode(main: int, sub: int = 0) -> int:
    return (main << 16) | (sub << 24)


_H = Behaviour.HOLD
# The manual modes hold position, as if the sticks were centred.
_ARDU_MODES = (
    ModeSpec("STABILIZE", 0, _H, armable=True, needs_position=False),
    ModeSpec("ALT_HOLD", 2, _H, armable=True, needs_position=False),
    ModeSpec("GUIDED", 4, Behaviour.GUIDED, armable=True, needs_position=True),
    ModeSpec("LOITER", 5, _H, armable=True, needs_position=True),
    ModeSpec("RTL", 6, Behaviour.RTL, armable=False, needs_position=True),
    ModeSpec("LAND", 9, Behaviour.LAND, armable=False, needs_position=False),
    ModeSpec("POSHOLD", 16, _H, armable=True, needs_position=True),
    ModeSpec("BRAKE", 17, _H, armable=False, needs_position=True),
    ModeSpec("SMART_RTL", 21, Behaviour.RTL, armable=False, needs_position=True, retraces=True),
)

_PX4_MODES = (
    # The manual modes need an RC link (an RC pilot, see faults.py); without one PX4
    # refuses to arm in them. With centred sticks they hold position.
    ModeSpec("MANUAL", _px4_mode(1), _H, False, False, needs_rc=True, title="Manual"),
    ModeSpec("ALTCTL", _px4_mode(2), _H, False, False, needs_rc=True, title="Altitude"),
    ModeSpec("POSCTL", _px4_mode(3), _H, False, True, needs_rc=True, title="Position"),
    ModeSpec("STABILIZED", _px4_mode(7), _H, False, False, needs_rc=True, title="Stabilized"),
    ModeSpec("AUTO.TAKEOFF", _px4_mode(4, 2), Behaviour.TAKEOFF, True, True, title="Takeoff"),
    ModeSpec("AUTO.LOITER", _px4_mode(4, 3), _H, True, True, title="Hold"),
    ModeSpec("AUTO.RTL", _px4_mode(4, 5), Behaviour.RTL, False, True, title="Return"),
    ModeSpec("AUTO.LAND", _px4_mode(4, 6), Behaviour.LAND, False, False, title="Land"),
    ModeSpec("OFFBOARD", _px4_mode(6), Behaviour.GUIDED, True, True, title="Offboard"),
)

M = mavlink2
# ArduPilot streams nothing but HEARTBEAT until a GCS sets rates (SRn_* default 0 on SITL
# links other than the first; we take the strict reading for every link).
_ARDU_STREAMS: dict[int, float] = {}
# PX4's "normal" mavlink mode, rounded.
_PX4_STREAMS = {
    M.MAVLINK_MSG_ID_SYS_STATUS: 1.0,
    M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 1.0,
    M.MAVLINK_MSG_ID_BATTERY_STATUS: 0.5,
    M.MAVLINK_MSG_ID_GPS_RAW_INT: 1.0,
    M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 5.0,
    M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 5.0,
    M.MAVLINK_MSG_ID_ATTITUDE: 5.0,
    M.MAVLINK_MSG_ID_VFR_HUD: 4.0,
    M.MAVLINK_MSG_ID_HOME_POSITION: 0.5,
    M.MAVLINK_MSG_ID_SYSTEM_TIME: 0.5,
}


# ArduCopter's FS_GCS_ENABLE, BATT_FS_LOW_ACT and BATT_FS_CRT_ACT, FENCE_ACTION values
# (ArduCopter/Parameters.cpp, AP_BattMonitor_Params.cpp, AC_Fence.cpp). There are no
# missions, so "Auto DO_LAND_START or RTL" is RTL; Terminate is not simulated: it lands.
_RTL: Action = ("RTL",)
_LAND: Action = ("LAND",)
_SMART_RTL: Action = ("SMART_RTL", "RTL")
_SMART_LAND: Action = ("SMART_RTL", "LAND")
_BRAKE: Action = ("BRAKE", "LAND")
_ARDU_FS_GCS: dict[int, Action] = {
    0: (),
    1: _RTL,
    2: _RTL,
    3: _SMART_RTL,
    4: _SMART_LAND,
    5: _LAND,
    6: _RTL,
    7: _BRAKE,
}
# The battery values are the GCS ones but for 1, which is LAND.
_ARDU_FS_BATT: dict[int, Action] = {**_ARDU_FS_GCS, 1: _LAND}
# FENCE_TYPE bits (AC_Fence.h): the altitude ceiling, the circle about home, the polygons.
_FENCE_ALT_MAX, _FENCE_CIRCLE, _FENCE_POLYGON = 1, 2, 4
_ARDU_FENCE: dict[int, Action] = {
    0: (),
    1: _RTL,
    2: _LAND,
    3: _SMART_RTL,
    4: _BRAKE,
    5: _SMART_LAND,
}
# PX4's NAV_DLL_ACT, COM_OBL_RC_ACT, GF_ACTION and COM_LOW_BAT_ACT values
# (commander/failsafe/failsafe.cpp). The manual modes need RC; without it the vehicle
# takes Hold instead. Terminate and Disarm are not simulated: they land.
_HOLD: Action = ("AUTO.LOITER",)
_RETURN: Action = ("AUTO.RTL",)
_PX4_LAND: Action = ("AUTO.LAND",)
_PX4_DLL: dict[int, Action] = {
    0: (),
    1: _HOLD,
    2: _RETURN,
    3: _PX4_LAND,
    5: _PX4_LAND,
    6: _PX4_LAND,
}
_PX4_OBL: dict[int, Action] = {
    0: ("POSCTL", "AUTO.LOITER"),
    1: ("ALTCTL", "AUTO.LOITER"),
    2: ("STABILIZED", "AUTO.LOITER"),
    3: _RETURN,
    4: _PX4_LAND,
    5: _HOLD,
    6: _PX4_LAND,
    7: _PX4_LAND,
}
_PX4_GF: dict[int, Action] = {0: (), 1: (), 2: _HOLD, 3: _RETURN, 4: _PX4_LAND, 5: _PX4_LAND}
# COM_LOW_BAT_ACT: the action at the critical level, and at the emergency level.
_PX4_BATT_CRITICAL: dict[int, Action] = {0: (), 1: _RETURN, 2: _PX4_LAND, 3: _RETURN}
_PX4_BATT_EMERGENCY: dict[int, Action] = {0: (), 1: _RETURN, 2: _PX4_LAND, 3: _PX4_LAND}


def _ardupilot_tunables(p: Mapping[str, float]) -> Tunables:
    fence_type = int(p["FENCE_TYPE"])
    capacity = max(p["BATT_CAPACITY"], 1.0)
    wpnav = p["WPNAV_SPEED"] / 100.0
    return Tunables(
        gcs_timeout_s=p["FS_GCS_TIMEOUT"],
        gcs_action=_ARDU_FS_GCS.get(int(p["FS_GCS_ENABLE"]), _LAND),
        battery_low_pct=100.0 * p["BATT_LOW_MAH"] / capacity,
        battery_low_action=_ARDU_FS_BATT.get(int(p["BATT_FS_LOW_ACT"]), ()),
        battery_critical_pct=100.0 * p["BATT_CRT_MAH"] / capacity,
        battery_critical_action=_ARDU_FS_BATT.get(int(p["BATT_FS_CRT_ACT"]), ()),
        battery_capacity_mah=capacity,
        fence_enabled=p["FENCE_ENABLE"] != 0,
        fence_polygons=fence_type & _FENCE_POLYGON != 0,
        fence_radius_m=p["FENCE_RADIUS"] if fence_type & _FENCE_CIRCLE else math.inf,
        fence_alt_max_m=p["FENCE_ALT_MAX"] if fence_type & _FENCE_ALT_MAX else math.inf,
        fence_action=_ARDU_FENCE.get(int(p["FENCE_ACTION"]), _RTL),
        rtl_alt_m=p["RTL_ALT"] / 100.0,
        rtl_to_rally=True,
        rtl_rally_or_home=p["RALLY_INCL_HOME"] != 0,
        rtl_descend_alt_m=0.0,
        rtl_loiter_s=p["RTL_LOIT_TIME"] / 1000.0,
        rtl_speed_m_s=(p["RTL_SPEED"] / 100.0) or wpnav,
        cruise_speed_m_s=wpnav,
        max_speed_m_s=max(wpnav, 12.0),
        climb_m_s=p["WPNAV_SPEED_UP"] / 100.0,
        descent_m_s=p["WPNAV_SPEED_DN"] / 100.0,
        land_speed_m_s=p["LAND_SPEED"] / 100.0,
        land_slow_below_m=p["LAND_ALT_LOW"] / 100.0,
        takeoff_alt_m=p["PILOT_TKOFF_ALT"] / 100.0 or 2.5,
        disarm_preflight_s=p["DISARM_DELAY"] or math.inf,
        disarm_after_land_s=p["DISARM_DELAY"] or math.inf,
        disarm_when_land_mode_completes=True,
        offboard_loss_s=math.inf,
        offboard_loss_action=(),
        velocity_setpoint_timeout_s=p["GUID_TIMEOUT"],
    )


def _px4_tunables(p: Mapping[str, float]) -> Tunables:
    low_act = int(p["COM_LOW_BAT_ACT"])
    return Tunables(
        gcs_timeout_s=p["COM_DL_LOSS_T"],
        gcs_action=_PX4_DLL.get(int(p["NAV_DLL_ACT"]), ()),
        # PX4 only warns at BAT_LOW_THR; its actions start at the critical level.
        battery_low_pct=100.0 * p["BAT_CRIT_THR"],
        battery_low_action=_PX4_BATT_CRITICAL.get(low_act, ()),
        battery_critical_pct=100.0 * p["BAT_EMERGEN_THR"],
        battery_critical_action=_PX4_BATT_EMERGENCY.get(low_act, ()),
        battery_capacity_mah=max(p["BAT1_CAPACITY"], 1.0),
        fence_enabled=p["GF_MAX_HOR_DIST"] > 0 or p["GF_MAX_VER_DIST"] > 0,
        fence_polygons=True,  # a fence uploaded is a fence checked, no parameter needed
        fence_radius_m=p["GF_MAX_HOR_DIST"] or math.inf,
        fence_alt_max_m=p["GF_MAX_VER_DIST"] or math.inf,
        fence_action=_PX4_GF.get(int(p["GF_ACTION"]), ()),
        rtl_alt_m=p["RTL_RETURN_ALT"],
        # RTL_TYPE 0 (its default, the only one simulated): the closest of home and
        # the rally points.
        rtl_to_rally=True,
        rtl_rally_or_home=True,
        rtl_descend_alt_m=p["RTL_DESCEND_ALT"],
        rtl_loiter_s=0.0,
        rtl_speed_m_s=p["MPC_XY_CRUISE"],
        cruise_speed_m_s=p["MPC_XY_CRUISE"],
        max_speed_m_s=p["MPC_XY_VEL_MAX"],
        climb_m_s=p["MPC_Z_VEL_MAX_UP"],
        descent_m_s=p["MPC_Z_VEL_MAX_DN"],
        land_speed_m_s=p["MPC_LAND_SPEED"],
        land_slow_below_m=p["MPC_LAND_ALT1"],
        takeoff_alt_m=p["MIS_TAKEOFF_ALT"],
        disarm_preflight_s=p["COM_DISARM_PRFLT"] if p["COM_DISARM_PRFLT"] > 0 else math.inf,
        disarm_after_land_s=p["COM_DISARM_LAND"] if p["COM_DISARM_LAND"] > 0 else math.inf,
        disarm_when_land_mode_completes=False,
        offboard_loss_s=p["COM_OF_LOSS_T"],
        offboard_loss_action=_PX4_OBL.get(int(p["COM_OBL_RC_ACT"]), _PX4_OBL[0]),
        velocity_setpoint_timeout_s=math.inf,
    )


def _version(major: int, minor: int, patch: int) -> int:
    official: int = M.FIRMWARE_VERSION_TYPE_OFFICIAL
    return (major << 24) | (minor << 16) | (patch << 8) | official


_COMMON_CAPS = (
    M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    | M.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
    | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
    | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
    # The mission protocol with MISSION_ITEM_INT, for geofence and rally plans (both
    # real autopilots say so; MAVSDK will not transfer a plan without MISSION_INT).
    | M.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    | M.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
    | M.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY
)

ARDUPILOT = Dialect(
    name="ardupilot",
    autopilot=M.MAV_AUTOPILOT_ARDUPILOTMEGA,
    modes=_ARDU_MODES,
    boot_mode="STABILIZE",
    hold_mode="LOITER",
    pilot_mode="LOITER",
    rtl_mode="RTL",
    land_mode="LAND",
    takeoff_mode=None,
    takeoff_needs_armed=True,
    takeoff_alt_is_amsl=False,
    takeoff_modes=("GUIDED", "LOITER", "POSHOLD", "ALT_HOLD"),
    guided_needs_stream=False,
    setpoints_only_in_guided=True,
    default_streams_hz=_ARDU_STREAMS,
    refused=M.MAV_RESULT_FAILED,
    unknown_mode=M.MAV_RESULT_FAILED,
    set_mode_ack_command=M.MAVLINK_MSG_ID_SET_MODE,
    params=ARDU_PARAMS,
    params_bytewise=False,
    tunables=_ardupilot_tunables,
    sysid_param="SYSID_THISMAV",
    fence_enable_param="FENCE_ENABLE",
    sends_ekf_status=True,
    gcs_sysid_param="SYSID_MYGCS",
    # ArduCopter's Mode::set_speed_xy_cms: only AUTO, GUIDED and RTL have one (measured:
    # FAILED in LAND on the real SITL).
    speed_modes=("GUIDED", "RTL"),
    motor_channels=(1, 2, 3, 4),
    set_servo=True,
    flight_sw_version=_version(4, 5, 7),
    capabilities=_COMMON_CAPS | M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST,
    prearm_prefix="PreArm: ",
    failsafe_suffix="",
    text={
        "no_fix": "Need 3D Fix",
        "no_ekf": "EKF3 waiting for GPS config data",
        "not_armable": "Mode not armable",
        "no_stream": "",
        "battery": "Battery critical",
        "in_air": "Disarm: vehicle is flying",
        "armed": "Arming motors",
        "disarmed": "Disarming motors",
        "ekf_ok": "EKF3 IMU0 is using GPS",
        "gps_ok": "GPS 1: detected as u-blox at 230400 baud",
        "gcs": "GCS Failsafe",
        "battery_low": "Battery 1 is low",
        "battery_critical": "Battery 1 is critical",
        "fence": "Fence breached",
        "offboard_lost": "",
        "landed": "Land complete",
        "takeoff": "Takeoff complete",
        "crash": "Crash: Disarming",
    },
)

PX4 = Dialect(
    name="px4",
    autopilot=M.MAV_AUTOPILOT_PX4,
    modes=_PX4_MODES,
    boot_mode="AUTO.LOITER",
    hold_mode="AUTO.LOITER",
    pilot_mode="POSCTL",
    rtl_mode="AUTO.RTL",
    land_mode="AUTO.LAND",
    takeoff_mode="AUTO.TAKEOFF",
    takeoff_needs_armed=False,
    takeoff_alt_is_amsl=True,
    takeoff_modes=tuple(m.name for m in _PX4_MODES),
    guided_needs_stream=True,
    setpoints_only_in_guided=False,
    default_streams_hz=_PX4_STREAMS,
    refused=M.MAV_RESULT_TEMPORARILY_REJECTED,
    unknown_mode=M.MAV_RESULT_DENIED,
    set_mode_ack_command=M.MAV_CMD_DO_SET_MODE,
    params=PX4_PARAMS,
    params_bytewise=True,
    tunables=_px4_tunables,
    sysid_param="MAV_SYS_ID",
    fence_enable_param=None,
    sends_ekf_status=False,
    gcs_sysid_param=None,
    speed_modes=None,
    motor_channels=(),
    set_servo=False,
    flight_sw_version=_version(1, 14, 3),
    capabilities=_COMMON_CAPS | M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE,
    prearm_prefix="PreArm: ",
    failsafe_suffix=", switching to {mode}",
    text={
        "no_fix": "GPS fix too low",
        "no_ekf": "Global position required",
        "not_armable": "Arming not allowed in this mode",
        "no_stream": "Offboard setpoints not streaming",
        "battery": "Battery critical",
        "in_air": "Disarming denied: not landed",
        "armed": "Armed by external command",
        "disarmed": "Disarmed by external command",
        "ekf_ok": "Global position valid",
        "gps_ok": "GPS fix 3D",
        "gcs": "Failsafe: no GCS connection",
        "battery_low": "Failsafe: battery critical",
        "battery_critical": "Failsafe: battery emergency",
        "fence": "Failsafe: geofence breached",
        "offboard_lost": "Failsafe: offboard lost",
        "landed": "Landing detected",
        "takeoff": "Takeoff complete",
        "crash": "Failure detector: crash",
    },
)

# ArduPilot master since 2025 (4.7-dev, measured on the real SITL: docs/FLY.md): the
# MAVLink ids moved into the MAV_ group (GCS_MAVLink/GCS.cpp), SYSID_THISMAV to
# MAV_SYSID and SYSID_MYGCS to MAV_GCS_SYSID, same types; the old names answer nothing.
_RENAMED_47 = {"SYSID_THISMAV": "MAV_SYSID", "SYSID_MYGCS": "MAV_GCS_SYSID"}
ARDUPILOT_47 = dataclasses.replace(
    ARDUPILOT,
    name="ardupilot-4.7",
    params=tuple(dataclasses.replace(p, name=_RENAMED_47.get(p.name, p.name)) for p in ARDU_PARAMS),
    sysid_param="MAV_SYSID",
    gcs_sysid_param="MAV_GCS_SYSID",
    flight_sw_version=_version(4, 7, 0),
)

DIALECTS = {d.name: d for d in (ARDUPILOT, ARDUPILOT_47, PX4)}
