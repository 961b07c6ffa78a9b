"""The flight's failsafe policy: a pure function of a vehicle's role, state and the time.

`judge` says what should happen to one vehicle on this tick; the survey loop
carries it out (`actions.apply`). No network, no clock, no tasks here, so the
policy is tested by itself (tests/flight/test_failsafes.py).
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

from bee_gcs.link.vehicle import LAND_MODE, PLAN_MODE, RTL_MODE
from bee_gcs.mission import Safety
from bee_gcs.model import VehicleState
from bee_gcs.mqtt import EventKind


class Act(Enum):
    """What the flight does to the vehicle besides changing its role."""

    NONE = "none"
    REJOIN = "rejoin"  # back into the plan's mode (an action task)
    SEND_HOME = "send_home"  # RTL, confirmed (an action task)
    GOING_HOME = "going_home"  # it went home by itself: nothing to send, never send it again


@dataclass(frozen=True)
class Verdict:
    """One vehicle's failsafe on one tick: its new role, what to record, what to do."""

    role: str
    note: str
    kind: EventKind = "failsafe"
    act: Act = Act.NONE


def judge(
    role: str, state: VehicleState, now_s: float, safety: Safety, *, busy: bool
) -> Verdict | None:
    """The failsafe for a vehicle in `role` whose latest state is `state`, or None.

    `busy`: an action of its own (rejoin, going home) is already under way.
    """
    age_s = state.age_s(now_s)
    silent = age_s > safety.link_lost_s
    if role == "plan" and silent:
        return Verdict("lost", f"link lost (silent {age_s:.1f} s): out of the plan", "vehicle_lost")
    if role == "lost" and not silent:
        if state.on_ground:
            return Verdict("down", "link back, on the ground")
        if busy:
            return None
        return Verdict("lost", "link back: rejoining the plan", "vehicle_rejoined", Act.REJOIN)
    if role != "plan":
        return None
    if state.battery_pct is not None and state.battery_pct < safety.reserve_battery_pct:
        return Verdict(
            "home", f"battery {state.battery_pct:.0f}% < reserve: going home", act=Act.SEND_HOME
        )
    if state.on_ground:
        return Verdict("down", f"on the ground during the survey ({state.mode})")
    if state.mode != PLAN_MODE[state.autopilot] and not busy:
        # PX4 drops out of OFFBOARD when its stream stalls; a pilot may switch modes.
        if state.mode in (RTL_MODE[state.autopilot], LAND_MODE[state.autopilot]):
            return Verdict(
                "home", f"left the plan on its own ({state.mode}): going home", act=Act.GOING_HOME
            )
        return Verdict("lost", f"left the plan ({state.mode}): bringing it back", act=Act.REJOIN)
    return None
