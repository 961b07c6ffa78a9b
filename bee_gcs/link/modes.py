"""Flight modes by name: ArduCopter and PX4 numbers, and the modes the flight asks for."""

from __future__ import annotations

from bee_gcs.model import Autopilot

# ArduCopter custom_mode numbers (ArduCopter/mode.h).
ARDUCOPTER_MODES = {
    "STABILIZE": 0,
    "ACRO": 1,
    "ALT_HOLD": 2,
    "AUTO": 3,
    "GUIDED": 4,
    "LOITER": 5,
    "RTL": 6,
    "CIRCLE": 7,
    "LAND": 9,
    "DRIFT": 11,
    "SPORT": 13,
    "POSHOLD": 16,
    "BRAKE": 17,
    "SMART_RTL": 21,
}
# PX4 (main_mode, sub_mode) (px4_custom_mode.h); custom_mode = main << 16 | sub << 24.
PX4_MODES = {
    "MANUAL": (1, 0),
    "ALTCTL": (2, 0),
    "POSCTL": (3, 0),
    "AUTO.READY": (4, 1),
    "AUTO.TAKEOFF": (4, 2),
    "AUTO.LOITER": (4, 3),
    "AUTO.MISSION": (4, 4),
    "AUTO.RTL": (4, 5),
    "AUTO.LAND": (4, 6),
    "AUTO.PRECLAND": (4, 9),
    "ACRO": (5, 0),
    "OFFBOARD": (6, 0),
    "STABILIZED": (7, 0),
}
# The modes the flight asks for, by purpose, per dialect.
PLAN_MODE = {Autopilot.ARDUPILOT: "GUIDED", Autopilot.PX4: "OFFBOARD"}
RTL_MODE = {Autopilot.ARDUPILOT: "RTL", Autopilot.PX4: "AUTO.RTL"}
LAND_MODE = {Autopilot.ARDUPILOT: "LAND", Autopilot.PX4: "AUTO.LAND"}

_ARDUPILOT_NAMES = {v: k for k, v in ARDUCOPTER_MODES.items()}
_PX4_NAMES = {(main << 16) | (sub << 24): k for k, (main, sub) in PX4_MODES.items()}


def mode_name(autopilot: Autopilot, custom_mode: int) -> str:
    """A HEARTBEAT custom_mode as the autopilot's own mode name."""
    if autopilot is Autopilot.ARDUPILOT:
        return _ARDUPILOT_NAMES.get(custom_mode, f"MODE({custom_mode})")
    if autopilot is Autopilot.PX4:
        # PX4 modes without a sub mode may still carry one: match the main mode first.
        return _PX4_NAMES.get(custom_mode) or _PX4_NAMES.get(
            custom_mode & 0x00FF0000, f"MODE({custom_mode})"
        )
    return "?"


def custom_mode_of(autopilot: Autopilot, name: str) -> int:
    """The HEARTBEAT custom_mode a vehicle shows in mode `name`."""
    if autopilot is Autopilot.ARDUPILOT:
        return ARDUCOPTER_MODES[name]
    main, sub = PX4_MODES[name]
    return (main << 16) | (sub << 24)


# PX4's COM_OBL_RC_ACT: the modes it falls back to when offboard setpoints stop for
# COM_OF_LOSS_T seconds, the first it can fly (commander/failsafe/failsafe.cpp,
# fromOffboardLossActParam; framework.cpp falls from the manual modes, which need RC,
# to Hold). Terminate (6) and Disarm (7) leave no mode to fly.
PX4_OFFBOARD_LOSS_MODES: dict[int, tuple[str, ...]] = {
    0: ("POSCTL", "AUTO.LOITER"),
    1: ("ALTCTL", "AUTO.LOITER"),
    2: ("STABILIZED", "AUTO.LOITER"),
    3: ("AUTO.RTL",),
    4: ("AUTO.LAND",),
    5: ("AUTO.LOITER",),
    6: (),
    7: (),
}
