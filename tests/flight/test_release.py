"""A vehicle out of our hands is sent nothing but HEARTBEATs, and one the operator sent
home stays ours (issue 18): flights against the stub process, the wire recorded by a
relay of its own between `fly` and the stub."""

from __future__ import annotations

import asyncio
from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest

from bee_gcs.errors import MissionFailedError
from bee_gcs.flight import FlightOutcome, FlyOptions, fly
from bee_gcs.mission import Mission
from sitl_stub.process import Stub, open_stub
from tests.flight.helpers import small_mission, until
from tests.flight.recorder import Recorder
from tests.flight.test_fly import fly_with_stub, home_of, wait_surveying
from tests.flight.test_mqtt_flight import ack_of, base_of, send, with_mqtt
from tests.mqtt.broker import Broker, listening

pytestmark = pytest.mark.slow

_POSCTL = 3 << 16  # PX4 custom_mode
_SPEEDUP = 5.0


async def fly_recorded(
    mission: Mission, out_dir: Path, during: Any, *, autopilot: str = "px4"
) -> tuple[FlightOutcome | MissionFailedError, list[dict[str, Any]], Recorder]:
    """Fly `mission` against a stub whose every frame passes through a `Recorder`; the
    outcome, or the failure (the recording is what the test looks at first)."""
    recorder = Recorder()
    async with recorder.running(), open_stub(
        vehicles=mission.vehicles.count, autopilot=autopilot, speedup=_SPEEDUP,
        fast_boot=True, home=home_of(mission), gcs=f"udpout:127.0.0.1:{recorder.stub_port}",
    ) as stub:  # fmt: skip
        options = FlyOptions(
            connect=(f"udpin:127.0.0.1:{recorder.fly_port}",),
            speedup=_SPEEDUP,
            out_dir=out_dir,
            quiet=True,
        )

        async def flown() -> FlightOutcome | MissionFailedError:
            try:
                return await fly(mission, options)
            except MissionFailedError as exc:
                return exc

        async with asyncio.TaskGroup() as tg:
            flight = tg.create_task(flown(), name="test.fly")
            tg.create_task(during(stub), name="test.during")
        truth = [await stub.query(sysid) for sysid in stub.sysids]
    return flight.result(), truth, recorder


@pytest.mark.parametrize("telemetry_hz", [5.0, 0.5], ids=["ticks", "a-tick-late"])
@pytest.mark.timeout(480)  # its own deadlines pass the suite's 120 s default
async def test_a_vehicle_a_pilot_takes_during_take_off_is_sent_only_heartbeats(
    telemetry_hz: float, tmp_path: Path
) -> None:
    """Our OFFBOARD for vehicle 2 goes unanswered (its radio drops what we send), and
    while we retry, its pilot switches to Position: the retries stop, and so does the
    take-off; nothing but HEARTBEATs reaches it afterwards, its radio back or not. With
    the preflight audit as it comes (`ensure`). At 0.5 Hz the watch's tick (2 s) comes
    after our mode command: the Position it shows then is still the pilot's (a loaded
    GCS's late tick once took it for ours, and the flight hung on vehicle 2)."""
    mission = small_mission(vehicles=2)
    mission = replace(mission, rates=replace(mission.rates, telemetry_hz=telemetry_hz))

    async def deaf_then_pilot(stub: Stub) -> None:
        # The take-off began: every vehicle is sent setpoints before its mode command.
        await until(lambda: stub.query(1), lambda t: t["setpoint_age_s"] is not None, every_s=0.01)
        await stub.fault(2, "loss", in_pct=100.0)
        await stub.fault(2, "pilot")  # Position, with its RC link
        await until(lambda: stub.query(2), lambda t: t["mode"] == "POSCTL", timeout_s=30)
        await until(lambda: stub.query(1), lambda t: t["alt_m"] > 29.0, timeout_s=120)
        await stub.fault(2, "loss", in_pct=0.0)  # its radio hears us again

    outcome, truth, recorder = await fly_recorded(mission, tmp_path, deaf_then_pilot)
    # From the HEARTBEAT in Position a whole watch tick after the first (the GCS has had
    # its tick to see it): the second at 5 Hz, the fourth at 0.5 Hz (1 Hz HEARTBEATs).
    seen = recorder.heartbeats_from(2, _POSCTL)
    judged = 1 + round(1.0 / telemetry_hz)
    assert len(seen) > judged, f"vehicle 2 reported Position {len(seen)} times"
    after = recorder.sent_to(2, after_s=seen[judged])
    assert after and set(after) == {"HEARTBEAT"}, sorted(set(after))
    assert truth[1]["mode"] == "POSCTL", truth[1]  # the pilot's, to the end
    assert isinstance(outcome, FlightOutcome), outcome
    v2 = next(v for v in outcome.vehicles if v.sysid == 2)
    assert any("POSCTL, not commanded by the GCS" in f for f in v2.failsafes), v2.failsafes
    assert outcome.covered == outcome.n_hotspots  # vehicle 1 covered its share


@pytest.mark.timeout(480)  # its own deadlines pass the suite's 120 s default
async def test_the_operators_rtl_for_one_vehicle_keeps_it_ours(
    broker: Broker, tmp_path: Path
) -> None:
    """Sent home by the operator, it is `home` (ours) until it is down: the watch's next
    ticks do not hand it to a pilot, nor its RTL to the autopilot."""
    mission = with_mqtt(small_mission(vehicles=2), broker.url(prefix="bee"))
    base = base_of(mission)
    roles: list[str] = []

    async def operator(stub: Stub) -> None:
        async with listening(broker, f"{base}/#") as ears:
            await wait_surveying(stub, 2)
            await send(ears.client, base, {"id": "home2", "command": "rtl", "sysid": 2})
            ack = await ack_of(ears, base, "home2")
            assert ack["accepted"], ack
            start = len(ears.seen)
            await ears.wait_for(
                f"{base}/vehicles/2/state", lambda doc: doc.get("role") == "down", timeout_s=120
            )
            roles.extend(s.doc["role"] for s in ears.seen[start:] if s.topic.endswith("2/state"))

    outcome, truth = await fly_with_stub(mission, tmp_path, during=operator)
    assert set(roles) <= {"home", "down"}, roles
    v2 = next(v for v in outcome.vehicles if v.sysid == 2)
    assert any("operator: rtl" in f for f in v2.failsafes), v2.failsafes
    assert not any(" now " in f or "not commanded" in f for f in v2.failsafes), v2.failsafes
    assert v2.role == "down" and not truth[1]["armed"], (v2, truth[1])
