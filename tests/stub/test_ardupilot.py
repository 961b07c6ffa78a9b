"""ArduCopter dialect: streams on request, GUIDED flight, RTL, LAND, failsafes."""

from __future__ import annotations

import asyncio
import contextlib
import math
from collections.abc import AsyncIterator
from typing import Any

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from sitl_stub.process import Stub, open_stub
from tests.stub.conftest import HOME, Gcs, open_udp_gcs, sim_wait, sim_wait_state, wait_state

M = mavlink2
GUIDED, RTL, LAND = 4, 6, 9
SPEEDUP = 10.0


@contextlib.asynccontextmanager
async def ardupilot(vehicles: int = 1, **kw: object) -> AsyncIterator[tuple[Gcs, Stub]]:
    async with open_udp_gcs() as gcs, open_stub(
        vehicles=vehicles, autopilot="ardupilot", gcs=f"udpout:127.0.0.1:{gcs.port}",
        speedup=SPEEDUP, fast_boot=True, home=HOME, **kw,  # type: ignore[arg-type]
    ) as stub:  # fmt: skip
        for sysid in stub.sysids:
            await gcs.wait_msg(sysid, "HEARTBEAT")
        yield gcs, stub


async def take_off(gcs: Gcs, stub: Stub, sysid: int = 1, alt_m: float = 10.0) -> None:
    gcs.request_streams(sysid, hz=5)
    await wait_state(stub, sysid, lambda s: s["position_ok"])
    assert await gcs.command(sysid, M.MAV_CMD_DO_SET_MODE, 1, GUIDED) == M.MAV_RESULT_ACCEPTED
    assert await gcs.command(sysid, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
    assert await gcs.command(sysid, M.MAV_CMD_NAV_TAKEOFF, *[0] * 6, alt_m) == M.MAV_RESULT_ACCEPTED
    await gcs.wait_for(lambda: gcs.rel_alt_m(sysid) > alt_m - 0.5, timeout_s=20)


async def test_ardupilot_sends_only_heartbeat_until_asked() -> None:
    async with ardupilot() as (gcs, stub):
        await sim_wait(stub, 5.0)
        assert set(gcs.counts[1]) <= {"HEARTBEAT", "STATUSTEXT"}
        gcs.request_streams(1, hz=4)
        await gcs.wait_msg(1, "GLOBAL_POSITION_INT")
        await gcs.wait_msg(1, "EKF_STATUS_REPORT")


async def test_set_message_interval_sets_that_message_rate_per_link() -> None:
    async with ardupilot() as (gcs, stub):
        msg_id = M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT
        result = await gcs.command(1, M.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, 200_000)
        assert result == M.MAV_RESULT_ACCEPTED
        first = await gcs.wait_msg(1, "GLOBAL_POSITION_INT")
        count0 = gcs.counts[1]["GLOBAL_POSITION_INT"]
        await sim_wait(stub, 5.0)
        last = gcs.latest[1]["GLOBAL_POSITION_INT"]
        sim_s = (last.time_boot_ms - first.time_boot_ms) / 1000.0
        rate_hz = (gcs.counts[1]["GLOBAL_POSITION_INT"] - count0) / sim_s
        assert 3.5 < rate_hz < 5.5
        assert "ATTITUDE" not in gcs.counts[1]
        await gcs.command(1, M.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, -1)
        await sim_wait(stub, 2.0)
        count1 = gcs.counts[1]["GLOBAL_POSITION_INT"]
        await sim_wait(stub, 4.0)
        assert gcs.counts[1]["GLOBAL_POSITION_INT"] == count1


async def test_request_message_answers_once_with_ack_then_message() -> None:
    async with ardupilot() as (gcs, stub):
        await wait_state(stub, 1, lambda s: s["position_ok"])  # HOME_POSITION needs a home
        for msg_id, name in (
            (M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, "AUTOPILOT_VERSION"),
            (M.MAVLINK_MSG_ID_HOME_POSITION, "HOME_POSITION"),
        ):
            result = await gcs.command(1, M.MAV_CMD_REQUEST_MESSAGE, msg_id)
            assert result == M.MAV_RESULT_ACCEPTED
            await gcs.wait_msg(1, name)
        assert gcs.latest[1]["AUTOPILOT_VERSION"].capabilities & M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
        assert await gcs.command(1, M.MAV_CMD_REQUEST_MESSAGE, 9999) == M.MAV_RESULT_UNSUPPORTED


async def test_every_command_gets_exactly_one_ack_and_retries_are_idempotent() -> None:
    async with ardupilot() as (gcs, stub):
        await wait_state(stub, 1, lambda s: s["position_ok"])  # GUIDED needs a position
        for confirmation in range(3):
            gcs.send(
                1,
                M.MAVLink_command_long_message(
                    1, 1, M.MAV_CMD_DO_SET_MODE, confirmation, 1, GUIDED, 0, 0, 0, 0, 0
                ),
            )
        gcs.send(1, M.MAVLink_command_int_message(1, 1, 0, 31999, 0, 0, 0, 0, 0, 0, 0, 0, 0))
        await gcs.wait_for(lambda: len(gcs.acks[1]) >= 4)
        await sim_wait(stub, 2.0)  # and no more
        acks = [(a.command, a.result) for a in gcs.acks[1]]
        assert acks == [(M.MAV_CMD_DO_SET_MODE, M.MAV_RESULT_ACCEPTED)] * 3 + [
            (31999, M.MAV_RESULT_UNSUPPORTED)
        ]
        assert (await stub.query(1))["mode"] == "GUIDED"


async def test_ardupilot_guided_takeoff_then_flies_to_global_relative_setpoint() -> None:
    async with ardupilot() as (gcs, stub):
        gcs.request_streams(1, hz=5)
        await take_off(gcs, stub, alt_m=10.0)
        start = await stub.query(1)
        lat = start["lat_deg"] + 30.0 / 111_319.5  # 30 m north
        lon = start["lon_deg"]
        for _ in range(3):  # a GCS sends it a few times; ArduCopter holds the last one
            gcs.position_global(1, lat, lon, 15.0)
        max_alt = [0.0]

        def arrived(s: dict[str, Any]) -> bool:
            max_alt[0] = max(max_alt[0], s["alt_m"])
            return abs(s["north_m"] - start["north_m"] - 30.0) < 0.5 and abs(s["alt_m"] - 15) < 0.5

        await wait_state(stub, 1, arrived, timeout_s=20)
        assert max_alt[0] < 16.0  # no more than about a metre of overshoot


async def test_ardupilot_ignores_setpoints_until_flying_in_guided() -> None:
    async with ardupilot() as (gcs, stub):
        await wait_state(stub, 1, lambda s: s["position_ok"])
        assert await gcs.command(1, M.MAV_CMD_DO_SET_MODE, 1, GUIDED) == M.MAV_RESULT_ACCEPTED
        assert await gcs.command(1, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
        gcs.position_local(1, M.MAV_FRAME_LOCAL_NED, 0, 0, -10)
        await wait_state(stub, 1, lambda s: s["setpoint_age_s"] is not None)
        await sim_wait(stub, 3.0)
        assert (await stub.query(1))["alt_m"] == 0.0


@pytest.mark.parametrize(
    ("frame", "mask", "expect_ne"),
    [
        (M.MAV_FRAME_LOCAL_OFFSET_NED, 0b110111111000, (5.0, 5.0)),
        (M.MAV_FRAME_BODY_NED, 0b110111111000, (5.0, 5.0)),  # yaw 0: body x is north
        (M.MAV_FRAME_LOCAL_NED, 0b110111000111, None),  # velocity: (5, 5) m/s for a while
    ],
)
async def test_local_frames_and_velocity_type_masks(
    frame: int, mask: int, expect_ne: tuple[float, float] | None
) -> None:
    async with ardupilot() as (gcs, stub):
        await take_off(gcs, stub, alt_m=5.0)
        s0 = await stub.query(1)
        gcs.position_local(1, frame, 5.0, 5.0, 0.0, mask=mask)
        if expect_ne is None:
            await wait_state(stub, 1, lambda s: math.hypot(*s["vel_ned_m_s"][:2]) > 3.0)
            return

        def arrived(s: dict[str, Any]) -> bool:
            dn, de = s["north_m"] - s0["north_m"], s["east_m"] - s0["east_m"]
            return math.hypot(dn - expect_ne[0], de - expect_ne[1]) < 0.5

        await wait_state(stub, 1, arrived)
        s = await sim_wait_state(stub, 5.0)  # and it stays there
        assert s["north_m"] - s0["north_m"] == pytest.approx(expect_ne[0], abs=0.5)
        assert s["east_m"] - s0["east_m"] == pytest.approx(expect_ne[1], abs=0.5)
        assert s["alt_m"] == pytest.approx(s0["alt_m"], abs=0.5)


async def test_ardupilot_rtl_climbs_returns_lands_and_disarms() -> None:
    async with ardupilot() as (gcs, stub):
        await take_off(gcs, stub, alt_m=5.0)
        s = await stub.query(1)
        gcs.position_global(1, s["lat_deg"] + 20 / 111_319.5, s["lon_deg"], 5.0)
        await wait_state(stub, 1, lambda t: t["north_m"] - s["north_m"] > 10.0)
        assert await gcs.command(1, M.MAV_CMD_NAV_RETURN_TO_LAUNCH) == M.MAV_RESULT_ACCEPTED
        assert gcs.mode(1) in (GUIDED, RTL)
        top = [0.0]

        def disarmed(t: dict[str, Any]) -> bool:
            top[0] = max(top[0], t["alt_m"])
            return not t["armed"]

        s = await wait_state(stub, 1, disarmed, timeout_s=25)
        assert top[0] > 14.0  # RTL_ALT 15 m
        assert s["alt_m"] == 0.0 and s["mode"] == "RTL"
        assert abs(s["north_m"]) < 1.0


async def test_ardupilot_land_disarms_on_touchdown() -> None:
    async with ardupilot() as (gcs, stub):
        await take_off(gcs, stub, alt_m=3.0)
        assert await gcs.command(1, M.MAV_CMD_NAV_LAND) == M.MAV_RESULT_ACCEPTED
        await gcs.wait_for(lambda: not gcs.armed(1), timeout_s=15)
        assert (await stub.query(1))["alt_m"] == 0.0
        await gcs.wait_text(1, "Land complete")


async def test_change_speed_is_taken_in_guided_and_rtl_failed_in_land_denied_at_zero() -> None:
    # As the real ArduCopter SITL answered bee-gcs (docs/FLY.md): only modes with a
    # set_speed_xy_cms (AUTO, GUIDED, RTL) take it.
    async with ardupilot() as (gcs, stub):
        await take_off(gcs, stub, alt_m=3.0)
        speed = M.MAV_CMD_DO_CHANGE_SPEED
        assert await gcs.command(1, speed, 1, 4.0, -1) == M.MAV_RESULT_ACCEPTED
        assert await gcs.command(1, speed, 1, 0.0, -1) == M.MAV_RESULT_DENIED
        assert await gcs.command(1, M.MAV_CMD_NAV_LAND) == M.MAV_RESULT_ACCEPTED
        assert await gcs.command(1, speed, 1, 4.0, -1) == M.MAV_RESULT_FAILED


async def test_gcs_heartbeat_lost_triggers_rtl() -> None:
    async with ardupilot(extra_args=("--param", "FS_GCS_ENABLE=1")) as (gcs, stub):

        async def beat() -> None:
            while True:
                gcs.heartbeat(1)
                await asyncio.sleep(0.05)

        task = asyncio.create_task(beat(), name="test.heartbeat")
        try:
            await take_off(gcs, stub, alt_m=5.0)
        finally:
            task.cancel()
        await gcs.wait_text(1, "GCS Failsafe", timeout_s=5)  # FS_GCS_TIMEOUT 5 s of sim time
        state = await stub.query(1)
        assert state["mode"] == "RTL" and state["failsafe"] == "gcs"


async def test_battery_low_triggers_rtl_and_critical_lands() -> None:
    params = ("--param", "BATT_FS_LOW_ACT=2", "--param", "BATT_FS_CRT_ACT=1")
    async with ardupilot(extra_args=params) as (gcs, stub):
        await take_off(gcs, stub, alt_m=20.0)
        await stub.fault(1, "battery_drain", factor=200.0)
        await gcs.wait_text(1, "Battery 1 is low", timeout_s=10)
        assert (await stub.query(1))["mode"] == "RTL"
        await gcs.wait_text(1, "Battery 1 is critical", timeout_s=10)
        assert (await stub.query(1))["mode"] == "LAND"


async def test_arming_before_gps_fix_is_refused_with_prearm_text() -> None:
    async with (
        open_udp_gcs() as gcs,
        open_stub(autopilot="ardupilot", gcs=f"udpout:127.0.0.1:{gcs.port}", home=HOME),
    ):
        await gcs.wait_msg(1, "HEARTBEAT")
        assert await gcs.command(1, M.MAV_CMD_DO_SET_MODE, 1, GUIDED) == M.MAV_RESULT_FAILED
        await gcs.wait_text(1, "requires position")
        assert await gcs.command(1, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_FAILED
        assert (await gcs.wait_text(1, "PreArm:")) == "PreArm: Need 3D Fix"


async def test_any_message_from_the_gcs_keeps_the_gcs_failsafe_quiet() -> None:
    async with ardupilot() as (gcs, stub):
        gcs.heartbeat(1)  # one heartbeat says who the GCS is; setpoints keep it alive
        await take_off(gcs, stub, alt_m=5.0)
        s = await stub.query(1)

        async def stream() -> None:
            while True:  # 20 Hz of wall time, 2 Hz of sim time
                gcs.position_global(1, s["lat_deg"], s["lon_deg"], 5.0)
                await asyncio.sleep(0.05)

        task = asyncio.create_task(stream(), name="test.setpoints")
        try:
            await sim_wait(stub, 10.0)  # twice FS_GCS_TIMEOUT
        finally:
            task.cancel()
        state = await stub.query(1)
        assert state["failsafe"] is None and state["mode"] == "GUIDED"


async def test_param_flag_sets_start_up_values_for_every_vehicle() -> None:
    async with ardupilot(vehicles=2, extra_args=("--param", "FS_GCS_TIMEOUT=30")) as (_, stub):
        for sysid in stub.sysids:
            assert (await stub.query(sysid))["params"]["FS_GCS_TIMEOUT"] == 30.0


async def test_ardupilot_disarms_itself_disarm_delay_after_arming_without_takeoff() -> None:
    async with ardupilot() as (gcs, stub):
        await wait_state(stub, 1, lambda s: s["position_ok"])
        await gcs.command(1, M.MAV_CMD_DO_SET_MODE, 1, GUIDED)
        assert await gcs.command(1, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
        start = (await stub.query(1))["sim_time_s"]
        state = await wait_state(stub, 1, lambda s: not s["armed"], timeout_s=5)
        assert 9.5 < state["sim_time_s"] - start < 11.5  # DISARM_DELAY 10 s


async def test_setpoints_with_nan_are_ignored() -> None:
    async with ardupilot() as (gcs, stub):
        await take_off(gcs, stub, alt_m=5.0)
        gcs.position_local(1, M.MAV_FRAME_LOCAL_NED, math.nan, 0.0, -5.0)
        state = await sim_wait_state(stub, 3.0)
        assert math.isfinite(state["north_m"]) and abs(state["alt_m"] - 5.0) < 0.5
