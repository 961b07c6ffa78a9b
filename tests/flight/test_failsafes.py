"""Who flies each vehicle: the pure authority and failsafe policy, no network."""

from __future__ import annotations

from dataclasses import replace

import pytest

from bee_gcs.flight.failsafes import (
    COMMANDED,
    Act,
    OffboardLoss,
    Orders,
    Role,
    Verdict,
    authority,
    judge,
    label,
    px4_offboard_loss,
)
from bee_gcs.mission import Safety
from bee_gcs.model import Autopilot, LandedState, VehicleState

SAFETY = Safety(link_lost_s=3.0, reserve_battery_pct=25.0)
ARDU, PX4 = Autopilot.ARDUPILOT, Autopilot.PX4
PLAN = {ARDU: "GUIDED", PX4: "OFFBOARD"}


def flying(autopilot: Autopilot = ARDU, **changes: object) -> VehicleState:
    state = VehicleState(
        sysid=1,
        autopilot=autopilot,
        mode=PLAN[autopilot],
        armed=True,
        landed=LandedState.IN_AIR,
        battery_pct=80.0,
        last_heard_s=99.9,
    )
    return replace(state, **changes)  # type: ignore[arg-type]


def ours(autopilot: Autopilot = ARDU, **changes: object) -> Orders:
    return replace(Orders(mode=PLAN[autopilot], armed=True), **changes)  # type: ignore[arg-type]


# PX4's defaults: COM_OBL_RC_ACT 0 (Position, Hold without RC), COM_OF_LOSS_T 1 s.
PX4_DEFAULT_LOSS = px4_offboard_loss(0, 1.0)


def role_of(name: str) -> tuple[Role, str]:
    """A published role ("autopilot failsafe: RTL") as the role and its mode."""
    kind, _, mode = name.partition(": ")
    return next(r for r in Role if r.label == kind), mode


def named(v: Verdict) -> str:
    return label(v.role, v.mode)


def verdict_for(
    role: str,
    state: VehicleState,
    orders: Orders | None = None,
    *,
    silent_s: float = 0.1,
    lapse_s: float = 0.0,
    offboard_loss: OffboardLoss | None = PX4_DEFAULT_LOSS,
) -> Verdict | None:
    kind, mode = role_of(role)
    return judge(
        kind,
        state,
        SAFETY,
        orders=ours(state.autopilot) if orders is None else orders,
        silent_s=silent_s,
        lapse_s=lapse_s,
        role_mode=mode,
        offboard_loss=offboard_loss,
    )


def test_a_healthy_vehicle_in_the_plan_needs_nothing() -> None:
    assert verdict_for("plan", flying()) is None
    assert verdict_for("plan", flying(PX4)) is None


@pytest.mark.parametrize("role", ["ground", "takeoff", "plan", "returning"])
def test_silence_longer_than_link_lost_makes_it_lost_in_every_phase(role: str) -> None:
    assert verdict_for(role, flying(), silent_s=2.9) is None
    v = verdict_for(role, flying(), silent_s=3.5)
    assert v is not None and named(v) == "lost" and v.kind == "vehicle_lost"
    assert "3.5 s" in v.note


def test_silence_outranks_a_low_battery() -> None:
    v = verdict_for("plan", flying(battery_pct=5.0), silent_s=10.0)
    assert v is not None and named(v) == "lost"


