"""The failsafe policy by itself: a pure function of role, state and time, no network."""

from __future__ import annotations

from dataclasses import replace

import pytest

from bee_gcs.flight.failsafes import Act, judge
from bee_gcs.mission import Safety
from bee_gcs.model import Autopilot, LandedState, VehicleState

SAFETY = Safety(link_lost_s=3.0, reserve_battery_pct=25.0)
NOW_S = 100.0


def flying(autopilot: Autopilot = Autopilot.ARDUPILOT, **changes: object) -> VehicleState:
    mode = "GUIDED" if autopilot is Autopilot.ARDUPILOT else "OFFBOARD"
    state = VehicleState(
        sysid=1,
        autopilot=autopilot,
        mode=mode,
        armed=True,
        landed=LandedState.IN_AIR,
        battery_pct=80.0,
        last_heard_s=NOW_S - 0.1,
    )
    return replace(state, **changes)  # type: ignore[arg-type]


def test_a_healthy_vehicle_in_the_plan_needs_nothing() -> None:
    assert judge("plan", flying(), NOW_S, SAFETY, busy=False) is None
    assert judge("plan", flying(Autopilot.PX4), NOW_S, SAFETY, busy=False) is None


def test_silence_longer_than_link_lost_takes_it_out_of_the_plan() -> None:
    just = flying(last_heard_s=NOW_S - 2.9)
    assert judge("plan", just, NOW_S, SAFETY, busy=False) is None
    verdict = judge("plan", flying(last_heard_s=NOW_S - 3.5), NOW_S, SAFETY, busy=False)
    assert verdict is not None and verdict.role == "lost" and verdict.kind == "vehicle_lost"
    assert "3.5 s" in verdict.note and verdict.act is Act.NONE


def test_silence_outranks_a_low_battery() -> None:
    state = flying(last_heard_s=NOW_S - 10.0, battery_pct=5.0)
    verdict = judge("plan", state, NOW_S, SAFETY, busy=False)
    assert verdict is not None and verdict.role == "lost"


def test_heard_again_it_rejoins_or_is_down() -> None:
    back = judge("lost", flying(), NOW_S, SAFETY, busy=False)
    assert back is not None and back.act is Act.REJOIN and back.kind == "vehicle_rejoined"
    assert judge("lost", flying(), NOW_S, SAFETY, busy=True) is None
    landed = judge("lost", flying(armed=False), NOW_S, SAFETY, busy=False)
    assert landed is not None and landed.role == "down" and landed.act is Act.NONE


def test_below_reserve_battery_it_is_sent_home() -> None:
    verdict = judge("plan", flying(battery_pct=20.0), NOW_S, SAFETY, busy=False)
    assert verdict is not None and verdict.role == "home" and verdict.act is Act.SEND_HOME
    assert "20%" in verdict.note


def test_on_the_ground_during_the_survey_it_is_down() -> None:
    verdict = judge("plan", flying(landed=LandedState.ON_GROUND), NOW_S, SAFETY, busy=False)
    assert verdict is not None and verdict.role == "down"


@pytest.mark.parametrize(
    ("autopilot", "mode"), [(Autopilot.ARDUPILOT, "RTL"), (Autopilot.PX4, "AUTO.RTL")]
)
def test_going_home_by_itself_is_left_alone(autopilot: Autopilot, mode: str) -> None:
    verdict = judge("plan", flying(autopilot, mode=mode), NOW_S, SAFETY, busy=False)
    assert verdict is not None and verdict.role == "home" and verdict.act is Act.GOING_HOME


def test_other_mode_is_brought_back_unless_an_action_is_under_way() -> None:
    verdict = judge("plan", flying(mode="LOITER"), NOW_S, SAFETY, busy=False)
    assert verdict is not None and verdict.act is Act.REJOIN and "LOITER" in verdict.note
    assert judge("plan", flying(mode="LOITER"), NOW_S, SAFETY, busy=True) is None


@pytest.mark.parametrize("role", ["ground", "takeoff", "home", "down"])
def test_roles_outside_the_plan_are_not_judged(role: str) -> None:
    state = flying(last_heard_s=NOW_S - 10.0, battery_pct=1.0, mode="LOITER")
    assert judge(role, state, NOW_S, SAFETY, busy=False) is None
