"""The release command: DO_GRIPPER / DO_SET_SERVO through the command machinery, against
the stub's grippers (real UDP): IN_PROGRESS then ACCEPTED is one try, a refusal is tried
once more, then the sensor is kept (ReleaseFailedError)."""

from __future__ import annotations

import contextlib
from collections.abc import AsyncIterator

import pytest

from bee_gcs.errors import ReleaseFailedError
from bee_gcs.link.commands import Release
from bee_gcs.link.router import Router, RouterParams
from bee_gcs.link.transport import open_transport
from bee_gcs.model import MissionClock
from sitl_stub.process import Stub, free_udp_port, open_stub
from tests.link.fakes import heard, running


@contextlib.asynccontextmanager
async def _with_stub(autopilot: str, *extra: str) -> AsyncIterator[tuple[Router, Stub]]:
    port = free_udp_port()
    async with (
        open_transport(f"udpin:127.0.0.1:{port}") as transport,
        running(Router(RouterParams(max_vehicles=2), [transport], clock=MissionClock())) as router,
        open_stub(
            autopilot=autopilot,
            gcs=f"udpout:127.0.0.1:{port}",
            fast_boot=True,
            speedup=2.0,
            extra_args=extra,
        ) as stub,
    ):
        await heard(router, 1)
        yield router, stub


async def test_px4_release_in_progress_then_accepted_is_one_try_and_empty_is_refused_twice() -> (
    None
):
    async with _with_stub("px4", "--payload", "1") as (router, stub):
        link = router.vehicles[1]
        assert await link.release(Release(gripper=1)) == 1
        assert (await stub.query(1))["payload"]["released"] == 1
        with pytest.raises(ReleaseFailedError, match="DENIED then DENIED") as failed:
            await link.release(Release(gripper=1))
        assert failed.value.results == ("DENIED", "DENIED")
        assert (await stub.query(1))["payload"]["denied"] == 2


async def test_a_failing_gripper_is_tried_once_more() -> None:
    async with _with_stub("ardupilot", "--payload", "5", "--gripper-fail", "1") as (router, stub):
        with pytest.raises(ReleaseFailedError, match="FAILED then FAILED"):
            await router.vehicles[1].release(Release(gripper=1))
        payload = (await stub.query(1))["payload"]
        assert (payload["failed"], payload["sensors_left"]) == (2, 5)


async def test_servo_release_sets_the_servo() -> None:
    async with _with_stub("ardupilot", "--payload", "2") as (router, stub):
        how = Release(gripper=None, servo_channel=9, servo_pwm=1100)
        assert await router.vehicles[1].release(how) == 1
        assert (await stub.query(1))["payload"]["sensors_left"] == 1
