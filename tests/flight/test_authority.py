"""The pilot and the autopilot outrank the plan (issue 14): flights against the stub process.

A mode, an arming change or a landing the GCS did not command takes the vehicle
out of the plan for good: the others cover its share, it is never commanded
again, and the flight does not wait for it. Silence ends any wait within a tick.
"""

from __future__ import annotations

import asyncio
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sitl_stub.process import Stub
from tests.flight.helpers import read_metrics, small_mission, until
from tests.flight.test_fly import fly_with_stub, wait_surveying
from tests.flight.test_mqtt_flight import ack_of, base_of, send, with_mqtt
from tests.mqtt.broker import Broker, listening

pytestmark = pytest.mark.slow

_LOITER = 5  # ArduCopter custom_mode
_SPEEDUP = 10.0


class _Capture:
    frame = b""

    def write(self, b: bytes) -> None:
        self.frame = bytes(b)


async def second_gcs_sets_mode(stub: Stub, sysid: int, custom_mode: int) -> None:
    """Another ground station (sysid 200) switches the vehicle's mode, as a pilot's would."""
    out = _Capture()
    other = mavlink.MAVLink(out, srcSystem=200, srcComponent=190)
    other.send(
        mavlink.MAVLink_command_long_message(sysid, 1, 176, 0, 1, custom_mode, 0, 0, 0, 0, 0)
    )
    loop = asyncio.get_running_loop()
    transport, _ = await loop.create_datagram_endpoint(
        asyncio.DatagramProtocol, local_addr=("127.0.0.1", 0)
    )
    host, port = stub.endpoint(sysid).rsplit(":", 1)
    try:
        transport.sendto(out.frame, (host, int(port)))
    finally:
        transport.close()


def commands_after_second_heartbeat(tlog: Path, sysid: int, custom_mode: int) -> list[str]:
    """What the GCS (sysid 255) sent `sysid` after it was heard twice in `custom_mode`.

    Twice: once the GCS has had a whole heartbeat period to see the change.
    """
    log = mavutil.mavlink_connection(str(tlog), dialect="ardupilotmega")
    seen, sent = 0, []
    try:
        while (msg := log.recv_match()) is not None:
            kind = msg.get_type()
            if kind == "HEARTBEAT" and msg.get_srcSystem() == sysid:
                seen += msg.custom_mode == custom_mode
            elif (
                seen >= 2
                and msg.get_srcSystem() == 255
                and getattr(msg, "target_system", None) == sysid
            ):
                sent.append(kind)
    finally:
        log.close()
    return sent


@pytest.mark.parametrize("autopilot", ["ardupilot", "px4"])
async def test_pilot_takes_one_vehicle_mid_survey(autopilot: str, tmp_path: Path) -> None:
    """ArduPilot: a second ground station switches it to LOITER; PX4: an RC pilot to POSCTL."""
    mission = small_mission(vehicles=3)
    mode, custom_mode = ("LOITER", _LOITER) if autopilot == "ardupilot" else ("POSCTL", 3 << 16)

    async def pilot(stub: Stub) -> None:
        await wait_surveying(stub, 2)
        if autopilot == "ardupilot":
            await second_gcs_sets_mode(stub, 2, _LOITER)
        else:
            await stub.fault(2, "pilot")  # sticks centred: it holds where it is
        await until(lambda: stub.query(2), lambda t: t["mode"] == mode, timeout_s=30)

    # Their own GCS failsafes left off (at the defaults), so that its mode at the end is
    # the pilot's alone.
    mission = replace(mission, safety=replace(mission.safety, vehicle_params="ignore"))
    # At 5x: at 10x a loaded GCS's 0.1 s hiccup is 0.95 s of mission time without a
    # setpoint, and PX4 (COM_OF_LOSS_T 1 s, as it comes) fell back to Hold on its own.
    outcome, truth = await fly_with_stub(
        mission, tmp_path, autopilot=autopilot, during=pilot, speedup=5.0
    )
    assert outcome.status == "completed" and outcome.covered == outcome.n_hotspots
    v2 = next(v for v in outcome.vehicles if v.sysid == 2)
    assert v2.role == "pilot", v2
    assert any(f"{mode}, not commanded by the GCS" in f for f in v2.failsafes), v2.failsafes
    # Not waited for, never commanded again: still up there, the pilot's, at the end.
    assert truth[1]["mode"] == mode and truth[1]["armed"], truth[1]
    assert commands_after_second_heartbeat(tmp_path / "flight.tlog", 2, custom_mode) == []
    others = [v for v in outcome.vehicles if v.sysid != 2]
    assert all(v.role == "down" and v.landed == "on_ground" for v in others), others
    assert "vehicle 2: pilot" in str(outcome)


