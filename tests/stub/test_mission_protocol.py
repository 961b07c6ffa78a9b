"""The mission protocol for geofence and rally plans, and what the vehicle does with them.

A plain pymavlink ground station over real UDP: it answers MISSION_REQUEST_INT as a
GCS does, reads the plans back, clears them, and flies a vehicle out of its fence.
"""

from __future__ import annotations

import asyncio
import math
from typing import Any

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from sitl_stub.process import open_stub
from tests.stub.conftest import HOME, Gcs, open_udp_gcs, wait_state
from tests.stub.test_ardupilot import ardupilot, take_off

M = mavlink2
FENCE, RALLY = M.MAV_MISSION_TYPE_FENCE, M.MAV_MISSION_TYPE_RALLY
INCL, EXCL = (
    M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
    M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION,
)
M_PER_DEG = 111_320.0


def ring(north_m: float, east_m: float, half_m: float) -> list[tuple[int, int]]:
    """A square about (north_m, east_m) from HOME, as MISSION_ITEM_INT lat/lon."""
    lat0, lon0 = HOME[0], HOME[1]
    k = M_PER_DEG * math.cos(math.radians(lat0))
    return [
        (round((lat0 + (north_m + dn) / M_PER_DEG) * 1e7), round((lon0 + (east_m + de) / k) * 1e7))
        for dn, de in ((-half_m, -half_m), (-half_m, half_m), (half_m, half_m), (half_m, -half_m))
    ]


def fence_items(sysid: int) -> list[Any]:
    items = []
    for command, square in ((INCL, ring(0, 0, 60)), (EXCL, ring(30, 30, 10))):
        for lat, lon in square:
            items.append((command, M.MAV_FRAME_GLOBAL_INT, float(len(square)), lat, lon, 0.0))
    return [
        M.MAVLink_mission_item_int_message(
            sysid, 1, seq, frame, command, 0, 1, p1, 0, 0, 0, lat, lon, z, FENCE
        )
        for seq, (command, frame, p1, lat, lon, z) in enumerate(items)
    ]


def acks(gcs: Gcs, sysid: int, mission_type: int) -> list[int]:
    return [
        int(m.type)
        for m in gcs.missions[sysid]
        if m.get_type() == "MISSION_ACK" and m.mission_type == mission_type
    ]


async def upload(gcs: Gcs, sysid: int, items: list[Any], mission_type: int = FENCE) -> int:
    """Answer each MISSION_REQUEST_INT with its item, until the MISSION_ACK; its result."""
    start = len(gcs.missions[sysid])
    gcs.send(sysid, M.MAVLink_mission_count_message(sysid, 1, len(items), mission_type))
    answered = 0
    while True:
        msg = await gcs.wait_for(lambda k=start + answered: gcs.missions[sysid][k:][:1])
        answered += 1
        if msg[0].get_type() == "MISSION_ACK":
            return int(msg[0].type)
        if msg[0].get_type() == "MISSION_REQUEST_INT":
            gcs.send(sysid, items[msg[0].seq])


async def download(gcs: Gcs, sysid: int, mission_type: int = FENCE) -> list[Any]:
    start = len(gcs.missions[sysid])
    gcs.send(sysid, M.MAVLink_mission_request_list_message(sysid, 1, mission_type))
    count = await gcs.wait_for(
        lambda: next(
            (m for m in gcs.missions[sysid][start:] if m.get_type() == "MISSION_COUNT"), None
        )
    )
    got = []
    for seq in range(count.count):
        mark = len(gcs.missions[sysid])
        gcs.send(sysid, M.MAVLink_mission_request_int_message(sysid, 1, seq, mission_type))
        got.append(
            await gcs.wait_for(
                lambda k=mark: next(
                    (m for m in gcs.missions[sysid][k:] if m.get_type() == "MISSION_ITEM_INT"),
                    None,
                )
            )
        )
    gcs.send(sysid, M.MAVLink_mission_ack_message(sysid, 1, M.MAV_MISSION_ACCEPTED, mission_type))
    return got


def fields(msg: Any) -> tuple[int, float, int, int]:
    return (int(msg.command), float(msg.param1), int(msg.x), int(msg.y))


@pytest.mark.parametrize("autopilot", ["ardupilot", "px4"])
async def test_a_fence_uploaded_reads_back_as_sent_and_clears(autopilot: str) -> None:
    async with (
        open_udp_gcs() as gcs,
        open_stub(
            autopilot=autopilot, gcs=f"udpout:127.0.0.1:{gcs.port}", fast_boot=True, home=HOME
        ),
    ):
        await gcs.wait_msg(1, "HEARTBEAT")
        assert await download(gcs, 1) == []  # a stock autopilot holds no fence: COUNT 0
        items = fence_items(1)
        assert await upload(gcs, 1, items) == M.MAV_MISSION_ACCEPTED
        assert [fields(m) for m in await download(gcs, 1)] == [fields(m) for m in items]
        gcs.send(1, M.MAVLink_mission_clear_all_message(1, 1, FENCE))
        await gcs.wait_for(lambda: len(acks(gcs, 1, FENCE)) == 2)
        assert acks(gcs, 1, FENCE)[-1] == M.MAV_MISSION_ACCEPTED
        assert await download(gcs, 1) == []


