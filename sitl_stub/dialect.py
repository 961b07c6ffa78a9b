"""What an autopilot dialect is: its modes, parameters, failsafe actions and tunables, as types.

The two dialects themselves (ArduCopter 4.x and PX4) are data in `autopilots.py`; the
vehicle's behaviour reads these types and never branches on an autopilot's name.
"""

from __future__ import annotations

import enum
from collections.abc import Callable, Mapping
from dataclasses import dataclass


class Behaviour(enum.Enum):
    """What a flight mode makes the vehicle do."""

    HOLD = "hold"  # hold a point (stop where it is, or where DO_REPOSITION says)
    GUIDED = "guided"  # follow SET_POSITION_TARGET_* setpoints
    TAKEOFF = "takeoff"  # climb to the takeoff altitude, then hold
    RTL = "rtl"  # climb, fly home, land
    LAND = "land"  # descend where it is


@dataclass(frozen=True)
class ModeSpec:
    name: str
    custom_mode: int
    behaviour: Behaviour
    armable: bool
    needs_position: bool
    needs_rc: bool = False  # PX4's manual modes: only with an RC link
    retraces: bool = False  # ArduCopter's SMART_RTL: home along the path it flew
    title: str = ""  # what the autopilot calls it in STATUSTEXT (default: name)

    @property
    def said(self) -> str:
        return self.title or self.name


# A failsafe action: the modes to try in turn (the first the vehicle accepts wins; LAND
# is the last resort). Empty: no action, a warning only.
Action = tuple[str, ...]


@dataclass(frozen=True)
class ParamSpec:
    name: str
    default: float
    mav_type: int  # MAV_PARAM_TYPE_*


@dataclass(frozen=True)
class Tunables:
    """The dialect's parameters translated into one vocabulary (SI units, actions)."""

    gcs_timeout_s: float
    gcs_action: Action
    battery_low_pct: float
    battery_low_action: Action
    battery_critical_pct: float
    battery_critical_action: Action
    battery_capacity_mah: float
    fence_enabled: bool
    fence_polygons: bool  # the mission protocol's fence shapes count (ArduPilot FENCE_TYPE 4)
    fence_radius_m: float
    fence_alt_max_m: float
    fence_action: Action
    rtl_alt_m: float
    rtl_to_rally: bool  # RTL goes to the nearest rally point if there is one
    rtl_rally_or_home: bool  # ...or home, if that is nearer (ArduPilot RALLY_INCL_HOME)
    rtl_descend_alt_m: float  # PX4 descends to this before landing; ArduPilot loiters
    rtl_loiter_s: float
    rtl_speed_m_s: float
    cruise_speed_m_s: float
    max_speed_m_s: float
    climb_m_s: float
    descent_m_s: float
    land_speed_m_s: float
    land_slow_below_m: float
    takeoff_alt_m: float
    disarm_preflight_s: float
    disarm_after_land_s: float
    disarm_when_land_mode_completes: bool
    offboard_loss_s: float
    offboard_loss_action: Action
    velocity_setpoint_timeout_s: float


@dataclass(frozen=True)
class Dialect:
    name: str
    autopilot: int  # MAV_AUTOPILOT_*
    modes: tuple[ModeSpec, ...]
    boot_mode: str
    hold_mode: str
    pilot_mode: str  # what an RC pilot who takes over switches to
    rtl_mode: str
    land_mode: str
    takeoff_mode: str | None  # None: NAV_TAKEOFF climbs in the current mode (ArduCopter)
    takeoff_needs_armed: bool
    takeoff_alt_is_amsl: bool  # PX4 reads NAV_TAKEOFF param7 as AMSL
    takeoff_modes: tuple[str, ...]  # modes in which NAV_TAKEOFF is accepted
    guided_needs_stream: bool  # PX4: OFFBOARD only while setpoints stream
    setpoints_only_in_guided: bool  # ArduPilot ignores setpoints outside GUIDED
    default_streams_hz: Mapping[int, float]  # per link, from boot
    refused: int  # MAV_RESULT for "not now" (arming, mode change, takeoff)
    unknown_mode: int  # MAV_RESULT for a mode that does not exist
    set_mode_ack_command: int  # command field of the ACK answering a SET_MODE message
    params: tuple[ParamSpec, ...]
    params_bytewise: bool  # PX4 sends int params as their bytes in the float field
    tunables: Callable[[Mapping[str, float]], Tunables]
    sysid_param: str
    fence_enable_param: str | None  # what MAV_CMD_DO_FENCE_ENABLE switches
    sends_ekf_status: bool
    gcs_sysid_param: str | None  # ArduPilot: only this sysid's heartbeats hold off FS_GCS
    # The modes that take a MAV_CMD_DO_CHANGE_SPEED (others: FAILED, a speed <= 0:
    # DENIED); None: PX4 acknowledges it in any mode.
    speed_modes: tuple[str, ...] | None
    # Servo outputs a DO_SET_SERVO may not move (ArduCopter: a quad's motors, FAILED
    # with "ServoRelayEvent: Channel N is already in use").
    motor_channels: tuple[int, ...]
    # PX4 (measured, v1.16-dev) answers MAV_CMD_DO_SET_SERVO UNSUPPORTED: its outputs
    # take DO_SET_ACTUATOR; ArduPilot sets the servo.
    set_servo: bool
    flight_sw_version: int
    capabilities: int
    prearm_prefix: str
    text: Mapping[str, str]  # event -> STATUSTEXT
    failsafe_suffix: str  # appended to a failsafe's text, with the mode it chose


def mode_by_name(dialect: Dialect, name: str) -> ModeSpec:
    for mode in dialect.modes:
        if mode.name == name:
            return mode
    raise KeyError(name)


def mode_by_custom(dialect: Dialect, custom_mode: int) -> ModeSpec | None:
    for mode in dialect.modes:
        if mode.custom_mode == custom_mode:
            return mode
    return None
