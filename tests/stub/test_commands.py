"""DO_REPOSITION, COMMAND_INT, geofence, POSITION_TARGET_* on request, PX4 SET_MODE."""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from sitl_stub.process import open_stub
from tests.stub.conftest import HOME, open_udp_gcs, sim_wait, wait_state

M = mavlink2
DEG_PER_M = 1 / 111_319.5


async def test_ardupilot_do_reposition_as_command_int_flies_there_in_guided() -> None:
    async with (
        open_udp_gcs() as gcs,
        open_stub(
            gcs=f"udpout:127.0.0.1:{gcs.port}", speedup=10.0, fast_boot=True, home=HOME
        ) as stub,
    ):
        await gcs.wait_msg(1, "HEARTBEAT")
        await wait_state(stub, 1, lambda s: s["position_ok"])
        await gcs.command(1, M.MAV_CMD_DO_SET_MODE, 1, 4)
        await gcs.command(1, M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        await gcs.command(1, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 5)
        await wait_state(stub, 1, lambda s: s["alt_m"] > 4.5)
        lat, lon = HOME[0] + 25 * DEG_PER_M, HOME[1]
        gcs.send(1, M.MAVLink_command_int_message(
            1, 1, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, M.MAV_CMD_DO_REPOSITION, 0, 0,
            -1, M.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE, 0, math.nan,
            int(lat * 1e7), int(lon * 1e7), 12.0,
        ))  # fmt: skip
        await gcs.wait_for(lambda: any(a.command == M.MAV_CMD_DO_REPOSITION for a in gcs.acks[1]))
        assert gcs.acks[1][-1].result == M.MAV_RESULT_ACCEPTED
        state = await wait_state(
            stub,
            1,
            lambda s: abs(s["north_m"] - 25) < 0.5 and abs(s["alt_m"] - 12) < 0.5,
            timeout_s=15,
        )
        assert state["mode"] == "GUIDED"


async def test_px4_set_mode_message_and_reposition_hold_at_a_new_point() -> None:
    async with open_udp_gcs() as gcs, open_stub(
        autopilot="px4", gcs=f"udpout:127.0.0.1:{gcs.port}", speedup=5.0, fast_boot=True,
        home=HOME,
    ) as stub:  # fmt: skip
        await gcs.wait_msg(1, "HOME_POSITION")
        await gcs.command(1, M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        await gcs.command(1, M.MAV_CMD_NAV_TAKEOFF, *[math.nan] * 7)
        await wait_state(stub, 1, lambda s: s["mode"] == "AUTO.LOITER", timeout_s=15)
        lat = HOME[0] + 10 * DEG_PER_M
        result = await gcs.command(
            1, M.MAV_CMD_DO_REPOSITION, -1, 1, 0, math.nan, lat, HOME[1], HOME[2] + 6.0
        )
        assert result == M.MAV_RESULT_ACCEPTED
        await wait_state(
            stub,
            1,
            lambda s: abs(s["north_m"] - 10) < 0.5 and abs(s["alt_m"] - 6) < 0.5,
            timeout_s=15,
        )
        rtl = (4 << 16) | (5 << 24)
        gcs.send(1, M.MAVLink_set_mode_message(1, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, rtl))
        await gcs.wait_for(lambda: gcs.mode(1) == rtl)
        assert gcs.acks[1][-1].command == M.MAV_CMD_DO_SET_MODE


async def test_geofence_breach_turns_the_vehicle_home() -> None:
    async with (
        open_udp_gcs() as gcs,
        open_stub(
            gcs=f"udpout:127.0.0.1:{gcs.port}", speedup=10.0, fast_boot=True, home=HOME
        ) as stub,
    ):
        await gcs.wait_msg(1, "HEARTBEAT")
        for name, value in (("FENCE_ENABLE", 1.0), ("FENCE_RADIUS", 30.0)):
            gcs.send(
                1, M.MAVLink_param_set_message(1, 1, name.encode(), value, M.MAV_PARAM_TYPE_REAL32)
            )
        await gcs.wait_for(lambda: gcs.params[1].get("FENCE_RADIUS") == 30.0)
        await wait_state(stub, 1, lambda s: s["position_ok"])
        await gcs.command(1, M.MAV_CMD_DO_SET_MODE, 1, 4)
        await gcs.command(1, M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        await gcs.command(1, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 5)
        await wait_state(stub, 1, lambda s: s["alt_m"] > 4.5)
        gcs.position_global(1, HOME[0] + 80 * DEG_PER_M, HOME[1], 5.0)
        state = await wait_state(stub, 1, lambda s: s["failsafe"] == "fence", timeout_s=15)
        assert state["mode"] == "RTL" and 29.0 < state["north_m"] < 40.0
        await gcs.wait_text(1, "Fence breached")


@pytest.mark.parametrize(
    ("msg_id", "name"),
    [
        (M.MAVLINK_MSG_ID_POSITION_TARGET_GLOBAL_INT, "POSITION_TARGET_GLOBAL_INT"),
        (M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED, "POSITION_TARGET_LOCAL_NED"),
    ],
)
async def test_position_target_is_reported_when_requested(msg_id: int, name: str) -> None:
    async with open_udp_gcs() as gcs, open_stub(
        autopilot="px4", gcs=f"udpout:127.0.0.1:{gcs.port}", speedup=5.0, fast_boot=True,
        home=HOME,
    ) as stub:  # fmt: skip
        await gcs.wait_msg(1, "HOME_POSITION")
        await sim_wait(stub, 0.5)
        assert name not in gcs.latest[1]
        assert await gcs.command(1, M.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, 100_000) == 0
        await gcs.command(1, M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        await gcs.command(1, M.MAV_CMD_NAV_TAKEOFF, *[math.nan] * 6, HOME[2] + 4.0)
        await wait_state(stub, 1, lambda s: s["mode"] == "AUTO.TAKEOFF")
        target = await gcs.wait_for(
            lambda: (
                (m := gcs.latest[1].get(name)) is not None
                and abs(getattr(m, "alt", -getattr(m, "z", 0.0)) - 4.0) < 0.1
                and m
            )
        )
        assert target.coordinate_frame in (
            M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
            M.MAV_FRAME_LOCAL_NED,
        )


async def test_vehicles_report_local_positions_about_their_own_boot_points() -> None:
    async with open_udp_gcs() as gcs, open_stub(
        vehicles=2, autopilot="px4", gcs=f"udpout:127.0.0.1:{gcs.port}", speedup=5.0,
        fast_boot=True, home=HOME, spacing_m=20.0,
    ):  # fmt: skip
        names = ("LOCAL_POSITION_NED", "GLOBAL_POSITION_INT")
        await gcs.wait_for(lambda: all(n in gcs.latest[s] for s in (1, 2) for n in names))
        a, b = gcs.latest[1]["LOCAL_POSITION_NED"], gcs.latest[2]["LOCAL_POSITION_NED"]
        assert (a.x, a.y) == pytest.approx((0.0, 0.0)) and (b.x, b.y) == pytest.approx((0.0, 0.0))
        ga, gb = gcs.latest[1]["GLOBAL_POSITION_INT"], gcs.latest[2]["GLOBAL_POSITION_INT"]
        east_m = (gb.lon - ga.lon) / 1e7 * 111_319.5 * math.cos(math.radians(HOME[0]))
        assert east_m == pytest.approx(20.0, abs=0.1)


async def test_wind_gust_flag_makes_a_hovering_vehicle_wander_a_little() -> None:
    async with open_udp_gcs() as gcs, open_stub(
        autopilot="px4", gcs=f"udpout:127.0.0.1:{gcs.port}", speedup=10.0, fast_boot=True,
        home=HOME, extra_args=("--wind-gust", "2.0"),
    ) as stub:  # fmt: skip
        await gcs.wait_msg(1, "HOME_POSITION")
        await gcs.command(1, M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        await gcs.command(1, M.MAV_CMD_NAV_TAKEOFF, *[math.nan] * 6, HOME[2] + 10.0)
        hold = await wait_state(stub, 1, lambda s: s["mode"] == "AUTO.LOITER", timeout_s=15)
        offsets = []
        for _ in range(10):
            await sim_wait(stub, 1.0)
            s = await stub.query(1)
            offsets.append(math.hypot(s["north_m"] - hold["north_m"], s["east_m"] - hold["east_m"]))
        assert max(offsets) > 0.02
        assert max(offsets) < 3.0