async def test_ardupilot_battery_failsafe_is_not_fought(tmp_path: Path) -> None:
    mission = small_mission(vehicles=3)
    # The autopilot's own low-battery action (BATT_LOW_MAH: 20 %) comes before ours.
    mission = replace(mission, safety=replace(mission.safety, reserve_battery_pct=5.0))

    async def drain(stub: Stub) -> None:
        await wait_surveying(stub, 3)
        await stub.fault(3, "battery_drain", factor=40.0)

    outcome, truth = await fly_with_stub(
        mission, tmp_path, during=drain, extra_args=("--param", "BATT_FS_LOW_ACT=3")
    )
    assert outcome.status == "completed" and outcome.covered == outcome.n_hotspots
    v3 = next(v for v in outcome.vehicles if v.sysid == 3)
    # BATT_FS_LOW_ACT 3 is "SmartRTL or RTL": either is going home, by the autopilot.
    assert v3.role in ("autopilot failsafe: SMART_RTL", "autopilot failsafe: RTL", "down"), v3
    assert not any("bringing it back" in f or "going home" in f for f in v3.failsafes)
    assert any("not commanded by the GCS" in f for f in v3.failsafes), v3.failsafes
    # Its own choice to the end: RTL / SMART_RTL, or LAND once the battery is critical.
    assert truth[2]["mode"] in ("SMART_RTL", "RTL", "LAND"), truth[2]


async def test_px4_return_on_losing_our_setpoints_is_not_fought(tmp_path: Path) -> None:
    """COM_OBL_RC_ACT as preflight leaves it (3, Return): the vehicle's own way home."""
    mission = small_mission(vehicles=2)

    async def deafen(stub: Stub) -> None:
        await wait_surveying(stub, 1)
        await stub.fault(1, "loss", in_pct=100.0)  # our setpoints stop reaching it
        await until(lambda: stub.query(1), lambda t: t["mode"] != "OFFBOARD", timeout_s=30)
        await stub.fault(1, "loss", in_pct=0.0)  # heard again: its Return is still its own

    outcome, truth = await fly_with_stub(mission, tmp_path, autopilot="px4", during=deafen)
    assert outcome.status == "completed" and outcome.covered == outcome.n_hotspots
    v1 = next(v for v in outcome.vehicles if v.sysid == 1)
    assert v1.role in ("autopilot failsafe: AUTO.RTL", "down"), v1
    assert any("AUTO.RTL, not commanded by the GCS" in f for f in v1.failsafes), v1.failsafes
    assert not any("back into OFFBOARD" in f for f in v1.failsafes), v1.failsafes
    assert truth[0]["mode"] in ("AUTO.RTL", "AUTO.LAND"), truth[0]


