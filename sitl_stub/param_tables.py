"""The two autopilots' parameters as the stub holds them at boot: names, defaults, types.

The real autopilots' defaults (measured on the real SITLs where docs/FLY.md says so),
each with the MAV_PARAM_TYPE it is sent as.
"""

from __future__ import annotations

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from sitl_stub.dialect import ParamSpec

_INT8 = mavlink2.MAV_PARAM_TYPE_INT8
_INT16 = mavlink2.MAV_PARAM_TYPE_INT16
_INT32 = mavlink2.MAV_PARAM_TYPE_INT32
_REAL32 = mavlink2.MAV_PARAM_TYPE_REAL32

# Real ArduCopter defaults, except BATT_LOW_MAH and BATT_CRT_MAH (0, off, on a real
# vehicle, whose low-voltage trigger the stub's battery lacks): the levels at which the
# stub's battery failsafes trigger. Their actions default to none, as on a real one.
ARDU_PARAMS = (
    ParamSpec("SYSID_THISMAV", 1, _INT16),
    ParamSpec("SYSID_MYGCS", 255, _INT16),
    ParamSpec("ARMING_CHECK", 1, _INT32),
    ParamSpec("FS_GCS_ENABLE", 0, _INT8),
    ParamSpec("FS_GCS_TIMEOUT", 5, _REAL32),
    ParamSpec("BATT_CAPACITY", 5000, _INT32),
    ParamSpec("BATT_LOW_MAH", 1000, _REAL32),
    ParamSpec("BATT_CRT_MAH", 500, _REAL32),
    ParamSpec("BATT_FS_LOW_ACT", 0, _INT8),
    ParamSpec("BATT_FS_CRT_ACT", 0, _INT8),
    ParamSpec("RTL_ALT", 1500, _INT32),
    ParamSpec("RTL_SPEED", 0, _INT16),
    ParamSpec("RTL_LOIT_TIME", 5000, _INT32),
    ParamSpec("WPNAV_SPEED", 1000, _REAL32),
    ParamSpec("WPNAV_SPEED_UP", 250, _REAL32),
    ParamSpec("WPNAV_SPEED_DN", 150, _REAL32),
    ParamSpec("LAND_SPEED", 50, _INT16),
    ParamSpec("LAND_ALT_LOW", 1000, _INT16),
    ParamSpec("PILOT_TKOFF_ALT", 0, _REAL32),
    ParamSpec("DISARM_DELAY", 10, _INT8),
    ParamSpec("FENCE_ENABLE", 0, _INT8),
    ParamSpec("FENCE_TYPE", 7, _INT8),
    ParamSpec("FENCE_ACTION", 1, _INT8),
    ParamSpec("FENCE_RADIUS", 300, _REAL32),
    ParamSpec("FENCE_ALT_MAX", 100, _REAL32),
    ParamSpec("GUID_TIMEOUT", 3, _REAL32),
    ParamSpec("RALLY_INCL_HOME", 1, _INT8),
)

# Real PX4 defaults.
PX4_PARAMS = (
    ParamSpec("MAV_SYS_ID", 1, _INT32),
    ParamSpec("MIS_TAKEOFF_ALT", 2.5, _REAL32),
    ParamSpec("NAV_DLL_ACT", 0, _INT32),
    ParamSpec("COM_DL_LOSS_T", 10, _INT32),
    ParamSpec("COM_OF_LOSS_T", 1.0, _REAL32),
    ParamSpec("COM_OBL_RC_ACT", 0, _INT32),
    ParamSpec("COM_DISARM_LAND", 2.0, _REAL32),
    ParamSpec("COM_DISARM_PRFLT", 10.0, _REAL32),
    ParamSpec("COM_LOW_BAT_ACT", 0, _INT32),
    ParamSpec("BAT_LOW_THR", 0.15, _REAL32),
    ParamSpec("BAT_CRIT_THR", 0.07, _REAL32),
    ParamSpec("BAT_EMERGEN_THR", 0.05, _REAL32),
    ParamSpec("BAT1_CAPACITY", 5000, _REAL32),
    ParamSpec("RTL_RETURN_ALT", 30, _REAL32),  # rc.mc_defaults' for multicopters (param: 60)
    ParamSpec("RTL_DESCEND_ALT", 30, _REAL32),
    ParamSpec("MPC_XY_CRUISE", 5, _REAL32),
    ParamSpec("MPC_XY_VEL_MAX", 12, _REAL32),
    ParamSpec("MPC_Z_VEL_MAX_UP", 3, _REAL32),
    ParamSpec("MPC_Z_VEL_MAX_DN", 1.5, _REAL32),
    ParamSpec("MPC_LAND_SPEED", 0.7, _REAL32),
    ParamSpec("MPC_LAND_ALT1", 10, _REAL32),
    ParamSpec("GF_ACTION", 2, _INT32),
    ParamSpec("NAV_RCL_ACT", 2, _INT32),  # held, not acted on: the stub's RC never fails
    ParamSpec("COM_RC_IN_MODE", 3, _INT32),
    ParamSpec("GF_MAX_HOR_DIST", 0, _REAL32),
    ParamSpec("GF_MAX_VER_DIST", 0, _REAL32),
)
