"""--payload, --gripper-fail, --endurance-s, --swap-s: releases acknowledged as each
autopilot does, a battery that runs out in flight, a swap that reloads both."""

from __future__ import annotations

from typing import Any

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from sitl_stub.process import open_stub
from tests.stub.conftest import HOME, open_udp_gcs, wait_state

M = mavlink2
RELEASE = (1, 0)  # DO_GRIPPER: gripper 1, GRIPPER_ACTION_RELEASE


def _results(gcs: Any, sysid: int, command: int) -> list[int]:
    return [int(a.result) for a in gcs.acks[sysid] if a.command == command]


async def _release(gcs: Any, before: int) -> list[int]:
    """Send one DO_GRIPPER release; its ACKs up to the final one."""
    gcs.send(
        1, M.MAVLink_command_long_message(1, 1, M.MAV_CMD_DO_GRIPPER, 0, *RELEASE, 0, 0, 0, 0, 0)
    )

    def final() -> list[int] | None:
        got = _results(gcs, 1, M.MAV_CMD_DO_GRIPPER)[before:]
        return got if got and got[-1] != M.MAV_RESULT_IN_PROGRESS else None

    return list(await gcs.wait_for(final, 10.0))


async def test_px4_release_is_in_progress_then_accepted_and_denied_when_empty() -> None:
    async with (
        open_udp_gcs() as gcs,
        open_stub(
            autopilot="px4", gcs=f"udpout:127.0.0.1:{gcs.port}", speedup=5.0,
            fast_boot=True, home=HOME, extra_args=("--payload", "2"),
        ) as stub,
    ):  # fmt: skip
        await gcs.wait_msg(1, "HEARTBEAT")
        seen: list[list[int]] = []
        for _ in range(3):
            seen.append(await _release(gcs, sum(len(s) for s in seen)))
        ok, progress = M.MAV_RESULT_ACCEPTED, M.MAV_RESULT_IN_PROGRESS
        assert seen == [[progress, ok], [progress, ok], [M.MAV_RESULT_DENIED]]
        in_progress = next(a for a in gcs.acks[1] if a.result == progress)
        assert in_progress.progress == 255
        payload = (await stub.query(1))["payload"]
        assert (payload["sensors_left"], payload["released"], payload["denied"]) == (0, 2, 1)
        # PX4 has no DO_SET_SERVO (the real v1.16-dev SITL: UNSUPPORTED).
        servo = await gcs.command(1, M.MAV_CMD_DO_SET_SERVO, 9, 1100)
        assert servo == M.MAV_RESULT_UNSUPPORTED


async def test_ardupilot_accepts_every_release_as_ap_gripper_does() -> None:
    async with (
        open_udp_gcs() as gcs,
        open_stub(
            gcs=f"udpout:127.0.0.1:{gcs.port}", speedup=5.0, fast_boot=True, home=HOME,
            extra_args=("--payload", "1"),
        ) as stub,
    ):  # fmt: skip
        await gcs.wait_msg(1, "HEARTBEAT")
        assert await _release(gcs, 0) == [M.MAV_RESULT_ACCEPTED]
        assert await _release(gcs, 1) == [M.MAV_RESULT_ACCEPTED]  # none left: it cannot tell
        servo = await gcs.command(1, M.MAV_CMD_DO_SET_SERVO, 9, 1100)
        assert servo == M.MAV_RESULT_ACCEPTED
        payload = (await stub.query(1))["payload"]
        assert (payload["released"], payload["empty_releases"]) == (1, 2)
        # A motor's output is not a release's (the real SITL: FAILED, with its text).
        motor = await gcs.command(1, M.MAV_CMD_DO_SET_SERVO, 1, 1100)
        assert motor == M.MAV_RESULT_FAILED
        await gcs.wait_text(1, "ServoRelayEvent: Channel 1 is already in use")


async def test_no_gripper_fitted_fails_a_release() -> None:
    async with (
        open_udp_gcs() as gcs,
        open_stub(gcs=f"udpout:127.0.0.1:{gcs.port}", speedup=5.0, fast_boot=True, home=HOME),
    ):
        await gcs.wait_msg(1, "HEARTBEAT")
        assert await _release(gcs, 0) == [M.MAV_RESULT_FAILED]