@pytest.mark.timeout(480)  # its own deadlines pass the suite's 120 s default
async def test_silent_during_return_ends_within_link_lost(tmp_path: Path) -> None:
    # One vehicle: a whole swarm falling silent at once is given a grace at a speedup.
    mission = small_mission(vehicles=1, hotspots=[(12, 12), (20, 14)])
    silenced_at: list[float] = []

    async def when_silent(stub: Stub) -> None:
        await until(lambda: stub.query(1), lambda t: t["silent"], timeout_s=120, every_s=0.02)
        silenced_at.append(time.time())

    outcome, _ = await fly_with_stub(
        mission,
        tmp_path,
        during=when_silent,
        speedup=_SPEEDUP,
        extra_args=("--silence-on-return", "1"),  # the moment it turns home, for good
    )
    # metrics.json is written as the flight ends: its time, less the silence's, in mission s.
    ended_s = ((tmp_path / "metrics.json").stat().st_mtime - silenced_at[0]) * _SPEEDUP
    assert outcome.status == "completed"
    assert [v.role for v in outcome.vehicles] == ["lost"], outcome.vehicles
    # link_lost_s plus a tick, and some room for a loaded machine; never timeouts.return_s.
    assert ended_s < mission.safety.link_lost_s + 3.0, ended_s


async def test_operator_rejoin_hands_the_vehicle_back(broker: Broker, tmp_path: Path) -> None:
    mission = with_mqtt(small_mission(vehicles=2), broker.url(prefix="bee"))
    base = base_of(mission)
    acks: list[dict[str, Any]] = []

    async def pilot_then_operator(stub: Stub) -> None:
        async with listening(broker, f"{base}/#") as ears:
            await wait_surveying(stub, 2)
            await second_gcs_sets_mode(stub, 2, _LOITER)
            # As the GCS publishes it: out of the plan, the pilot's.
            await ears.wait_for(
                f"{base}/vehicles/2/state", lambda doc: doc.get("role") == "pilot", timeout_s=30
            )
            await send(ears.client, base, {"id": "early", "command": "rtl", "sysid": 2})
            acks.append(await ack_of(ears, base, "early"))  # not ours: refused
            await send(ears.client, base, {"id": "back", "command": "rejoin", "sysid": 2})
            acks.append(await ack_of(ears, base, "back"))
            await until(lambda: stub.query(2), lambda t: t["mode"] == "GUIDED", timeout_s=30)

    outcome, truth = await fly_with_stub(mission, tmp_path, during=pilot_then_operator)
    assert not acks[0]["accepted"] and "rejoin first" in acks[0]["reason"], acks
    assert acks[1]["accepted"], acks
    assert outcome.status == "completed" and outcome.covered == outcome.n_hotspots
    v2 = next(v for v in outcome.vehicles if v.sysid == 2)
    assert any("handed back by the operator" in f for f in v2.failsafes), v2.failsafes
    assert v2.role == "down" and not truth[1]["armed"], (v2, truth[1])


async def test_a_gcs_stall_longer_than_link_lost_loses_nobody(tmp_path: Path) -> None:
    """A speedup the machine cannot hold for a moment: warned about, no vehicle lost."""
    mission = small_mission(vehicles=2)

    # The vehicles' own GCS-loss failsafes wait longer than the stall (their 5 s default
    # would rightly bring them home: we were gone that long).
    mission = replace(mission, safety=replace(mission.safety, gcs_loss_s=10))

    async def stall(stub: Stub) -> None:
        await wait_surveying(stub, 1)
        # 0.5 s of wall time at 10x: 5 s of mission time, past link_lost_s (3 s). The
        # GCS is starved (this test runs in its event loop); the vehicles were fine.
        time.sleep(0.5)  # noqa: ASYNC251

    outcome, _ = await fly_with_stub(
        mission, tmp_path, during=stall, extra_args=("--param", "FS_GCS_TIMEOUT=10")
    )
    assert outcome.status == "completed" and outcome.covered == outcome.n_hotspots
    assert not any("link lost" in f for v in outcome.vehicles for f in v.failsafes)
    (run,) = read_metrics(tmp_path)["runs"]
    assert run["gcs"]["stalls"] >= 1 and run["gcs"]["stalled_s"] >= 4.0, run["gcs"]
