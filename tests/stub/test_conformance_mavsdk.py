"""MAVSDK (the C library behind the `mavsdk` 4.x package) flies the stub as it would a real
PX4 or ArduCopter: a third-party client, a separate stub process, real UDP sockets."""

from __future__ import annotations

import asyncio
import contextlib
from collections.abc import AsyncIterator
from typing import Any

import pytest
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.offboard import OffboardAsync
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync
from mavsdk.plugins.offboard import PositionNedYaw

from sitl_stub.process import Stub, free_udp_port, open_stub
from tests.stub.conftest import HOME, wait_state

pytestmark = pytest.mark.slow


@contextlib.asynccontextmanager
async def mavsdk_and_stub(autopilot: str, speedup: float) -> AsyncIterator[tuple[Any, Stub]]:
    port = free_udp_port()
    async with open_stub(
        autopilot=autopilot, gcs=f"udpout:127.0.0.1:{port}", speedup=speedup, fast_boot=True,
        home=HOME,
    ) as stub:  # fmt: skip
        config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
        async with Mavsdk(config) as sdk:
            await sdk.add_any_connection(f"udpin://127.0.0.1:{port}")
            system = await sdk.first_autopilot(timeout_s=10.0)
            assert system is not None
            yield system, stub


async def test_mavsdk_flies_px4_dialect_offboard_to_a_point_and_lands() -> None:
    async with mavsdk_and_stub("px4", speedup=2.0) as (system, stub):
        assert await system.get_system_id() == 1
        telemetry, action, offboard = (
            TelemetryAsync(system), ActionAsync(system), OffboardAsync(system),
        )  # fmt: skip
        async with asyncio.timeout(20):
            async for health in telemetry.subscribe_health():
                if (
                    health.is_global_position_ok
                    and health.is_home_position_ok
                    and health.is_armable
                ):
                    break
        await action.arm()
        await action.takeoff()
        await wait_state(stub, 1, lambda s: s["alt_m"] > 2.0, timeout_s=20)
        await offboard.set_position_ned(PositionNedYaw(0.0, 0.0, -5.0, 0.0))
        await offboard.start()
        assert (await stub.query(1))["mode"] == "OFFBOARD"
        await offboard.set_position_ned(PositionNedYaw(10.0, 5.0, -8.0, 0.0))

        def arrived(s: dict[str, Any]) -> bool:
            n, e, d = s["local_ned_m"]
            return abs(n - 10.0) < 0.5 and abs(e - 5.0) < 0.5 and abs(d + 8.0) < 0.5

        await wait_state(stub, 1, arrived, timeout_s=30)
        position = await telemetry.position()
        assert position.relative_altitude_m == pytest.approx(8.0, abs=0.6)
        await action.land()
        async with asyncio.timeout(30):
            async for armed in telemetry.subscribe_armed():
                if not armed:
                    break
        state = await stub.query(1)
        assert state["alt_m"] == 0.0 and not state["armed"]


async def test_mavsdk_reads_and_flies_ardupilot_dialect() -> None:
    async with mavsdk_and_stub("ardupilot", speedup=2.0) as (system, stub):
        telemetry, action = TelemetryAsync(system), ActionAsync(system)
        # ArduPilot streams nothing until asked; MAVSDK asks with SET_MESSAGE_INTERVAL.
        await telemetry.set_rate_position(5.0)
        async with asyncio.timeout(20):
            async for position in telemetry.subscribe_position():
                if position.latitude_deg != 0.0:
                    break
        assert position.latitude_deg == pytest.approx(HOME[0], abs=1e-5)
        assert position.longitude_deg == pytest.approx(HOME[1], abs=1e-5)
        assert not await telemetry.armed()
        await wait_state(stub, 1, lambda s: s["position_ok"])
        flight_mode = await telemetry.flight_mode()
        assert flight_mode.name in ("STABILIZED", "MANUAL", "UNKNOWN")
        await action.set_takeoff_altitude(10.0)
        await action.arm()
        assert (await stub.query(1))["armed"]
        await action.takeoff()
        state = await wait_state(stub, 1, lambda s: s["alt_m"] > 9.5, timeout_s=30)
        assert state["mode"] == "GUIDED"
        async with asyncio.timeout(10):
            async for armed in telemetry.subscribe_armed():
                if armed:
                    break


@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
async def test_mavsdk_geofence_uploads_reads_back_and_clears(autopilot: str) -> None:
    from mavsdk.asyncio.plugins.geofence import GeofenceAsync
    from mavsdk.plugins.geofence import Circle, FenceType, GeofenceData, Point, Polygon

    lat, lon = HOME[0], HOME[1]
    square = [Point(lat + dn, lon + de) for dn, de in ((0, 0), (0, 1e-3), (1e-3, 1e-3), (1e-3, 0))]
    data = GeofenceData(
        [Polygon(square, FenceType.INCLUSION)],
        [Circle(Point(lat + 5e-4, lon + 5e-4), 20.0, FenceType.EXCLUSION)],
    )
    async with mavsdk_and_stub(autopilot, speedup=2.0) as (system, stub):
        geofence = GeofenceAsync(system)
        await geofence.upload_geofence(data)
        assert (await stub.query(1))["fence_items"] == 5
        back = await geofence.download_geofence()
        (polygon,) = back.polygons
        got = [(round(p.latitude_deg, 7), round(p.longitude_deg, 7)) for p in polygon.points]
        assert got == [(round(p.latitude_deg, 7), round(p.longitude_deg, 7)) for p in square]
        assert polygon.fence_type == FenceType.INCLUSION
        (circle,) = back.circles
        assert circle.radius == pytest.approx(20.0) and circle.fence_type == FenceType.EXCLUSION
        await geofence.clear_geofence()
        assert (await stub.query(1))["fence_items"] == 0
