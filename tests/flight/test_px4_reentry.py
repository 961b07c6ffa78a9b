"""PX4 is taken back into OFFBOARD only from its own offboard-loss fallback, after a gap
in our own stream at least its COM_OF_LOSS_T long (issue 18): flights against the stub
process, whose PX4 falls back as COM_OBL_RC_ACT and COM_OF_LOSS_T say."""

from __future__ import annotations

import asyncio
import time
from dataclasses import replace
from pathlib import Path

import pytest

from bee_gcs.mission import Mission
from sitl_stub.process import Stub
from tests.flight.helpers import small_mission, until
from tests.flight.test_fly import fly_with_stub, wait_surveying

pytestmark = pytest.mark.slow

_SPEEDUP = 5.0


def px4_as_it_comes() -> Mission:
    """Two vehicles whose parameters the flight leaves as they are (no audit setting
    COM_OBL_RC_ACT to Return): PX4's default fallback, Position, Hold without RC."""
    mission = small_mission(vehicles=2)
    return replace(mission, safety=replace(mission.safety, vehicle_params="ignore"))


@pytest.mark.parametrize(
    ("mode", "role"),
    [("POSCTL", "pilot"), ("AUTO.RTL", "autopilot failsafe: AUTO.RTL"), ("AUTO.LAND", "")],
)
async def test_px4_in_a_mode_someone_else_chose_right_after_our_lapse_stays_theirs(
    mode: str, role: str, tmp_path: Path
) -> None:
    """A pilot's Position, or Return or Land, just after our stream stopped for 1.5 s:
    shorter than its COM_OF_LOSS_T (3 s), so not its fallback, and not ours to undo."""
    mission = px4_as_it_comes()

    async def lapse_then_someone_else(stub: Stub) -> None:
        await wait_surveying(stub, 2)
        # The GCS stalls (this test runs in its event loop): 1.5 s of mission time with
        # no setpoint sent. This is the fault, not a wait.
        time.sleep(1.5 / _SPEEDUP)  # noqa: ASYNC251
        await stub.fault(2, "pilot", mode=mode)
        await until(lambda: stub.query(2), lambda t: t["mode"] == mode, timeout_s=30)

    outcome, truth = await fly_with_stub(
        mission,
        tmp_path,
        autopilot="px4",
        speedup=_SPEEDUP,
        during=lapse_then_someone_else,
        extra_args=("--param", "COM_OF_LOSS_T=3"),
    )
    assert outcome.covered == outcome.n_hotspots
    v2 = next(v for v in outcome.vehicles if v.sysid == 2)
    assert not any("back into OFFBOARD" in f for f in v2.failsafes), v2.failsafes
    # Its mode, or for Land its landing state, may be heard first: either way, theirs.
    assert "out of the plan for good" in v2.failsafes[0], v2.failsafes
    assert v2.role in (role, "down"), v2
    assert truth[1]["mode"] != "OFFBOARD", truth[1]


async def test_px4_in_its_fallback_after_our_own_longer_stall_is_brought_back(
    tmp_path: Path,
) -> None:
    """2.5 s without a setpoint, past its COM_OF_LOSS_T (1 s, PX4's default): it holds
    (COM_OBL_RC_ACT 0 without RC), read at preflight as its fallback: back into OFFBOARD."""
    mission = px4_as_it_comes()

    async def stall(stub: Stub) -> None:
        await wait_surveying(stub, 1)
        time.sleep(2.5 / _SPEEDUP)  # noqa: ASYNC251
        await until(lambda: stub.query(1), lambda t: t["mode"] != "OFFBOARD", timeout_s=30)

    outcome, _ = await fly_with_stub(
        mission, tmp_path, autopilot="px4", speedup=_SPEEDUP, during=stall
    )
    assert outcome.covered == outcome.n_hotspots
    v1 = next(v for v in outcome.vehicles if v.sysid == 1)
    assert any(
        "left OFFBOARD for AUTO.LOITER" in f and "gap in our own setpoint stream" in f
        for f in v1.failsafes
    ), v1.failsafes
    assert v1.role == "down" and v1.landed == "on_ground"


async def test_a_pilots_position_a_while_after_our_stall_is_theirs(tmp_path: Path) -> None:
    """Our stall (2.5 s) puts vehicle 1 in its fallback and we take it back; 3.3 s after
    the stall its pilot switches to Position, a mode of its fallback too: first heard
    that long after our gap, it is the pilot's, however late the tick judging it (a
    loaded GCS once took it back into OFFBOARD from its pilot)."""
    mission = px4_as_it_comes()

    async def stall_then_pilot(stub: Stub) -> None:
        await wait_surveying(stub, 1)
        time.sleep(2.5 / _SPEEDUP)  # noqa: ASYNC251  (the GCS stalls: the fault)
        await asyncio.sleep(3.3 / _SPEEDUP)  # the pilot's moment, after the stall: the fault
        await stub.fault(1, "pilot")  # Position, with its RC link
        await until(lambda: stub.query(1), lambda t: t["mode"] == "POSCTL", timeout_s=30)

    outcome, truth = await fly_with_stub(
        mission, tmp_path, autopilot="px4", speedup=_SPEEDUP, during=stall_then_pilot
    )
    v1 = next(v for v in outcome.vehicles if v.sysid == 1)
    assert v1.role == "pilot", (v1.role, v1.failsafes)
    assert any("POSCTL, not commanded by the GCS" in f for f in v1.failsafes), v1.failsafes
    assert truth[0]["mode"] == "POSCTL" and truth[0]["armed"], truth[0]
    assert outcome.covered == outcome.n_hotspots  # vehicle 2 covered the rest


async def test_a_stall_of_the_stubs_own_process_is_no_loss_of_our_setpoints(
    tmp_path: Path,
) -> None:
    """At 10x the stub's process descheduled for 1.5 s of sim time (a loaded machine)
    and caught up after: our setpoints waited in its sockets, so its PX4 does not give
    up OFFBOARD (COM_OF_LOSS_T 1 s) and nobody leaves the plan (under load two of three
    once fell back to Hold with our stream unbroken)."""
    mission = px4_as_it_comes()

    async def stub_stalls(stub: Stub) -> None:
        await wait_surveying(stub, 2)
        await stub.fault(0, "stall", duration_s=1.5)

    outcome, _ = await fly_with_stub(
        mission, tmp_path, autopilot="px4", speedup=10.0, during=stub_stalls
    )
    assert outcome.covered == outcome.n_hotspots
    assert all(v.role == "down" and not v.failsafes for v in outcome.vehicles), outcome.vehicles
