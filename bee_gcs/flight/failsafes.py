"""Who flies each vehicle, decided each tick: a pure function of its role, state and time.

The vehicle owns its mode. The GCS commands only what it planned; a mode, an
arming change or a landing it did not command belongs to the pilot or the
autopilot, and takes the vehicle out of the plan for good (the operator may
hand it back with `rejoin`). The one automatic re-entry: PX4 dropping out of
OFFBOARD right after a gap in our own setpoint stream (our fault, so ours to
mend). `judge` says what should happen on this tick; `actions.apply` does it.
No network, no clock, no tasks here (tests/flight/test_failsafes.py).
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

from bee_gcs.link.vehicle import PLAN_MODE
from bee_gcs.mission import Safety
from bee_gcs.model import Autopilot, LandedState, VehicleState
from bee_gcs.mqtt import EventKind

# Modes an autopilot picks for its own failsafes (ArduCopter FS_* / BATT_FS_*_ACT:
# RTL, SMART_RTL, LAND, BRAKE, AUTO_RTL (27); PX4 NAV_DLL_ACT, COM_OBL_RC_ACT,
# COM_LOW_BAT_ACT: Hold = AUTO.LOITER, Return, Land). Shown as "autopilot failsafe:
# MODE" whoever selected them; any other mode is a pilot's ("pilot").
AUTOPILOT_MODES = {
    Autopilot.ARDUPILOT: frozenset({"RTL", "SMART_RTL", "LAND", "BRAKE", "MODE(27)"}),
    Autopilot.PX4: frozenset({"AUTO.RTL", "AUTO.LAND", "AUTO.LOITER", "AUTO.PRECLAND"}),
}
# Of those, the ones that bring the vehicle home or down (replay counts them alike).
HOMEWARD_MODES = {
    Autopilot.ARDUPILOT: frozenset({"RTL", "SMART_RTL", "LAND", "MODE(27)"}),
    Autopilot.PX4: frozenset({"AUTO.RTL", "AUTO.LAND", "AUTO.PRECLAND"}),
}
# A gap this long in our own setpoint stream (mission seconds) may have pushed PX4
# out of OFFBOARD (COM_OF_LOSS_T is 1 s by default; PX4 wants > 2 Hz)...
LAPSE_S = 0.5
# ...if it dropped out within this long after the gap ended.
LAPSE_WINDOW_S = 5.0

# Roles in which the GCS commands the vehicle.
COMMANDED = frozenset({"ground", "takeoff", "plan", "returning"})
PILOT = "pilot"
REFUSED = "refused"  # not armed: it would not hold what it must keep to without us
FAILSAFE_PREFIX = "autopilot failsafe: "
BATTERY_NOTE = "< reserve: going home"  # in the failsafe of a vehicle sent home at its reserve


class Act(Enum):
    """What the flight does to the vehicle besides changing its role."""

    NONE = "none"
    REJOIN = "rejoin"  # back into OFFBOARD after our own stream lapsed (an action task)
    SEND_HOME = "send_home"  # RTL, confirmed (an action task)
    RELEASE = "release"  # out of our hands: no setpoint, no command, ever (until `rejoin`)


@dataclass(frozen=True)
class Orders:
    """What the GCS last told one vehicle, for telling its own changes from others'."""

    mode: str | None = None  # the mode we last commanded (None: none yet)
    armed: bool = False  # we armed it and have not disarmed it
    settling: bool = False  # a command or action of ours is under way: not shown yet
    home: bool = False  # we asked it to come home or land


@dataclass(frozen=True)
class Verdict:
    """One vehicle's failsafe on one tick: its new role, what to record, what to do."""

    role: str
    note: str
    kind: EventKind = "failsafe"
    act: Act = Act.NONE


def authority(autopilot: Autopilot, mode: str) -> str:
    """The role of a vehicle flown by someone else in `mode`."""
    if mode in AUTOPILOT_MODES.get(autopilot, frozenset()):
        return FAILSAFE_PREFIX + mode
    return PILOT


