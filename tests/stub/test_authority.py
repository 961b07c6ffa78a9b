"""Who else commands the vehicle: an RC pilot, and the autopilot's own failsafes, chosen
by the real parameters with the real defaults (issue 14)."""

from __future__ import annotations

import asyncio
import contextlib
import itertools
import math
from collections.abc import AsyncIterator
from typing import Any

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from sitl_stub.process import Stub, open_stub
from tests.stub.conftest import (
    HOME,
    Gcs,
    open_tcp_gcs,
    open_udp_gcs,
    sim_wait,
    sim_wait_state,
    wait_state,
)

M = mavlink2
GUIDED = 4
OFFBOARD = (M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 6, 0)


@contextlib.asynccontextmanager
async def flying(
    autopilot: str, *params: str, speedup: float = 10.0
) -> AsyncIterator[tuple[Gcs, Stub]]:
    """One vehicle at 10 m, in GUIDED (ArduPilot) or OFFBOARD with a setpoint stream
    (PX4), with a GCS heartbeat going; the stream and heartbeat stop when the block ends."""
    extra = tuple(a for p in params for a in ("--param", p))
    async with open_udp_gcs() as gcs, open_stub(
        autopilot=autopilot, gcs=f"udpout:127.0.0.1:{gcs.port}", speedup=speedup,
        fast_boot=True, home=HOME, extra_args=extra,
    ) as stub:  # fmt: skip
        await gcs.wait_msg(1, "HEARTBEAT")
        gcs.request_streams(1)
        await wait_state(stub, 1, lambda s: s["position_ok"])
        beat = asyncio.create_task(_beat(gcs, autopilot == "px4"), name="test.beat")
        try:
            if autopilot == "px4":
                await wait_state(stub, 1, lambda s: s["setpoint_age_s"] is not None)
                assert await gcs.command(1, M.MAV_CMD_DO_SET_MODE, *OFFBOARD) == 0
            else:
                assert await gcs.command(1, M.MAV_CMD_DO_SET_MODE, 1, GUIDED) == 0
            assert await gcs.command(1, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
            if autopilot == "ardupilot":
                await gcs.command(1, M.MAV_CMD_NAV_TAKEOFF, *[0] * 6, 10.0)
            await wait_state(stub, 1, lambda s: s["alt_m"] > 9.5, timeout_s=20)
            yield gcs, stub
        finally:
            beat.cancel()


async def _beat(gcs: Gcs, setpoints: bool) -> None:
    while True:
        gcs.heartbeat(1)
        if setpoints:
            gcs.position_local(1, M.MAV_FRAME_LOCAL_NED, 0.0, 0.0, -10.0)
        await asyncio.sleep(0.02)


async def stop_talking(gcs: Gcs) -> None:
    """Cancel the heartbeat/setpoint task of `flying` (the link to the GCS is lost)."""
    for task in asyncio.all_tasks():
        if task.get_name() == "test.beat":
            task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await task


@pytest.mark.parametrize(("autopilot", "mode", "back"), [
    ("ardupilot", "LOITER", "GUIDED"),
    ("px4", "POSCTL", "OFFBOARD"),
])  # fmt: skip
async def test_rc_pilot_takes_the_vehicle_holds_there_and_hands_back(
    autopilot: str, mode: str, back: str
) -> None:
    async with flying(autopilot) as (_, stub):
        taken = await stub.fault(1, "pilot", duration_s=6.0)
        assert taken["applied"] == "pilot"
        held = await wait_state(stub, 1, lambda s: s["mode"] == mode)
        assert held["rc_present"] and held["failsafe"] is None
        later = await sim_wait_state(stub, 2.0)
        assert later["mode"] == mode
        assert math.dist(held["local_ned_m"], later["local_ned_m"]) < 1.0  # sticks centred
        await wait_state(stub, 1, lambda s: s["mode"] == back, timeout_s=10)


async def test_px4_position_mode_needs_rc_and_offboard_loss_falls_back_to_hold_without() -> None:
    async with flying("px4") as (gcs, stub):
        refused = await gcs.command(
            1, M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 3
        )
        assert refused == M.MAV_RESULT_TEMPORARILY_REJECTED
        await stop_talking(gcs)
        state = await wait_state(stub, 1, lambda s: s["failsafe"] == "offboard_lost")
        assert state["mode"] == "AUTO.LOITER"  # COM_OBL_RC_ACT 0: Position, no RC: Hold
        await gcs.wait_text(1, "switching to Hold")


async def test_px4_offboard_loss_with_an_rc_link_takes_position_mode() -> None:
    async with flying("px4") as (gcs, stub):
        await stub.fault(1, "pilot", mode="OFFBOARD")  # an RC link, mode switch unchanged
        await wait_state(stub, 1, lambda s: s["rc_present"])
        await stop_talking(gcs)
        state = await wait_state(stub, 1, lambda s: s["failsafe"] == "offboard_lost")
        assert state["mode"] == "POSCTL"
        await gcs.wait_text(1, "switching to Position")


@pytest.mark.parametrize(("autopilot", "params", "trigger", "mode", "reason"), [
    ("ardupilot", ("BATT_FS_LOW_ACT=3",), "battery", "SMART_RTL", "battery_low"),
    ("ardupilot", ("BATT_FS_LOW_ACT=7",), "battery", "BRAKE", "battery_low"),
    ("ardupilot", ("BATT_FS_CRT_ACT=1", "BATT_LOW_MAH=0"), "battery", "LAND", "battery_critical"),
    ("ardupilot", ("FS_GCS_ENABLE=3",), "link", "SMART_RTL", "gcs"),
    ("ardupilot", ("FS_GCS_ENABLE=7",), "link", "BRAKE", "gcs"),
    ("ardupilot", ("FS_GCS_ENABLE=5",), "link", "LAND", "gcs"),
    ("px4", ("COM_LOW_BAT_ACT=1",), "battery", "AUTO.RTL", "battery"),
    ("px4", ("NAV_DLL_ACT=1", "COM_OF_LOSS_T=60"), "link", "AUTO.LOITER", "gcs"),
    ("px4", ("NAV_DLL_ACT=2", "COM_OF_LOSS_T=60"), "link", "AUTO.RTL", "gcs"),
])  # fmt: skip
async def test_autopilot_failsafe_takes_the_mode_its_parameters_choose(
    autopilot: str, params: tuple[str, ...], trigger: str, mode: str, reason: str
) -> None:
    async with flying(autopilot, *params) as (gcs, stub):
        if trigger == "battery":
            await stub.fault(1, "battery_drain", factor=300.0)
        else:
            await stop_talking(gcs)
        state = await wait_state(stub, 1, lambda s: s["failsafe"] is not None, timeout_s=20)
        # A fast drain may pass the low and critical levels between two queries.
        assert state["failsafe"].startswith(reason) and state["mode"] == mode


@pytest.mark.parametrize("autopilot", ["ardupilot", "px4"])
async def test_with_the_real_defaults_battery_and_link_loss_only_warn(autopilot: str) -> None:
    params = ("COM_OF_LOSS_T=60",) if autopilot == "px4" else ()
    async with flying(autopilot, *params) as (gcs, stub):
        mode = (await stub.query(1))["mode"]
        await stub.fault(1, "battery_drain", factor=300.0)
        await stop_talking(gcs)
        state = await wait_state(stub, 1, lambda s: s["battery_pct"] < 5.0, timeout_s=20)
        state = await sim_wait_state(stub, 12.0)  # past COM_DL_LOSS_T and FS_GCS_TIMEOUT
        assert state["mode"] == mode and state["failsafe"] is None
        await gcs.wait_text(1, "attery")  # the warning still goes out


async def test_vehicle_falls_silent_when_it_turns_home() -> None:
    async with flying("ardupilot") as (gcs, stub):
        await stub.fault(1, "silence_on_return", duration_s=30.0)
        assert not (await sim_wait_state(stub, 1.0))["silent"]
        assert await gcs.command(1, M.MAV_CMD_NAV_RETURN_TO_LAUNCH) == M.MAV_RESULT_ACCEPTED
        state = await wait_state(stub, 1, lambda s: s["silent"])
        assert state["mode"] == "RTL"
        await sim_wait(stub, 0.5)
        n = sum(gcs.counts[1].values())
        await sim_wait(stub, 3.0)
        assert sum(gcs.counts[1].values()) == n


async def test_second_vehicle_claims_a_sysid_in_use_from_another_address() -> None:
    async with open_udp_gcs() as gcs, open_stub(
        autopilot="px4", gcs=f"udpout:127.0.0.1:{gcs.port}", speedup=5.0, fast_boot=True,
        home=HOME,
    ) as stub:  # fmt: skip
        await gcs.wait_msg(1, "HEARTBEAT")
        sources: dict[object, list[int]] = {}
        original = gcs.feed

        def feed(key: object, data: bytes) -> None:
            # Which address each sysid-1 HEARTBEAT came from, with its sequence number.
            for frame in gcs.codec(("raw", key)).parse_buffer(data) or []:
                if frame.get_type() == "HEARTBEAT" and frame.get_srcSystem() == 1:
                    sources.setdefault(key, []).append(frame.get_seq())
            original(key, data)

        gcs.feed = feed  # type: ignore[method-assign]
        result = await stub.fault(1, "duplicate")
        assert result["endpoint"] != stub.endpoint(1)
        await gcs.wait_for(lambda: len(sources) == 2 and all(len(s) >= 3 for s in sources.values()))
        first, second = sources.values()
        assert first != second  # two sequence streams, not one
        assert (await stub.stats())["vehicles"] == 2


async def test_mavlink1_vehicle_sends_v1_only_and_ignores_v2() -> None:
    async with open_udp_gcs() as gcs, open_stub(
        autopilot="ardupilot", gcs=f"udpout:127.0.0.1:{gcs.port}", speedup=5.0, fast_boot=True,
        home=HOME, extra_args=("--mavlink1", "1"),
    ) as stub:  # fmt: skip
        magics: set[int] = set()
        original = gcs.feed

        def feed(key: object, data: bytes) -> None:
            magics.add(data[0])
            original(key, data)

        gcs.feed = feed  # type: ignore[method-assign]
        await gcs.wait_msg(1, "HEARTBEAT")
        await wait_state(stub, 1, lambda s: s["position_ok"] and s["mavlink1"])
        with pytest.raises(TimeoutError):  # our codec speaks MAVLink 2: unheard
            await gcs.command(1, M.MAV_CMD_DO_SET_MODE, 1, GUIDED, timeout_s=1.0)
        assert (await stub.query(1))["rejected_v2"] >= 1
        key = gcs._where[1]
        msg = M.MAVLink_command_long_message(1, 1, M.MAV_CMD_DO_SET_MODE, 0, 1, 4, 0, 0, 0, 0, 0)
        gcs._send_raw[key](msg.pack(gcs.codec(key), force_mavlink1=True))
        await wait_state(stub, 1, lambda s: s["mode"] == "GUIDED")
        assert magics == {0xFE}


async def test_duplicate_on_tcp_is_a_second_sequence_stream_on_the_same_connection() -> None:
    async with open_stub(
        autopilot="ardupilot", listen="tcp:127.0.0.1:0", speedup=5.0, fast_boot=True, home=HOME
    ) as stub, open_tcp_gcs([stub.endpoint(1)]) as gcs:  # fmt: skip
        seqs: list[int] = []
        original = gcs.feed

        def feed(key: object, data: bytes) -> None:
            for frame in gcs.codec(("raw", key)).parse_buffer(data) or []:
                if frame.get_srcSystem() == 1 and frame.get_type() != "BAD_DATA":
                    seqs.append(frame.get_seq())
            original(key, data)

        gcs.feed = feed  # type: ignore[method-assign]
        await gcs.wait_msg(1, "HEARTBEAT")
        await sim_wait(stub, 2.0)
        assert all((b - a) % 256 == 1 for a, b in itertools.pairwise(seqs))
        result = await stub.fault(1, "duplicate")
        assert result["endpoint"] == stub.endpoint(1)
        n = len(seqs)
        await sim_wait(stub, 3.0)
        later = seqs[n:]
        assert any((b - a) % 256 != 1 for a, b in itertools.pairwise(later))


async def test_smart_rtl_flies_home_along_the_path_it_came() -> None:
    async with flying("ardupilot") as (gcs, stub):
        s0 = await stub.query(1)
        for north_m, east_m in ((30.0, 0.0), (30.0, 30.0)):
            lat = s0["lat_deg"] + north_m / 111_319.49
            lon = s0["lon_deg"] + east_m / (111_319.49 * math.cos(math.radians(HOME[0])))
            gcs.position_global(1, lat, lon, 10.0)
            await wait_state(
                stub, 1,
                lambda s, n=north_m, e=east_m: math.hypot(
                    s["north_m"] - s0["north_m"] - n, s["east_m"] - s0["east_m"] - e
                ) < 1.0,
            )  # fmt: skip
        assert await gcs.command(1, M.MAV_CMD_DO_SET_MODE, 1, 21) == M.MAV_RESULT_ACCEPTED
        closest = [math.inf]

        def home_and_down(s: dict[str, Any]) -> bool:
            corner = math.hypot(s["north_m"] - s0["north_m"] - 30.0, s["east_m"] - s0["east_m"])
            closest[0] = min(closest[0], corner)
            return not s["armed"]

        state = await wait_state(stub, 1, home_and_down, timeout_s=30)
        assert closest[0] < 2.0  # by the corner it turned at, not straight across
        assert math.hypot(state["north_m"] - s0["north_m"], state["east_m"] - s0["east_m"]) < 1.5
        assert state["mode"] == "SMART_RTL" and state["alt_m"] == 0.0
