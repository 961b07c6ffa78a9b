"""Parameter protocol (both encodings) and MAVLink 2 signing."""

from __future__ import annotations

import hashlib
import struct

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from sitl_stub.process import open_stub
from tests.stub.conftest import HOME, open_udp_gcs, wait_state

M = mavlink2


async def test_param_request_list_sends_every_parameter_with_count_and_index() -> None:
    async with (
        open_udp_gcs() as gcs,
        open_stub(gcs=f"udpout:127.0.0.1:{gcs.port}", fast_boot=True, home=HOME, sysid_base=4),
    ):
        await gcs.wait_msg(4, "HEARTBEAT")
        gcs.send(4, M.MAVLink_param_request_list_message(4, 1))
        await gcs.wait_for(lambda: len(gcs.params[4]) >= 20)
        last = gcs.latest[4]["PARAM_VALUE"]
        await gcs.wait_for(lambda: len(gcs.params[4]) == last.param_count)
        assert gcs.params[4]["SYSID_THISMAV"] == 4.0
        assert gcs.params[4]["FS_GCS_TIMEOUT"] == 5.0


async def test_param_set_changes_behaviour_and_is_echoed() -> None:
    async with (
        open_udp_gcs() as gcs,
        open_stub(gcs=f"udpout:127.0.0.1:{gcs.port}", fast_boot=True, home=HOME) as stub,
    ):
        await gcs.wait_msg(1, "HEARTBEAT")
        gcs.send(1, M.MAVLink_param_set_message(1, 1, b"RTL_ALT", 3000.0, M.MAV_PARAM_TYPE_INT32))
        await gcs.wait_for(lambda: gcs.params[1].get("RTL_ALT") == 3000.0)
        assert (await stub.query(1))["params"]["RTL_ALT"] == 3000.0
        gcs.send(1, M.MAVLink_param_request_read_message(1, 1, b"NOPE", -1))
        gcs.send(1, M.MAVLink_param_request_read_message(1, 1, b"DISARM_DELAY", -1))
        await gcs.wait_for(lambda: "DISARM_DELAY" in gcs.params[1])
        assert "NOPE" not in gcs.params[1]


async def test_px4_sends_integer_parameters_bytewise() -> None:
    async with (
        open_udp_gcs() as gcs,
        open_stub(
            autopilot="px4", gcs=f"udpout:127.0.0.1:{gcs.port}", fast_boot=True, home=HOME
        ) as stub,
    ):
        await gcs.wait_msg(1, "HEARTBEAT")
        as_float = struct.unpack("<f", struct.pack("<i", 3))[0]
        gcs.send(
            1, M.MAVLink_param_set_message(1, 1, b"NAV_DLL_ACT", as_float, M.MAV_PARAM_TYPE_INT32)
        )
        await gcs.wait_for(lambda: "NAV_DLL_ACT" in gcs.params[1])
        echoed = struct.unpack("<i", struct.pack("<f", gcs.params[1]["NAV_DLL_ACT"]))[0]
        assert echoed == 3
        assert (await stub.query(1))["params"]["NAV_DLL_ACT"] == 3.0
        gcs.send(
            1, M.MAVLink_param_set_message(1, 1, b"MIS_TAKEOFF_ALT", 7.0, M.MAV_PARAM_TYPE_REAL32)
        )
        await gcs.wait_for(lambda: gcs.params[1].get("MIS_TAKEOFF_ALT") == 7.0)


async def test_signed_vehicles_ignore_unsigned_commands_and_count_them() -> None:
    key = hashlib.sha256(b"bees").digest()
    async with open_udp_gcs() as plain, open_stub(
        gcs=f"udpout:127.0.0.1:{plain.port}", fast_boot=True, home=HOME,
        extra_args=("--signing-key", "bees"),
    ) as stub:  # fmt: skip
        # The unsigned GCS cannot verify what the vehicle sends, so learns its address only.
        await plain.wait_for(lambda: plain._where or plain.latest)
        await wait_state(stub, 1, lambda s: s["position_ok"])
        key_addr = next(iter(plain._codecs))
        plain._where[1] = key_addr
        plain.send(
            1, M.MAVLink_command_long_message(1, 1, M.MAV_CMD_DO_SET_MODE, 0, 1, 4, 0, 0, 0, 0, 0)
        )
        state = await wait_state(stub, 1, lambda s: s["rejected_unsigned"] >= 1)
        assert state["mode"] == "STABILIZE"

    async with open_udp_gcs(signing_key=key) as gcs, open_stub(
        gcs=f"udpout:127.0.0.1:{gcs.port}", fast_boot=True, home=HOME,
        extra_args=("--signing-key", key.hex()),
    ) as stub:  # fmt: skip
        await gcs.wait_msg(1, "HEARTBEAT")  # our codec verified its signature
        await wait_state(stub, 1, lambda s: s["position_ok"])
        assert await gcs.command(1, M.MAV_CMD_DO_SET_MODE, 1, 4) == M.MAV_RESULT_ACCEPTED
        assert (await stub.query(1))["mode"] == "GUIDED"