def commanded(role: str) -> bool:
    """The GCS may command a vehicle in this role (and waits for it)."""
    return role in COMMANDED


def judge(
    role: str,
    state: VehicleState,
    safety: Safety,
    *,
    orders: Orders,
    silent_s: float,
    lapse_s: float,
) -> Verdict | None:
    """The failsafe for a vehicle in `role` whose latest state is `state`, or None.

    `silent_s`: mission seconds since it was last heard, less the time the GCS itself
    stalled; `lapse_s`: the longest gap in our own setpoint stream to it that ended
    within the last LAPSE_WINDOW_S (0: none).
    """
    if role == "lost":
        return None if silent_s > safety.link_lost_s else _heard_again(state, orders)
    if not commanded(role):
        return _released(role, state)
    if silent_s > safety.link_lost_s:
        return Verdict(
            "lost", f"link lost (silent {silent_s:.1f} s): out of the plan", "vehicle_lost"
        )
    if role == "ground":
        if state.armed and not orders.armed and not orders.settling:
            return _out(state, "armed by someone else")
        return None
    if orders.settling:
        return None
    if orders.armed and not state.armed:
        if orders.home:
            return Verdict("down", "", act=Act.RELEASE)  # home, as we asked
        return Verdict("down", f"disarmed, not by the GCS ({state.mode})", act=Act.RELEASE)
    if orders.mode is not None and state.mode != orders.mode:
        homeward = HOMEWARD_MODES.get(state.autopilot, frozenset())
        if orders.home and state.mode in homeward:
            return None  # RTL ending in LAND: still the way home we asked for
        if _our_lapse(state, orders, lapse_s):
            return Verdict(
                role,
                f"left OFFBOARD for {state.mode} {lapse_s:.1f} s after a gap in our own "
                "setpoint stream: back into OFFBOARD",
                act=Act.REJOIN,
            )
        return _out(state, f"{state.mode}, not commanded by the GCS")
    if (
        role == "plan"
        and state.armed
        and state.landed
        in (
            LandedState.LANDING,
            LandedState.ON_GROUND,
        )
    ):
        return _out(state, f"landing, not asked by the GCS ({state.mode})")
    if (
        role == "plan"
        and state.battery_pct is not None
        and state.battery_pct < safety.reserve_battery_pct
    ):
        return Verdict(
            "returning",
            f"battery {state.battery_pct:.0f}% {BATTERY_NOTE}",
            act=Act.SEND_HOME,
        )
    return None


def _our_lapse(state: VehicleState, orders: Orders, lapse_s: float) -> bool:
    return (
        state.autopilot is Autopilot.PX4
        and orders.mode == PLAN_MODE[Autopilot.PX4]
        and lapse_s >= LAPSE_S
    )


def _out(state: VehicleState, why: str) -> Verdict:
    role = "down" if state.on_ground and not state.armed else authority(state.autopilot, state.mode)
    return Verdict(
        role,
        f"{why}: out of the plan for good, never commanded again (operator: rejoin)",
        act=Act.RELEASE,
    )


def _heard_again(state: VehicleState, orders: Orders) -> Verdict:
    if state.on_ground and not state.armed:
        return Verdict("down", "link back, on the ground", act=Act.RELEASE)
    if state.armed and state.mode == orders.mode:
        back = "returning" if orders.home else "plan"
        return Verdict(back, f"link back, still in {state.mode}: {back}", "vehicle_rejoined")
    return _out(state, f"link back in {state.mode}, not commanded by the GCS")


def _released(role: str, state: VehicleState) -> Verdict | None:
    """A vehicle out of our hands: only its role string follows what it does."""
    if role in ("quarantined", REFUSED):
        return None
    now = "down" if state.on_ground and not state.armed else authority(state.autopilot, state.mode)
    if now == role:
        return None
    return Verdict(now, f"now {now} ({state.mode})", act=Act.RELEASE)