async def test_bad_plans_get_the_mission_result_that_names_what_is_wrong() -> None:
    async with ardupilot() as (gcs, _):
        items = fence_items(1)
        cut = [*items[:2], *items[4:]]  # a two-vertex polygon claiming four
        for seq, m in enumerate(cut):
            m.seq = seq
        assert await upload(gcs, 1, cut) == M.MAV_MISSION_ERROR
        rally = [
            M.MAVLink_mission_item_int_message(
                1, 1, 0, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, M.MAV_CMD_NAV_WAYPOINT,
                0, 1, 0, 0, 0, 0, 0, 0, 10, RALLY,
            )
        ]  # fmt: skip
        assert await upload(gcs, 1, rally, RALLY) == M.MAV_MISSION_UNSUPPORTED
        local = fence_items(1)
        local[0].frame = M.MAV_FRAME_LOCAL_NED
        assert await upload(gcs, 1, local) == M.MAV_MISSION_UNSUPPORTED_FRAME
        assert await download(gcs, 1) == []  # nothing half-stored


async def test_an_item_lost_on_the_way_is_asked_for_again() -> None:
    async with ardupilot(extra_args=("--mission-drop", "1")) as (gcs, _):
        items = fence_items(1)
        assert await upload(gcs, 1, items) == M.MAV_MISSION_ACCEPTED
        requests = [m.seq for m in gcs.missions[1] if m.get_type() == "MISSION_REQUEST_INT"]
        assert requests == sorted(requests) and all(requests.count(s) == 2 for s in range(8))


async def test_an_upload_left_half_done_is_cancelled() -> None:
    async with ardupilot() as (gcs, _):
        gcs.send(1, M.MAVLink_mission_count_message(1, 1, 4, FENCE))
        await gcs.wait_for(lambda: acks(gcs, 1, FENCE), timeout_s=5)
        assert acks(gcs, 1, FENCE) == [M.MAV_MISSION_OPERATION_CANCELLED]
        assert "Fence upload timeout" in await gcs.wait_text(1, "upload timeout")


async def test_a_corrupting_vehicle_reads_back_a_different_fence() -> None:
    async with ardupilot(extra_args=("--mission-corrupt", "1")) as (gcs, _):
        items = fence_items(1)
        assert await upload(gcs, 1, items) == M.MAV_MISSION_ACCEPTED
        back = await download(gcs, 1)
        assert fields(back[1]) != fields(items[1]) and fields(back[0]) == fields(items[0])


@pytest.mark.parametrize(
    ("autopilot", "params", "mode"),
    [
        ("ardupilot", ("FENCE_ENABLE=1",), "RTL"),  # FENCE_ACTION 1 by default
        ("ardupilot", ("FENCE_ENABLE=1", "FENCE_ACTION=2"), "LAND"),
        ("px4", (), "AUTO.LOITER"),  # GF_ACTION 2 (Hold) by default, no enable parameter
    ],
)
async def test_flying_out_of_the_fence_takes_the_breach_action(
    autopilot: str, params: tuple[str, ...], mode: str
) -> None:
    extra = tuple(arg for p in params for arg in ("--param", p))
    if autopilot == "px4":
        extra += ("--param", "COM_OF_LOSS_T=5")  # our test GCS streams setpoints slowly
    async with (
        open_udp_gcs() as gcs,
        open_stub(
            autopilot=autopilot, gcs=f"udpout:127.0.0.1:{gcs.port}", fast_boot=True, home=HOME,
            speedup=10.0, extra_args=extra,
        ) as stub,
    ):  # fmt: skip
        await gcs.wait_msg(1, "HEARTBEAT")
        assert await upload(gcs, 1, fence_items(1)) == M.MAV_MISSION_ACCEPTED
        if autopilot == "px4":
            await _px4_offboard(gcs, stub)
        else:
            await take_off(gcs, stub)
        lat, lon = ring(100, 0, 0)[0]  # 100 m north: 40 m beyond the fence
        for _ in range(200):
            gcs.position_global(1, lat * 1e-7, lon * 1e-7, 10.0)
            truth = await stub.query(1)
            if truth["failsafe"] == "fence":
                break
            await asyncio.sleep(0.05)
        assert truth["failsafe"] == "fence" and truth["mode"] == mode
        assert 55.0 < truth["north_m"] < 75.0  # caught at the edge, not where it was sent


async def _px4_offboard(gcs: Gcs, stub: Any) -> None:
    await wait_state(stub, 1, lambda s: s["position_ok"])
    for _ in range(10):
        gcs.position_global(1, HOME[0], HOME[1], 10.0)
        await asyncio.sleep(0.02)
    offboard = (M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 6, 0)
    assert await gcs.command(1, M.MAV_CMD_DO_SET_MODE, *offboard) == M.MAV_RESULT_ACCEPTED
    assert await gcs.command(1, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
    for _ in range(200):
        gcs.position_global(1, HOME[0], HOME[1], 10.0)
        if (await stub.query(1))["alt_m"] > 9.0:
            return
        await asyncio.sleep(0.05)
    raise AssertionError("PX4 did not climb")
