"""PX4 dialect: OFFBOARD rules, takeoff, land, auto-disarm, as a GCS sees them."""

from __future__ import annotations

import asyncio
import contextlib
from collections.abc import AsyncIterator
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from sitl_stub.process import Stub, open_stub
from tests.stub.conftest import HOME, Gcs, open_udp_gcs, wait_state

M = mavlink2
OFFBOARD = (M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 6, 0)
SPEEDUP = 5.0


@contextlib.asynccontextmanager
async def px4(**kw: object) -> AsyncIterator[tuple[Gcs, Stub]]:
    async with open_udp_gcs() as gcs, open_stub(
        autopilot="px4", gcs=f"udpout:127.0.0.1:{gcs.port}", speedup=SPEEDUP, fast_boot=True,
        home=HOME, **kw,  # type: ignore[arg-type]
    ) as stub:  # fmt: skip
        await gcs.wait_msg(1, "HOME_POSITION")
        yield gcs, stub


@contextlib.asynccontextmanager
async def streaming(gcs: Gcs, x: float, y: float, z: float) -> AsyncIterator[list[float]]:
    """Stream a LOCAL_NED position setpoint at 20 Hz wall time until the block ends."""
    target = [x, y, z]

    async def loop() -> None:
        while True:
            gcs.position_local(1, M.MAV_FRAME_LOCAL_NED, *target)
            gcs.heartbeat(1)
            await asyncio.sleep(0.05)

    task = asyncio.create_task(loop(), name="test.setpoints")
    try:
        yield target
    finally:
        task.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            await task


async def receiving_setpoints(stub: Stub) -> None:
    await wait_state(stub, 1, lambda s: (age := s["setpoint_age_s"]) is not None and age < 0.5)


async def test_px4_streams_its_default_telemetry_without_being_asked() -> None:
    async with px4() as (gcs, _):
        for name in ("GLOBAL_POSITION_INT", "SYS_STATUS", "EXTENDED_SYS_STATE", "ATTITUDE"):
            await gcs.wait_msg(1, name)
        hb = gcs.latest[1]["HEARTBEAT"]
        assert hb.autopilot == M.MAV_AUTOPILOT_PX4
        assert hb.custom_mode == (4 << 16) | (3 << 24)  # AUTO.LOITER


async def test_px4_refuses_offboard_until_setpoints_stream() -> None:
    async with px4() as (gcs, stub):
        result = await gcs.command(1, M.MAV_CMD_DO_SET_MODE, *OFFBOARD)
        assert result == M.MAV_RESULT_TEMPORARILY_REJECTED
        async with streaming(gcs, 0, 0, -5):
            await receiving_setpoints(stub)
            assert await gcs.command(1, M.MAV_CMD_DO_SET_MODE, *OFFBOARD) == M.MAV_RESULT_ACCEPTED
            assert (await stub.query(1))["mode"] == "OFFBOARD"


async def test_px4_offboard_flies_to_the_streamed_local_setpoint() -> None:
    async with px4() as (gcs, stub), streaming(gcs, 10.0, -5.0, -8.0):
        await receiving_setpoints(stub)
        assert await gcs.command(1, M.MAV_CMD_DO_SET_MODE, *OFFBOARD) == M.MAV_RESULT_ACCEPTED
        assert await gcs.command(1, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
        await gcs.wait_for(lambda: gcs.rel_alt_m(1) > 7.5, timeout_s=15)

        def arrived(s: dict[str, Any]) -> bool:
            n, e, d = s["local_ned_m"]
            return abs(n - 10) < 0.5 and abs(e + 5) < 0.5 and abs(d + 8) < 0.5

        await wait_state(stub, 1, arrived, timeout_s=15)


async def test_px4_leaves_offboard_when_setpoints_stop() -> None:
    async with px4() as (gcs, stub):
        async with streaming(gcs, 0.0, 0.0, -5.0):
            await receiving_setpoints(stub)
            await gcs.command(1, M.MAV_CMD_DO_SET_MODE, *OFFBOARD)
            await gcs.command(1, M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
            await gcs.wait_for(lambda: gcs.rel_alt_m(1) > 4.0, timeout_s=15)
        text = await gcs.wait_text(1, "offboard", timeout_s=5)
        assert "Hold" in text
        state = await stub.query(1)
        assert state["mode"] == "AUTO.LOITER" and state["armed"] and state["in_air"]


async def test_px4_takeoff_climbs_to_mis_takeoff_alt_then_holds() -> None:
    async with px4() as (gcs, stub):
        assert await gcs.command(1, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
        nan = float("nan")
        result = await gcs.command(1, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, nan, nan, nan, nan)
        assert result == M.MAV_RESULT_ACCEPTED
        assert (await stub.query(1))["mode"] == "AUTO.TAKEOFF"
        await gcs.wait_text(1, "Takeoff complete", timeout_s=15)
        state = await stub.query(1)
        assert state["mode"] == "AUTO.LOITER"
        assert abs(state["alt_m"] - 2.5) < 0.4


async def test_px4_lands_and_disarms_itself_after_touchdown() -> None:
    async with px4() as (gcs, stub):
        await gcs.command(1, M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        await gcs.command(1, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, HOME[2] + 6.0)
        await gcs.wait_for(lambda: gcs.rel_alt_m(1) > 5.5, timeout_s=15)
        assert await gcs.command(1, M.MAV_CMD_NAV_LAND) == M.MAV_RESULT_ACCEPTED
        await gcs.wait_text(1, "Landing detected", timeout_s=30)
        assert gcs.armed(1)  # COM_DISARM_LAND: 2 s later
        await gcs.wait_for(lambda: not gcs.armed(1), timeout_s=5)
        assert (await stub.query(1))["alt_m"] == 0.0


async def test_px4_disarms_10s_after_arming_without_takeoff() -> None:
    async with px4() as (gcs, stub):
        await gcs.command(1, M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        start = (await stub.query(1))["sim_time_s"]
        await gcs.wait_for(lambda: gcs.armed(1))
        await gcs.wait_for(lambda: not gcs.armed(1), timeout_s=10)
        elapsed = (await stub.query(1))["sim_time_s"] - start
        assert 9.5 < elapsed < 11.5


async def test_px4_arming_before_position_estimate_is_refused_with_prearm_text() -> None:
    async with (
        open_udp_gcs() as gcs,
        open_stub(autopilot="px4", gcs=f"udpout:127.0.0.1:{gcs.port}", speedup=1.0, home=HOME),
    ):  # realistic boot: no position for the first seconds
        await gcs.wait_msg(1, "HEARTBEAT")
        result = await gcs.command(1, M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        assert result == M.MAV_RESULT_TEMPORARILY_REJECTED
        assert (await gcs.wait_text(1, "PreArm:")).startswith("PreArm: ")
