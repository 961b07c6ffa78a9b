"""Vehicles keyed by (connection, sysid); a second source claiming a sysid is a conflict."""

from __future__ import annotations

import asyncio

import numpy as np
import pytest

from bee_gcs.errors import SysidConflictError
from bee_gcs.link.identity import CONFLICT_WINDOW_S, SequenceWatch
from bee_gcs.link.router import Router, RouterParams
from bee_gcs.link.transport import Transport
from bee_gcs.model import GlobalSetpoint, MissionClock
from tests.link.fakes import DEADLINE_S, FakeVehicle, Wire, heard, running

_SETPOINT = "SET_POSITION_TARGET_GLOBAL_INT"


async def _conflict(router: Router) -> None:
    async with asyncio.timeout(DEADLINE_S):
        await router.conflict_heard.wait()


def _router(
    transports: list[Transport], clock: MissionClock | None = None, *, max_vehicles: int = 8
) -> Router:
    params = RouterParams(max_vehicles=max_vehicles, setpoint_hz=50.0, heartbeat_hz=20.0)
    return Router(params, transports, clock=clock or MissionClock())


async def test_one_sysid_on_two_connections_is_two_vehicles(wire: Wire) -> None:
    second = await wire.open_gcs()
    a = await wire.vehicle(1)
    b = await wire.vehicle(1, gcs=second)
    async with running(_router([wire.gcs, second])) as router:
        a.heartbeat()
        b.heartbeat()
        await heard(router, 1, 1001)
        router.vehicles[1].setpoint = GlobalSetpoint(1.0, 2.0, 30.0)
        router.vehicles[1001].setpoint = GlobalSetpoint(3.0, 4.0, 30.0)
        await a.until(lambda r: any(m.get_type() == _SETPOINT for m in r))
        await b.until(lambda r: any(m.get_type() == _SETPOINT for m in r))
    assert {m.lat_int for m in a.of_type(_SETPOINT)} == {10_000_000}
    assert {m.lat_int for m in b.of_type(_SETPOINT)} == {30_000_000}
    assert not router.conflicts
    assert router.vehicles[1001].sysid == 1 and router.vehicles[1001].connection == second.url
    assert router.vehicles[1001].state.sysid == 1001  # what the table and MQTT show


async def test_second_address_claiming_a_sysid_is_a_conflict_not_a_merge(wire: Wire) -> None:
    first, second = await wire.vehicle(1), await wire.vehicle(1)
    # A full router too: the second source is no new vehicle, it is a conflict.
    async with running(_router([wire.gcs], max_vehicles=1)) as router:
        first.heartbeat()
        await heard(router, 1)
        first.custom_mode = 4
        second.custom_mode = 9
        second.heartbeat()
        await _conflict(router)
        first.heartbeat()
        router.vehicles[1].setpoint = GlobalSetpoint(1.0, 2.0, 30.0)
        await first.until(lambda r: any(m.get_type() == _SETPOINT for m in r))
    (conflict,) = router.conflicts
    link = router.vehicles[1]
    assert link.conflict == conflict and conflict.sysid == 1
    assert conflict.connection == wire.gcs.url
    assert conflict.first != conflict.second
    assert link.peer is not None and conflict.first == link.peer.address
    # The second vehicle's frames stay out of the state, and nothing is sent to it but HEARTBEAT.
    assert link.state.mode == "GUIDED" and router.frames_from_conflicts >= 1
    assert not second.of_type(_SETPOINT)
    error = conflict.error()
    assert isinstance(error, SysidConflictError)
    assert str(error).startswith(f"sysid 1 on {wire.gcs.url} is claimed by two sources: ")
    assert conflict.first in str(error) and conflict.second in str(error)


async def test_two_sequence_streams_on_one_address_are_a_conflict(wire: Wire) -> None:
    source = await wire.source()
    one, two = FakeVehicle(1, source), FakeVehicle(1, source)
    two.mav.seq = 100  # another vehicle, booted at another time
    async with running(_router([wire.gcs])) as router:
        one.heartbeat()
        await heard(router, 1)
        for _ in range(40):
            one.heartbeat()
            two.heartbeat()
        await _conflict(router)
    (conflict,) = router.conflicts
    assert "second sequence stream" in conflict.second


async def test_a_vehicle_quiet_then_back_from_a_new_address_has_moved(wire: Wire) -> None:
    clock = MissionClock(speedup=20.0)
    before, after = await wire.vehicle(1), await wire.vehicle(1)
    async with running(_router([wire.gcs], clock)) as router:
        before.heartbeat()
        await heard(router, 1)
        # The stimulus is silence itself: longer than the conflict window.
        await asyncio.sleep(clock.wall_s(CONFLICT_WINDOW_S * 1.5))
        after.heartbeat()
        await after.until(lambda r: any(m.get_type() == "HEARTBEAT" for m in r))
        router.vehicles[1].setpoint = GlobalSetpoint(1.0, 2.0, 30.0)
        await after.until(lambda r: any(m.get_type() == _SETPOINT for m in r))
    assert not router.conflicts


def _watch(seqs: list[int]) -> tuple[SequenceWatch, list[int | None]]:
    watch = SequenceWatch()
    return watch, [watch.step(seq % 256) for seq in seqs]


def test_sequence_watch_follows_one_stream_through_loss_reordering_and_a_reboot() -> None:
    lossy, gaps = _watch(list(range(0, 2000, 3)))  # two of three lost
    assert set(gaps[1:]) == {2} and not lossy.interleaved
    # Every fifth frame one place late (UDP): kept out of the state, no conflict.
    order = [k + (1 if k % 5 == 3 else -1 if k % 5 == 4 else 0) for k in range(600)]
    reordered, gaps = _watch(order)
    assert not reordered.interleaved and gaps.count(None) == len(order) // 5
    rebooted, gaps = _watch([*range(100, 180), *range(0, 60)])
    assert not rebooted.interleaved
    assert gaps[80:83] == [None] * 3 and set(gaps[83:]) == {0}  # followed after 3 frames
    # A starved receiver: most frames lost, in bursts of every length.
    rng = np.random.default_rng(0)
    kept = np.cumsum(rng.integers(1, 300, size=2000))
    starved, _ = _watch([int(k) for k in kept])
    assert not starved.interleaved


@pytest.mark.parametrize("offset", [100, 10, 250])
def test_sequence_watch_finds_two_streams_interleaved(offset: int) -> None:
    two, _ = _watch([s for k in range(64) for s in (k, k + offset)])
    assert two.interleaved


def test_sequence_watch_finds_a_slow_second_stream_among_a_fast_one() -> None:
    # A vehicle streaming telemetry, and one sending HEARTBEAT only (one frame in eight).
    fast_and_slow = [k if k % 8 != 7 else 100 + k // 8 for k in range(200)]
    watch, gaps = _watch(fast_and_slow)
    assert watch.interleaved
    assert all(g is None for g in gaps[7::8][1:5])  # the second one's frames: not our state