@pytest.mark.parametrize(
    ("autopilot", "mode", "role"),
    [
        (ARDU, "LOITER", "pilot"),
        (ARDU, "POSHOLD", "pilot"),
        (ARDU, "ALT_HOLD", "pilot"),
        (ARDU, "SMART_RTL", "autopilot failsafe: SMART_RTL"),
        (ARDU, "BRAKE", "autopilot failsafe: BRAKE"),
        (ARDU, "RTL", "autopilot failsafe: RTL"),
        (ARDU, "LAND", "autopilot failsafe: LAND"),
        (PX4, "POSCTL", "pilot"),
        (PX4, "AUTO.LOITER", "autopilot failsafe: AUTO.LOITER"),
        (PX4, "AUTO.RTL", "autopilot failsafe: AUTO.RTL"),
        (PX4, "AUTO.LAND", "autopilot failsafe: AUTO.LAND"),
    ],
)
def test_a_mode_we_did_not_command_takes_it_out_for_good(
    autopilot: Autopilot, mode: str, role: str
) -> None:
    v = verdict_for("plan", flying(autopilot, mode=mode))
    assert v is not None and named(v) == role and v.act is Act.RELEASE
    assert "out of the plan for good" in v.note and mode in v.note
    # ...and once out, it stays out whatever it does, until the operator's rejoin.
    assert verdict_for(role, flying(autopilot, mode=mode)) is None
    back = verdict_for(role, flying(autopilot))  # a pilot switching it back to GUIDED
    if role == "pilot":
        assert back is None
    else:
        assert back is not None and named(back) == "pilot" and back.act is Act.RELEASE


def test_px4_in_its_own_fallback_after_our_stream_lapsed_long_enough_is_brought_back() -> None:
    hold = flying(PX4, mode="AUTO.LOITER")  # Position without RC: Hold
    v = verdict_for("plan", hold, lapse_s=1.2)
    assert v is not None and named(v) == "plan" and v.act is Act.REJOIN
    assert "gap in our own setpoint stream" in v.note
    v = verdict_for("plan", flying(PX4, mode="POSCTL"), lapse_s=1.0)  # Position, with RC
    assert v is not None and v.act is Act.REJOIN
    # Shorter than its COM_OF_LOSS_T: our gap did not cause it, whoever did is not fought.
    v = verdict_for("plan", hold, lapse_s=0.9)
    assert v is not None and named(v) == "autopilot failsafe: AUTO.LOITER"
    assert v.act is Act.RELEASE
    # Its fallback not known (not read at preflight): never mended.
    v = verdict_for("plan", hold, lapse_s=5.0, offboard_loss=None)
    assert v is not None and v.act is Act.RELEASE
    # ArduPilot has no such timeout: a lapse of ours does not excuse a mode change.
    v = verdict_for("plan", flying(ARDU, mode="BRAKE"), lapse_s=5.0)
    assert v is not None and v.act is Act.RELEASE


@pytest.mark.parametrize("mode", ["AUTO.RTL", "AUTO.LAND", "ALTCTL", "STABILIZED", "MANUAL"])
def test_px4_in_any_mode_but_its_fallback_is_never_taken_back(mode: str) -> None:
    """A pilot's switch, or PX4's own Return or Land, right after a long gap of ours."""
    v = verdict_for("plan", flying(PX4, mode=mode), lapse_s=3.0)
    assert v is not None and v.act is Act.RELEASE, v
    assert "out of the plan for good" in v.note


def test_the_fallback_read_from_px4_never_includes_going_home_or_down() -> None:
    assert px4_offboard_loss(0, 1.0) == OffboardLoss(1.0, frozenset({"POSCTL", "AUTO.LOITER"}))
    assert px4_offboard_loss(5, 2.0).modes == {"AUTO.LOITER"}
    assert px4_offboard_loss(1, 1.0).modes == {"ALTCTL", "AUTO.LOITER"}
    for action in (3, 4, 6, 7):  # Return, Land, Terminate, Disarm
        assert px4_offboard_loss(action, 1.0).modes == frozenset()
    assert px4_offboard_loss(42, 1.0).modes == {"POSCTL", "AUTO.LOITER"}  # PX4: Position
    # Return as its fallback: after a long gap of ours, still not pulled back.
    v = verdict_for(
        "plan", flying(PX4, mode="AUTO.RTL"), lapse_s=3.0, offboard_loss=px4_offboard_loss(3, 1.0)
    )
    assert v is not None and v.act is Act.RELEASE


def test_our_own_commands_are_not_judged_while_they_take_effect() -> None:
    settling = ours(mode="RTL", settling=True, expected=frozenset({"GUIDED", "RTL"}))
    assert verdict_for("returning", flying(), settling) is None
    assert verdict_for("returning", flying(armed=False), settling) is None
    assert verdict_for("ground", flying(), Orders(settling=True)) is None


