"""Vehicle identity (and the signing key) in a real flight: the stub as processes, real UDP.

Two stub processes sending to one UDP port, each with a vehicle of sysid 1, are
the field's commonest set-up mistake (every vehicle flashed alike); two stubs on
two ports are two networks, each with its own sysids.
"""

from __future__ import annotations

import asyncio
import contextlib
from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest

from bee_gcs.errors import InputError, MissionFailedError
from bee_gcs.flight import FlightOutcome, FlyOptions, fly
from bee_gcs.mission import LinkSettings, Mission
from sitl_stub.process import Stub, free_udp_port, free_udp_ports, open_stub
from tests.flight.helpers import read_metrics, small_mission
from tests.flight.test_fly import home_of, wait_surveying

pytestmark = pytest.mark.slow

_NORTH_DEG_PER_M = 1.0 / 111_320.0

# 5x: at 10x this suite failed once under load (a loaded machine's stall at 10x is half a
# second of mission time for every vehicle at once).
SPEEDUP = 5.0


def _stub_north_of(
    mission: Mission, port: int, north_m: float, **kw: Any
) -> contextlib.AbstractAsyncContextManager[Stub]:
    """A stub process sending to our UDP `port`, its vehicles `north_m` north of the start."""
    lat, lon, alt = home_of(mission)
    home = (lat + north_m * _NORTH_DEG_PER_M, lon, alt)
    return open_stub(
        gcs=f"udpout:127.0.0.1:{port}", speedup=SPEEDUP, fast_boot=True, home=home, **kw
    )


async def test_duplicate_sysid_on_one_udp_port_is_refused_before_takeoff(tmp_path: Path) -> None:
    mission = small_mission(vehicles=2)
    port = free_udp_port()
    stubs: list[Stub] = []
    async with contextlib.AsyncExitStack() as stack:
        for k in range(2):
            stub = _stub_north_of(mission, port, 10.0 * k, vehicles=1)
            stubs.append(await stack.enter_async_context(stub))
        options = FlyOptions(
            connect=(f"udpin:127.0.0.1:{port}",), speedup=SPEEDUP, out_dir=tmp_path, quiet=True
        )
        with pytest.raises(MissionFailedError) as failed:
            await fly(mission, options)
        truth = [await s.query(1) for s in stubs]
    reason = str(failed.value)
    assert "\n" not in reason
    assert reason.startswith("connect: sysid 1 on udpin:127.0.0.1:")
    assert "claimed by two sources: 127.0.0.1:" in reason
    first, second = (s.endpoint(1).split(":")[-1] for s in stubs)
    assert first in reason and second in reason  # both stubs' addresses
    assert not any(t["armed"] for t in truth)  # nothing took off
    (run,) = read_metrics(tmp_path)["runs"]
    assert run["status"] == "failed" and run["phase"] == "connect"


async def test_the_same_sysids_on_two_connections_both_fly(tmp_path: Path) -> None:
    mission = small_mission(vehicles=4)
    mission = replace(mission, safety=replace(mission.safety, min_separation_m=3.0))
    ports = free_udp_ports(2)  # two calls of free_udp_port() can give the same port
    async with contextlib.AsyncExitStack() as stack:
        stubs = []
        for k, port in enumerate(ports):
            stub = _stub_north_of(mission, port, 20.0 * k, vehicles=2, spacing_m=20.0, seed=k)
            stubs.append(await stack.enter_async_context(stub))
        connect = tuple(f"udpin:127.0.0.1:{port}" for port in ports)
        options = FlyOptions(connect=connect, speedup=SPEEDUP, out_dir=tmp_path, quiet=True)
        outcome = await fly(mission, options)
        truth = [await s.query(sysid) for s in stubs for sysid in s.sysids]
    assert outcome.status == "completed" and outcome.covered == outcome.n_hotspots
    assert sorted(v.sysid for v in outcome.vehicles) == [1, 2, 1001, 1002]
    assert all(v.flight_time_s > 0 and v.landed == "on_ground" for v in outcome.vehicles)
    assert all(not t["armed"] and t["landed"] for t in truth)
    assert not any(v.failsafes for v in outcome.vehicles)


async def test_a_sysid_claimed_again_in_flight_is_quarantined(tmp_path: Path) -> None:
    mission = small_mission(vehicles=3)
    port = free_udp_port()
    options = FlyOptions(
        connect=(f"udpin:127.0.0.1:{port}",), speedup=SPEEDUP, out_dir=tmp_path, quiet=True
    )
    async with _stub_north_of(mission, port, 0.0, vehicles=3) as stub:

        async def intruder(flight: asyncio.Task[FlightOutcome]) -> None:
            await wait_surveying(stub, 2)
            # Another vehicle, flashed as sysid 2, switched on mid-survey on the same port.
            async with _stub_north_of(mission, port, 200.0, vehicles=1, sysid_base=2):
                await asyncio.wait([flight])

        async with asyncio.TaskGroup() as tg:
            flight = tg.create_task(fly(mission, options), name="test.fly")
            tg.create_task(intruder(flight), name="test.intruder")
        outcome = flight.result()
        truth = await stub.query(2)
    assert outcome.covered == outcome.n_hotspots  # the others covered its share
    two = next(v for v in outcome.vehicles if v.sysid == 2)
    assert any("quarantined: sysid 2 on udpin:127.0.0.1:" in f for f in two.failsafes)
    assert truth["armed"]  # never commanded home: the operator decides (the flight did not wait)
    others = [v for v in outcome.vehicles if v.sysid != 2]
    assert all(v.landed == "on_ground" and not v.armed for v in others)


async def test_a_malformed_hex_signing_key_is_refused_before_anything(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    key = bytes(range(32)).hex()
    monkeypatch.setenv("BEE_TEST_KEY", key[:-2])  # truncated: must not become a passphrase
    mission = replace(small_mission(), link=LinkSettings(signing_key_env="BEE_TEST_KEY"))
    options = FlyOptions(connect=("udpin:127.0.0.1:0",), out_dir=tmp_path / "out", quiet=True)
    with pytest.raises(InputError, match=r"link\.signing_key_env: BEE_TEST_KEY: looks like") as bad:
        await fly(mission, options)
    assert key[:-2] not in str(bad.value)
    assert not (tmp_path / "out").exists()  # refused before anything was written
