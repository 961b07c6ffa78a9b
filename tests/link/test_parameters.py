"""The parameter protocol against the stub as a process: reads, confirmed sets, refusals."""

from __future__ import annotations

import contextlib
from collections.abc import AsyncIterator

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from bee_gcs.errors import CommandTimeoutError, ParamRejectedError
from bee_gcs.link import codec as mav
from bee_gcs.link.router import Router, RouterParams
from bee_gcs.link.transport import open_transport
from bee_gcs.link.vehicle import CommandParams
from bee_gcs.model import MissionClock
from sitl_stub.process import Stub, free_udp_port, open_stub
from tests.link.fakes import heard, running

_QUICK = CommandParams(timeout_s=0.3, retries=1)


@contextlib.asynccontextmanager
async def _with_stub(autopilot: str, *extra: str) -> AsyncIterator[tuple[Router, Stub]]:
    port = free_udp_port()
    async with (
        open_transport(f"udpin:127.0.0.1:{port}") as transport,
        running(Router(RouterParams(max_vehicles=4), [transport], clock=MissionClock())) as router,
        open_stub(
            vehicles=2,
            autopilot=autopilot,
            gcs=f"udpout:127.0.0.1:{port}",
            fast_boot=True,
            extra_args=extra,
        ) as stub,
    ):
        await heard(router, 1, 2)
        yield router, stub


async def test_px4_integers_read_as_the_numbers_they_are_and_sets_are_echoed() -> None:
    async with _with_stub("px4") as (router, stub):
        link = router.vehicles[1]
        loss = await link.read_param("COM_DL_LOSS_T")
        assert (loss.value, loss.mav_type) == (10.0, mavlink.MAV_PARAM_TYPE_INT32)  # not 1.4e-44
        dll = await link.read_param("NAV_DLL_ACT")
        got = await link.set_param("NAV_DLL_ACT", 2, mav_type=dll.mav_type)
        assert got.value == 2.0
        assert (await stub.query(1))["params"]["NAV_DLL_ACT"] == 2.0
        assert (await stub.query(2))["params"]["NAV_DLL_ACT"] == 0.0  # only the one asked
        alt = await link.set_param("RTL_RETURN_ALT", 42.5, mav_type=mavlink.MAV_PARAM_TYPE_REAL32)
        assert alt.value == 42.5


async def test_ardupilot_integers_are_cast_and_unknown_names_time_out() -> None:
    async with _with_stub("ardupilot") as (router, stub):
        link = router.vehicles[2]
        mygcs = await link.read_param("SYSID_MYGCS")
        assert (mygcs.value, mygcs.mav_type) == (255.0, mavlink.MAV_PARAM_TYPE_INT16)
        await link.set_param("RTL_ALT", 3000, mav_type=mavlink.MAV_PARAM_TYPE_INT32)
        assert (await stub.query(2))["params"]["RTL_ALT"] == 3000.0
        with pytest.raises(CommandTimeoutError, match=r"vehicle 2: read NO_SUCH_PARAM: no answer"):
            await link.read_param("NO_SUCH_PARAM", params=_QUICK)


async def test_a_set_the_vehicle_refuses_names_what_it_kept() -> None:
    async with _with_stub("ardupilot", "--params-locked", "1") as (router, stub):
        link = router.vehicles[1]
        with pytest.raises(ParamRejectedError, match=r"vehicle 1: set FS_GCS_ENABLE: refused"):
            await link.set_param("FS_GCS_ENABLE", 1, mav_type=mavlink.MAV_PARAM_TYPE_INT8)
        assert (await stub.query(1))["params"]["FS_GCS_ENABLE"] == 0.0
        await router.vehicles[2].set_param(
            "FS_GCS_ENABLE", 1, mav_type=mavlink.MAV_PARAM_TYPE_INT8, params=_QUICK
        )


@pytest.mark.parametrize("mav_type", [mavlink.MAV_PARAM_TYPE_INT8, mavlink.MAV_PARAM_TYPE_INT32])
@pytest.mark.parametrize("value", [0, 3, -1, 127])
def test_integer_parameters_round_trip_in_both_encodings(mav_type: int, value: int) -> None:
    for bytewise in (False, True):
        wire = mav.param_to_wire(value, mav_type, bytewise=bytewise)
        assert mav.param_from_wire(wire, mav_type, bytewise=bytewise) == value
    assert mav.param_to_wire(10, mavlink.MAV_PARAM_TYPE_INT32, bytewise=True) < 1e-40  # PX4's
    assert mav.param_to_wire(0.1, mavlink.MAV_PARAM_TYPE_REAL32, bytewise=True) == pytest.approx(
        0.1
    )