def test_a_mode_nobody_of_ours_asked_for_is_judged_while_ours_settle() -> None:
    """Our RTL under way (retries going on), a pilot switches to LOITER: theirs at once."""
    settling = ours(mode="RTL", settling=True, expected=frozenset({"GUIDED", "RTL"}))
    v = verdict_for("returning", flying(mode="LOITER"), settling)
    assert v is not None and named(v) == "pilot" and v.act is Act.RELEASE


def test_the_operators_rtl_for_one_vehicle_keeps_it_ours() -> None:
    """`home` is a role the GCS commands: the next tick does not let it go."""
    home = ours(mode="GUIDED", settling=True, expected=frozenset({"GUIDED"}))
    assert verdict_for("home", flying(), home) is None  # send_home not yet under way
    home = ours(mode="RTL", home=True)
    assert verdict_for("home", flying(mode="RTL"), home) is None
    assert verdict_for("home", flying(mode="LAND"), home) is None
    v = verdict_for("home", flying(mode="RTL", armed=False), home)
    assert v is not None and named(v) == "down"


def test_going_home_as_asked_may_end_in_land_or_disarmed() -> None:
    home = ours(mode="RTL", home=True)
    assert verdict_for("returning", flying(mode="RTL"), home) is None
    assert verdict_for("returning", flying(mode="LAND"), home) is None
    v = verdict_for("returning", flying(mode="RTL", armed=False), home)
    assert v is not None and named(v) == "down" and not v.note
    # A pilot taking it on the way home: theirs.
    v = verdict_for("returning", flying(mode="LOITER"), home)
    assert v is not None and named(v) == "pilot"


def test_arming_or_landing_we_did_not_command() -> None:
    v = verdict_for("plan", flying(armed=False))
    assert v is not None and named(v) == "down" and "not by the GCS" in v.note
    v = verdict_for("plan", flying(landed=LandedState.LANDING))
    assert v is not None and named(v) == "pilot" and "landing" in v.note
    v = verdict_for("ground", flying(), Orders())
    assert v is not None and named(v) == "pilot" and "armed by someone else" in v.note


def test_below_reserve_battery_it_is_sent_home() -> None:
    v = verdict_for("plan", flying(battery_pct=20.0))
    assert v is not None and named(v) == "returning" and v.act is Act.SEND_HOME
    assert "20%" in v.note


def test_heard_again_it_is_back_where_it_was_or_someone_else_s() -> None:
    v = verdict_for("lost", flying())
    assert v is not None and named(v) == "plan" and v.kind == "vehicle_rejoined"
    v = verdict_for("lost", flying(mode="RTL"), ours(mode="RTL", home=True))
    assert v is not None and named(v) == "returning"
    v = verdict_for("lost", flying(mode="RTL"))  # its own GCS failsafe: not fought
    assert v is not None and named(v) == "autopilot failsafe: RTL" and v.act is Act.RELEASE
    v = verdict_for("lost", flying(armed=False, landed=LandedState.ON_GROUND))
    assert v is not None and named(v) == "down"
    assert verdict_for("lost", flying(), silent_s=4.0) is None


def test_a_quarantined_vehicle_is_left_alone() -> None:
    assert verdict_for("quarantined", flying(mode="LOITER", armed=False)) is None


def test_authority_names() -> None:
    assert authority(ARDU, "SMART_RTL") is Role.FAILSAFE
    assert authority(ARDU, "STABILIZE") is Role.PILOT
    assert authority(PX4, "AUTO.LOITER") is Role.FAILSAFE
    assert authority(PX4, "ALTCTL") is Role.PILOT
    assert label(Role.FAILSAFE, "AUTO.LOITER") == "autopilot failsafe: AUTO.LOITER"


def test_the_authority_table_is_the_roles_own() -> None:
    assert {r.label for r in COMMANDED} == {"ground", "takeoff", "plan", "returning", "home"}
