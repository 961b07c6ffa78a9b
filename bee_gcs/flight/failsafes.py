"""Who flies each vehicle, decided each tick: a pure function of its role, state and time.

The vehicle owns its mode. The GCS commands only what it planned; a mode, an
arming change or a landing it did not command belongs to the pilot or the
autopilot, and takes the vehicle out of the plan for good (the operator may
hand it back with `rejoin`). The one automatic re-entry: PX4 in the very mode it
falls back to on offboard loss (COM_OBL_RC_ACT, read from it at preflight) after
a gap in our own setpoint stream at least its COM_OF_LOSS_T long (our fault, so
ours to mend); never from Return or Land, never from a mode anyone else chose.
`judge` says what should happen on this tick; `actions.apply` does it. No
network, no clock, no tasks here (tests/flight/test_failsafes.py).
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

from bee_gcs.link.modes import PLAN_MODE, PX4_OFFBOARD_LOSS_MODES
from bee_gcs.mission import Safety
from bee_gcs.model import Autopilot, EventKind, LandedState, VehicleState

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
# PX4 shows its fallback within this long after a gap of ours ended (it drops out while
# the gap goes on; a HEARTBEAT at 1 Hz, one lost, a slow link), counted to the HEARTBEAT
# first showing it: later, it is not our gap's doing (a pilot's Position 4 s after a
# gap on a loaded GCS was once taken back into OFFBOARD).
LAPSE_WINDOW_S = 3.0

BATTERY_NOTE = "< reserve: going home"  # in the failsafe of a vehicle sent home at its reserve


class Authority(Enum):
    """Whose a vehicle is, which decides what the GCS may send it."""

    OURS = "ours"  # commanded: setpoints, commands, waited for
    SILENT = "silent"  # ours, but not heard: only a blind RTL at the end may reach it
    THEIRS = "theirs"  # a pilot's, its autopilot's, down, quarantined, refused: heartbeats only


class Role(Enum):
    """Each vehicle's part in the flight; `label` is what the table, MQTT and metrics say."""

    GROUND = ("ground", Authority.OURS)
    TAKEOFF = ("takeoff", Authority.OURS)
    PLAN = ("plan", Authority.OURS)
    RETURNING = ("returning", Authority.OURS)  # home or down as we asked (battery, the end)
    HOME = ("home", Authority.OURS)  # home or down as the operator asked for it alone
    LOST = ("lost", Authority.SILENT)
    PILOT = ("pilot", Authority.THEIRS)
    FAILSAFE = ("autopilot failsafe", Authority.THEIRS)  # labelled with the mode it chose
    QUARANTINED = ("quarantined", Authority.THEIRS)
    REFUSED = (
        "refused",
        Authority.THEIRS,
    )  # not armed: it would not hold what it must keep to without us
    DOWN = ("down", Authority.THEIRS)

    def __init__(self, label: str, authority: Authority) -> None:
        self.label = label
        self.authority = authority


# The authority table, derived from the roles: the GCS commands (and waits for) these.
COMMANDED = frozenset(r for r in Role if r.authority is Authority.OURS)


def label(role: Role, mode: str = "") -> str:
    """The role as published: "autopilot failsafe: MODE" names the mode it chose."""
    return f"{role.label}: {mode}" if role is Role.FAILSAFE else role.label


class Act(Enum):
    """What the flight does to the vehicle besides changing its role."""

    NONE = "none"
    REJOIN = "rejoin"  # back into OFFBOARD after our own stream lapsed (an action task)
    SEND_HOME = "send_home"  # RTL, confirmed (an action task)
    RELEASE = "release"  # out of our hands: no setpoint, no command, ever (until `rejoin`)


@dataclass(frozen=True)
class OffboardLoss:
    """What a PX4 does when our setpoints stop (read from it at preflight).

    After `after_s` (COM_OF_LOSS_T) without one it flies one of `modes`
    (COM_OBL_RC_ACT): the only modes it may be taken back into OFFBOARD from.
    """

    after_s: float
    modes: frozenset[str]


def px4_offboard_loss(action: int, after_s: float) -> OffboardLoss:
    """COM_OBL_RC_ACT and COM_OF_LOSS_T as the fallback we may mend.

    Never Return or Land: those are its other failsafes' modes too (battery, data
    link), and a vehicle on its way home or down is not pulled back. PX4 reads an
    unknown action as Position.
    """
    modes = PX4_OFFBOARD_LOSS_MODES.get(action, PX4_OFFBOARD_LOSS_MODES[0])
    return OffboardLoss(after_s, frozenset(modes) - HOMEWARD_MODES[Autopilot.PX4])


@dataclass(frozen=True)
class Orders:
    """What the GCS last told one vehicle, for telling its own changes from others'."""

    mode: str | None = None  # the mode we last commanded (None: none yet)
    armed: bool = False  # we armed it and have not disarmed it
    settling: bool = False  # a command or action of ours is under way: not shown yet
    # While settling, the modes our commands under way may show (the one it was in,
    # the one asked for): any other is someone else's at once.
    expected: frozenset[str] = frozenset()
    home: bool = False  # we asked it to come home or land


@dataclass(frozen=True)
class Verdict:
    """One vehicle's failsafe on one tick: its new role, what to record, what to do."""

    role: Role
    note: str
    kind: EventKind = "failsafe"
    act: Act = Act.NONE
    mode: str = ""  # with Role.FAILSAFE: the mode its autopilot chose


def authority(autopilot: Autopilot, mode: str) -> Role:
    """The role of a vehicle flown by someone else in `mode`."""
    if mode in AUTOPILOT_MODES.get(autopilot, frozenset()):
        return Role.FAILSAFE
    return Role.PILOT


