"""Each fault, seen from the GCS side of a real socket."""

from __future__ import annotations

import asyncio
import contextlib
import math
import time
from collections.abc import AsyncIterator

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from sitl_stub.faults import Fault, parse_scheduled
from sitl_stub.process import Stub, StubError, open_stub
from tests.stub.conftest import HOME, Gcs, open_udp_gcs, sim_wait, wait_state

M = mavlink2
SPEEDUP = 5.0


@contextlib.asynccontextmanager
async def px4(*extra: str, vehicles: int = 1) -> AsyncIterator[tuple[Gcs, Stub]]:
    async with open_udp_gcs() as gcs, open_stub(
        vehicles=vehicles, autopilot="px4", gcs=f"udpout:127.0.0.1:{gcs.port}",
        speedup=SPEEDUP, fast_boot=True, home=HOME, extra_args=extra, seed=3,
    ) as stub:  # fmt: skip
        await gcs.wait_msg(1, "HOME_POSITION")
        yield gcs, stub


async def fly_up(gcs: Gcs, stub: Stub, alt_m: float = 10.0) -> None:
    assert await gcs.command(1, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
    nan = math.nan
    await gcs.command(1, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, nan, nan, nan, HOME[2] + alt_m)
    await wait_state(stub, 1, lambda s: s["mode"] == "AUTO.LOITER", timeout_s=20)


async def test_outgoing_loss_drops_about_that_share_of_packets() -> None:
    async with px4("--loss-out-pct", "50") as (gcs, stub):
        await sim_wait(stub, 5.0)
        s = await stub.query(1)
    total = s["dropped_out"] + sum(gcs.counts[1].values())
    assert 0.35 < s["dropped_out"] / total < 0.65


async def test_incoming_loss_of_everything_means_no_command_is_answered() -> None:
    async with px4() as (gcs, stub):
        await stub.fault(1, "loss", in_pct=100.0)
        with pytest.raises(TimeoutError):
            await gcs.command(1, M.MAV_CMD_COMPONENT_ARM_DISARM, 1, timeout_s=0.5)
        assert not (await stub.query(1))["armed"]
        await stub.fault(1, "loss", in_pct=0.0)
        assert await gcs.command(1, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED


async def test_latency_delays_telemetry_by_at_least_that_much_sim_time() -> None:
    async with px4() as (gcs, stub):
        await stub.fault(1, "latency", latency_ms=3000.0, jitter_ms=200.0)
        now_s = await sim_wait(stub, 7.5)
        newest_s = gcs.latest[1]["GLOBAL_POSITION_INT"].time_boot_ms / 1000.0
        assert now_s - newest_s >= 2.9


async def test_corrupted_bytes_are_caught_by_the_receivers_crc() -> None:
    async with px4("--corrupt-pct", "30") as (gcs, stub):
        await gcs.wait_for(lambda: gcs.bad_data > 0 and gcs.counts[1]["HEARTBEAT"] > 0)
        s = await stub.query(1)
    assert s["corrupted"] > 0 and gcs.bad_data > 0
    assert gcs.counts[1]["HEARTBEAT"] > 0


async def test_silent_vehicle_sends_nothing_then_comes_back() -> None:
    async with px4() as (gcs, stub):
        await stub.fault(1, "silence", duration_s=4.0)
        await sim_wait(stub, 0.5)  # what was on the way has arrived
        before = sum(gcs.counts[1].values())
        await sim_wait(stub, 2.0)  # still silent
        assert sum(gcs.counts[1].values()) == before
        assert (await stub.query(1))["silent"]
        n = gcs.counts[1]["HEARTBEAT"]
        await gcs.wait_for(lambda: gcs.counts[1]["HEARTBEAT"] > n, timeout_s=5)


async def test_silent_flying_vehicle_triggers_its_own_gcs_failsafe() -> None:
    async with px4("--param", "NAV_DLL_ACT=2") as (gcs, stub):
        gcs.heartbeat(1)
        await fly_up(gcs, stub)
        gcs.heartbeat(1)
        await stub.fault(1, "silence", duration_s=60.0)
        state = await wait_state(stub, 1, lambda s: s["failsafe"] == "gcs", timeout_s=10)
        assert state["mode"] == "AUTO.RTL"


async def test_crashed_vehicle_falls_and_stops_answering() -> None:
    async with px4() as (gcs, stub):
        await fly_up(gcs, stub)
        await stub.fault(1, "crash")
        state = await wait_state(stub, 1, lambda s: s["alt_m"] == 0.0, timeout_s=10)
        assert state["crashed"] and not state["armed"]
        n = sum(gcs.counts[1].values())
        await sim_wait(stub, 2.5)
        assert sum(gcs.counts[1].values()) == n


async def test_gps_glitch_moves_reported_position_not_the_vehicle() -> None:
    async with px4() as (gcs, stub):
        truth = await stub.query(1)
        await stub.fault(1, "gps_glitch", offset_m=50.0, duration_s=5.0)
        glitched = await gcs.wait_for(
            lambda: (
                (gp := gcs.latest[1]["GLOBAL_POSITION_INT"]).lat / 1e7
                > truth["lat_deg"] + 40 / 111_319.5
                and gp
            )
        )
        assert glitched.lat / 1e7 == pytest.approx(truth["lat_deg"] + 50 / 111_319.5, abs=1e-6)
        assert (await stub.query(1))["lat_deg"] == pytest.approx(truth["lat_deg"])
        await gcs.wait_for(
            lambda: abs(gcs.latest[1]["GLOBAL_POSITION_INT"].lat / 1e7 - truth["lat_deg"]) < 1e-6,
            timeout_s=5,
        )


async def test_fast_battery_drain_from_the_command_line() -> None:
    async with px4("--battery-drain", "1:0:2000", vehicles=2) as (_, stub):
        await wait_state(stub, 1, lambda s: s["battery_pct"] < 95.0)
        assert (await stub.query(2))["battery_pct"] > 99.0


async def test_scheduled_crash_flag_crashes_that_vehicle_only() -> None:
    async with px4("--crash", "2:1.0", vehicles=2) as (_, stub):
        await wait_state(stub, 2, lambda s: s["crashed"], timeout_s=5)
        assert not (await stub.query(1))["crashed"]


async def test_a_stall_of_the_whole_stub_puts_its_clock_behind_for_good() -> None:
    """A stall longer than the loop's backlog (1 s of sim time at 5x): the clock the
    vehicles report falls behind wall time x speedup by about the stall, and stays so."""
    async with px4(vehicles=2) as (gcs, stub):
        offsets: list[float] = []  # our clock at each position's arrival, less the vehicle's
        seen = [0]

        def sampled(n: int) -> bool:
            if gcs.counts[1]["GLOBAL_POSITION_INT"] > seen[0]:  # a new one: just arrived
                seen[0] = gcs.counts[1]["GLOBAL_POSITION_INT"]
                boot_ms = gcs.latest[1]["GLOBAL_POSITION_INT"].time_boot_ms
                offsets.append(time.monotonic() * SPEEDUP - boot_ms / 1000.0)
            return len(offsets) >= n

        await gcs.wait_for(lambda: sampled(10))
        baseline_s = min(offsets)
        assert (await stub.fault(0, "stall", duration_s=3.0))["applied"] == "stall"
        # The lowest of the last three: behind at each arrival, not one late packet.
        await gcs.wait_for(lambda: sampled(13) and min(offsets[-3:]) - baseline_s > 2.5)
        n = len(offsets)
        await gcs.wait_for(lambda: sampled(n + 10))
        assert min(offsets[n:]) - baseline_s > 2.5, (baseline_s, offsets)
        assert (await stub.stats())["lag_events"] >= 1
        with pytest.raises(StubError, match="sysid 0"):
            await stub.fault(1, "stall", duration_s=1.0)


async def test_a_stall_scheduled_on_the_command_line() -> None:
    async with px4("--stall", "0:2:3") as (_, stub), asyncio.timeout(10):
        while (stats := await stub.stats())["sim_s"] < 2.5:  # noqa: ASYNC110
            await asyncio.sleep(0.05)
    # At sim time 2 s it stopped for 3 s of sim time, and did not catch them up.
    assert stats["wall_s"] * SPEEDUP - stats["sim_s"] > 2.4 and stats["lag_events"] >= 1, stats


def test_scheduled_fault_flags_parse_to_faults() -> None:
    assert parse_scheduled("silence", "3:10:5") == Fault(
        "silence", sysid=3, at_s=10.0, duration_s=5.0
    )
    assert parse_scheduled("stall", "0:10:2.5") == Fault("stall", at_s=10.0, duration_s=2.5)
    assert parse_scheduled("gps_glitch", "1:2:3:40") == Fault(
        "gps_glitch", sysid=1, at_s=2.0, duration_s=3.0, offset_m=40.0
    )
    with pytest.raises(ValueError, match="unknown fault"):
        Fault("meteor")