async def test_gripper_fail_fault_is_seeded_and_keeps_the_sensor() -> None:
    async def run(seed: int) -> list[int]:
        async with (
            open_udp_gcs() as gcs,
            open_stub(
                gcs=f"udpout:127.0.0.1:{gcs.port}", speedup=5.0, fast_boot=True, home=HOME,
                seed=seed, extra_args=("--payload", "20", "--gripper-fail", "0.5"),
            ) as stub,
        ):  # fmt: skip
            await gcs.wait_msg(1, "HEARTBEAT")
            results = [(await _release(gcs, k))[-1] for k in range(8)]
            payload = (await stub.query(1))["payload"]
            assert payload["sensors_left"] == 20 - results.count(M.MAV_RESULT_ACCEPTED)
            return results

    first = await run(3)
    assert M.MAV_RESULT_FAILED in first and M.MAV_RESULT_ACCEPTED in first
    assert await run(3) == first


@pytest.mark.parametrize("autopilot", ["ardupilot", "px4"])
async def test_release_ack_loss_lets_the_sensor_fall_and_answers_no_try(autopilot: str) -> None:
    async with (
        open_udp_gcs() as gcs,
        open_stub(
            autopilot=autopilot, gcs=f"udpout:127.0.0.1:{gcs.port}", speedup=5.0,
            fast_boot=True, home=HOME, extra_args=("--payload", "2", "--release-ack-loss", "1"),
        ) as stub,
    ):  # fmt: skip
        await gcs.wait_msg(1, "HEARTBEAT")
        for confirmation in range(3):  # the release, then two retransmissions of it
            gcs.send(
                1,
                M.MAVLink_command_long_message(
                    1, 1, M.MAV_CMD_DO_GRIPPER, confirmation, *RELEASE, 0, 0, 0, 0, 0
                ),
            )
        # The stub answers in order: a later command's ACK says the release's never comes.
        assert await gcs.command(1, M.MAV_CMD_SET_MESSAGE_INTERVAL, 0, 1e6) in (
            M.MAV_RESULT_ACCEPTED,
            M.MAV_RESULT_UNSUPPORTED,
        )
        assert _results(gcs, 1, M.MAV_CMD_DO_GRIPPER) == []
        payload = (await stub.query(1))["payload"]
        assert (payload["released"], payload["sensors_left"], payload["acks_lost"]) == (1, 1, 1)


async def test_endurance_battery_drains_in_flight_and_a_swap_reloads_it() -> None:
    async with (
        open_udp_gcs() as gcs,
        open_stub(
            gcs=f"udpout:127.0.0.1:{gcs.port}", speedup=10.0, fast_boot=True, home=HOME,
            extra_args=("--payload", "2", "--endurance-s", "100", "--swap-s", "5"),
        ) as stub,
    ):  # fmt: skip
        await gcs.wait_msg(1, "HEARTBEAT")
        await wait_state(stub, 1, lambda s: s["position_ok"])
        await gcs.command(1, M.MAV_CMD_DO_SET_MODE, 1, 4)
        await gcs.command(1, M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        await gcs.command(1, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 5)
        await wait_state(stub, 1, lambda s: s["alt_m"] > 4.5, timeout_s=15)
        await _release(gcs, 0)
        for msg_id in (M.MAVLINK_MSG_ID_SYS_STATUS, M.MAVLINK_MSG_ID_BATTERY_STATUS):
            await gcs.command(1, M.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, 200_000)
        # A 100 s hover pack: after some 20 s of flight about a fifth of it is gone.
        await wait_state(stub, 1, lambda s: s["battery_pct"] < 80, timeout_s=20)
        status = await gcs.wait_for(
            lambda: (m := gcs.latest[1].get("SYS_STATUS")) and m.battery_remaining < 85 and m
        )
        assert status.current_battery > 1000  # cA: over 10 A in the air
        battery = await gcs.wait_for(
            lambda: (m := gcs.latest[1].get("BATTERY_STATUS")) and m.battery_remaining < 85 and m
        )
        assert 0 < battery.time_remaining < 100
        assert battery.current_consumed > 0
        await gcs.command(1, M.MAV_CMD_NAV_LAND)
        await wait_state(stub, 1, lambda s: not s["armed"], timeout_s=30)
        state = await wait_state(stub, 1, lambda s: s["payload"]["sensors_left"] == 2, timeout_s=15)
        assert state["battery_pct"] > 99.0
        assert state["payload"]["reloads"] >= 1