def commanded(role: Role) -> bool:
    """The GCS may command a vehicle in this role (and waits for it)."""
    return role in COMMANDED


def judge(
    role: Role,
    state: VehicleState,
    safety: Safety,
    *,
    orders: Orders,
    silent_s: float,
    lapse_s: float,
    role_mode: str = "",
    offboard_loss: OffboardLoss | None = None,
) -> Verdict | None:
    """The failsafe for a vehicle in `role` whose latest state is `state`, or None.

    `silent_s`: mission seconds since it was last heard, less the time the GCS itself
    stalled; `lapse_s`: the longest gap in our own setpoint stream to it going on, or
    ended within LAPSE_WINDOW_S, when its mode was first heard (0: none); `role_mode`:
    the mode its role was given for (Role.FAILSAFE); `offboard_loss`: a PX4's own
    fallback (None: not known, so never mended).
    """
    if role is Role.LOST:
        return None if silent_s > safety.link_lost_s else _heard_again(state, orders)
    if not commanded(role):
        # Settling: the operator's rejoin is under way (its mode is ours again soon).
        return None if orders.settling else _released(role, role_mode, state)
    if silent_s > safety.link_lost_s:
        return Verdict(
            Role.LOST, f"link lost (silent {silent_s:.1f} s): out of the plan", "vehicle_lost"
        )
    if role is Role.GROUND:
        if state.armed and not orders.armed and not orders.settling:
            return _out(state, "armed by someone else")
        return None
    if orders.settling:
        # Arming, landing and the mode asked for may take a while to show; a mode
        # neither it was in nor we asked for is someone else's, settling or not.
        if orders.mode is None or state.mode in orders.expected | {orders.mode}:
            return None
        return _mode_changed(role, state, orders, lapse_s, offboard_loss)
    if orders.armed and not state.armed:
        if orders.home:
            return Verdict(Role.DOWN, "", act=Act.RELEASE)  # home, as we asked
        return Verdict(Role.DOWN, f"disarmed, not by the GCS ({state.mode})", act=Act.RELEASE)
    if orders.mode is not None and state.mode != orders.mode:
        return _mode_changed(role, state, orders, lapse_s, offboard_loss)
    if (
        role is Role.PLAN
        and state.armed
        and state.landed
        in (
            LandedState.LANDING,
            LandedState.ON_GROUND,
        )
    ):
        return _out(state, f"landing, not asked by the GCS ({state.mode})")
    if (
        role is Role.PLAN
        and state.battery_pct is not None
        and state.battery_pct < safety.reserve_battery_pct
    ):
        return Verdict(
            Role.RETURNING,
            f"battery {state.battery_pct:.0f}% {BATTERY_NOTE}",
            act=Act.SEND_HOME,
        )
    return None


def _mode_changed(
    role: Role,
    state: VehicleState,
    orders: Orders,
    lapse_s: float,
    offboard_loss: OffboardLoss | None,
) -> Verdict | None:
    """It is in a mode other than the one we last commanded."""
    homeward = HOMEWARD_MODES.get(state.autopilot, frozenset())
    if orders.home and state.mode in homeward:
        return None  # RTL ending in LAND: still the way home we asked for
    if not orders.home and _our_lapse(state, orders, lapse_s, offboard_loss):
        return Verdict(
            role,
            f"left OFFBOARD for {state.mode} {lapse_s:.1f} s after a gap in our own "
            "setpoint stream: back into OFFBOARD",
            act=Act.REJOIN,
        )
    return _out(state, f"{state.mode}, not commanded by the GCS")


def _our_lapse(
    state: VehicleState, orders: Orders, lapse_s: float, offboard_loss: OffboardLoss | None
) -> bool:
    """PX4 in its own offboard-loss fallback, after a gap of ours long enough to cause it."""
    return (
        state.autopilot is Autopilot.PX4
        and orders.mode == PLAN_MODE[Autopilot.PX4]
        and offboard_loss is not None
        and state.mode in offboard_loss.modes
        and lapse_s >= offboard_loss.after_s
    )


def _theirs(state: VehicleState) -> tuple[Role, str]:
    """Whose a vehicle out of our hands is now, and the mode that says so."""
    if state.on_ground and not state.armed:
        return Role.DOWN, ""
    role = authority(state.autopilot, state.mode)
    return role, state.mode if role is Role.FAILSAFE else ""


def _out(state: VehicleState, why: str) -> Verdict:
    role, mode = _theirs(state)
    return Verdict(
        role,
        f"{why}: out of the plan for good, never commanded again (operator: rejoin)",
        act=Act.RELEASE,
        mode=mode,
    )


def _heard_again(state: VehicleState, orders: Orders) -> Verdict:
    if state.on_ground and not state.armed:
        return Verdict(Role.DOWN, "link back, on the ground", act=Act.RELEASE)
    if state.armed and state.mode == orders.mode:
        back = Role.RETURNING if orders.home else Role.PLAN
        return Verdict(back, f"link back, still in {state.mode}: {back.label}", "vehicle_rejoined")
    return _out(state, f"link back in {state.mode}, not commanded by the GCS")


def _released(role: Role, role_mode: str, state: VehicleState) -> Verdict | None:
    """A vehicle out of our hands: only its role follows what it does."""
    if role in (Role.QUARANTINED, Role.REFUSED):
        return None
    now, mode = _theirs(state)
    if (now, mode) == (role, role_mode):
        return None
    return Verdict(now, f"now {label(now, mode)} ({state.mode})", act=Act.RELEASE, mode=mode)
