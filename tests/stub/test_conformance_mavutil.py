"""pymavlink's mavutil as a plain third-party client: the stub answers as a vehicle would."""

from __future__ import annotations

import asyncio

import pytest
from pymavlink import mavutil

from sitl_stub.process import open_stub
from tests.stub.conftest import HOME

pytestmark = pytest.mark.slow


def _fly(endpoint: str) -> dict[str, object]:
    """Blocking mavutil session (run in a thread): what a script against SITL does."""
    m = mavutil.mavlink_connection(endpoint, source_system=250, autoreconnect=False)
    seen: dict[str, object] = {}
    try:
        hb = m.wait_heartbeat(timeout=10)
        assert hb is not None
        seen["autopilot"] = hb.autopilot
        m.mav.request_data_stream_send(m.target_system, m.target_component, 0, 10, 1)
        while True:
            ekf = m.recv_match(type="EKF_STATUS_REPORT", blocking=True, timeout=10)
            assert ekf is not None
            if ekf.flags & mavutil.mavlink.EKF_POS_HORIZ_ABS:
                break
        m.set_mode("GUIDED")
        ack = m.recv_match(type="COMMAND_ACK", blocking=True, timeout=5)
        seen["mode_ack"] = ack.result
        m.wait_heartbeat(timeout=5)
        seen["flightmode"] = m.flightmode
        m.arducopter_arm()
        m.motors_armed_wait()
        m.mav.command_long_send(
            m.target_system, m.target_component, mavutil.mavlink.MAV_CMD_NAV_TAKEOFF,
            0, 0, 0, 0, 0, 0, 0, 8,
        )  # fmt: skip
        while True:
            gp = m.recv_match(type="GLOBAL_POSITION_INT", blocking=True, timeout=10)
            assert gp is not None
            if gp.relative_alt > 7500:
                break
        m.param_set_send("RTL_ALT", 2000)
        pv = m.recv_match(type="PARAM_VALUE", blocking=True, timeout=5)
        seen["param"] = (pv.param_id, pv.param_value)
        m.set_mode_rtl()
        while m.recv_match(type="COMMAND_ACK", blocking=True, timeout=5).command != 20:
            pass
        m.wait_heartbeat(timeout=5)
        seen["after_rtl"] = m.flightmode
    finally:
        m.close()
    return seen


async def test_mavutil_client_sets_mode_arms_takes_off_sets_param_and_rtls() -> None:
    async with open_stub(listen="tcp:127.0.0.1:0", speedup=4.0, fast_boot=True, home=HOME) as stub:
        seen = await asyncio.to_thread(_fly, stub.endpoint(1))
        state = await stub.query(1)
    assert seen["autopilot"] == mavutil.mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
    assert seen["mode_ack"] == mavutil.mavlink.MAV_RESULT_ACCEPTED
    assert seen["flightmode"] == "GUIDED"
    assert seen["param"] == ("RTL_ALT", 2000.0)
    assert seen["after_rtl"] == "RTL"
    assert state["mode"] == "RTL" and state["params"]["RTL_ALT"] == 2000.0
