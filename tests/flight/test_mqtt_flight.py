"""Flights with MQTT on: a real mosquitto, the stub as a real subprocess, `fly()` in between.

Every wait is on a condition (an MQTT message, the stub's true state or its
simulated clock), never on wall-clock time.
"""

from __future__ import annotations

import asyncio
import json
import logging
import math
from collections.abc import Callable, Coroutine
from dataclasses import replace
from pathlib import Path
from typing import Any

import aiomqtt
import numpy as np
import pytest

from bee_gcs.errors import AbortedError
from bee_gcs.flight import FlightOutcome, FlyOptions, fly
from bee_gcs.geo import cell_to_wgs84
from bee_gcs.mission import Mission
from sitl_stub.process import Stub, free_udp_port, open_stub
from tests.flight.helpers import read_metrics, small_mission, until
from tests.flight.test_fly import assert_all_down, fly_with_stub, home_of, wait_surveying
from tests.mqtt.broker import Broker, Listener, listening

pytestmark = pytest.mark.slow

_WAIT_S = 60.0  # generous: a loaded 2-core machine


def with_mqtt(mission: Mission, url: str) -> Mission:
    return replace(mission, mqtt=replace(mission.mqtt, url=url))


def base_of(mission: Mission, prefix: str = "bee") -> str:
    return f"{prefix}/{mission.name}"


async def send(client: aiomqtt.Client, base: str, command: dict[str, Any] | bytes) -> None:
    payload = command if isinstance(command, bytes) else json.dumps(command)
    await client.publish(f"{base}/cmd", payload, qos=1)


async def ack_of(ears: Listener, base: str, command_id: Any) -> dict[str, Any]:
    seen = await ears.wait_for(
        f"{base}/cmd/ack", lambda doc: doc["id"] == command_id, timeout_s=_WAIT_S
    )
    doc: dict[str, Any] = seen.doc
    return doc


async def sim_seconds_pass(stub: Stub, seconds: float) -> None:
    """Until the stub's simulated clock has advanced by `seconds` (mission time)."""
    start_s = (await stub.query(stub.sysids[0]))["sim_time_s"]
    await until(
        lambda: stub.query(stub.sysids[0]),
        lambda t: t["sim_time_s"] - start_s >= seconds,
        timeout_s=_WAIT_S,
    )


async def positions(stub: Stub) -> dict[int, tuple[float, float]]:
    out = {}
    for sysid in stub.sysids:
        truth = await stub.query(sysid)
        out[sysid] = (truth["north_m"], truth["east_m"])
    return out


async def stopped(stub: Stub, *, below_m_s: float = 0.3, for_s: float = 1.5) -> None:
    """Until every vehicle's true horizontal speed has stayed below `below_m_s` for `for_s`.

    Mission seconds: the top of an overshoot is slow too, but only for a moment.
    """
    since_s = None
    async with asyncio.timeout(_WAIT_S):
        while True:
            truths = [await stub.query(sysid) for sysid in stub.sysids]
            now_s = truths[0]["sim_time_s"]
            if any(math.hypot(*t["vel_ned_m_s"][:2]) >= below_m_s for t in truths):
                since_s = None
            elif since_s is None:
                since_s = now_s
            elif now_s - since_s >= for_s:
                return
            await asyncio.sleep(0.05)


async def fly_or_abort(
    mission: Mission, out_dir: Path, *, during: Callable[[Stub], Coroutine[Any, Any, None]]
) -> tuple[FlightOutcome | AbortedError, list[dict[str, Any]]]:
    """fly_with_stub, for a flight that may end aborted (AbortedError is returned)."""
    port = free_udp_port()
    async with open_stub(
        vehicles=mission.vehicles.count,
        speedup=10.0,
        fast_boot=True,
        home=home_of(mission),
        gcs=f"udpout:127.0.0.1:{port}",
    ) as stub:
        options = FlyOptions(
            connect=(f"udpin:127.0.0.1:{port}",), speedup=10.0, out_dir=out_dir, quiet=True
        )

        async def flight() -> FlightOutcome | AbortedError:
            try:
                return await fly(mission, options)
            except AbortedError as exc:
                return exc

        async with asyncio.TaskGroup() as tg:
            flown = tg.create_task(flight(), name="test.fly")
            tg.create_task(during(stub), name="test.during")
        truth = [await stub.query(sysid) for sysid in stub.sysids]
    return flown.result(), truth


async def test_operator_rtl_over_mqtt_and_events(broker: Broker, tmp_path: Path) -> None:
    mission = with_mqtt(small_mission(vehicles=3), broker.url(prefix="bee"))
    base = base_of(mission)
    seen: dict[str, list[Any]] = {"events": [], "cmd/ack": [], "state": []}

    async def operator(stub: Stub) -> None:
        async with aiomqtt.Client(broker.host, broker.port) as client:
            await client.subscribe(f"{base}/#")
            await wait_surveying(stub, 2)
            await send(client, base, {"id": "op-1", "command": "rtl", "sysid": 2})
            async with asyncio.timeout(_WAIT_S):
                async for message in client.messages:
                    topic = str(message.topic).removeprefix(base + "/")
                    key = "state" if topic.startswith("vehicles/") else topic
                    if key in seen and isinstance(message.payload, bytes):
                        seen[key].append(json.loads(message.payload))
                    events = [e["event"] for e in seen["events"]]
                    if seen["cmd/ack"] and "hotspot_covered" in events:
                        return

    outcome, truth = await fly_with_stub(mission, tmp_path, during=operator)
    assert seen["cmd/ack"][0]["accepted"] and seen["cmd/ack"][0]["id"] == "op-1"
    assert seen["state"]  # vehicle states were published
    v2 = next(v for v in outcome.vehicles if v.sysid == 2)
    assert any("operator: rtl" in f for f in v2.failsafes)
    assert outcome.covered == outcome.n_hotspots  # the others finished the job
    assert_all_down(truth)
    (run,) = read_metrics(tmp_path)["runs"]
    assert run["mqtt"]["connections"] >= 1


async def test_rtl_for_all_brings_the_swarm_home_and_aborts(broker: Broker, tmp_path: Path) -> None:
    mission = with_mqtt(small_mission(vehicles=3), broker.url(prefix="bee"))
    base = base_of(mission)
    acks: list[dict[str, Any]] = []

    async def operator(stub: Stub) -> None:
        async with listening(broker, f"{base}/cmd/ack") as ears:
            await wait_surveying(stub, 1)
            await send(ears.client, base, {"id": "all-home", "command": "rtl"})
            acks.append(await ack_of(ears, base, "all-home"))

    ended, truth = await fly_or_abort(mission, tmp_path, during=operator)
    assert acks[0]["accepted"] and acks[0]["command"] == "rtl", acks
    assert isinstance(ended, AbortedError), ended
    assert "over MQTT (rtl, command 'all-home')" in str(ended)
    assert_all_down(truth)
    assert all(v["mode"] == "RTL" for v in truth), [v["mode"] for v in truth]
    (run,) = read_metrics(tmp_path)["runs"]
    assert run["status"] == "aborted" and run["phase"] == "abort"
    assert "over MQTT" in run["reason"]
    assert [v["landed_state"] for v in run["vehicles"]] == ["on_ground"] * 3
    assert not any(v["armed"] for v in run["vehicles"])


async def test_added_hotspot_gets_covered(broker: Broker, tmp_path: Path) -> None:
    mission = with_mqtt(small_mission(vehicles=2), broker.url(prefix="bee"))
    base = base_of(mission)
    new_xy = (34.0, 34.0)  # far from the four hotspots of small_mission
    acks: list[dict[str, Any]] = []

    async def expert(stub: Stub) -> None:
        async with listening(broker, f"{base}/cmd/ack") as ears:
            await ears.client.subscribe(f"{base}/status", qos=1)
            await ears.wait_for(
                f"{base}/status", lambda d: d["phase"] == "survey", timeout_s=_WAIT_S
            )
            x, y = new_xy
            await send(ears.client, base, {"id": "exp-1", "command": "add_hotspot", "x": x, "y": y})
            acks.append(await ack_of(ears, base, "exp-1"))

    outcome, truth = await fly_with_stub(mission, tmp_path, during=expert)
    assert acks[0]["accepted"], acks
    assert outcome.status == "completed"
    assert outcome.covered == outcome.n_hotspots == 5
    assert_all_down(truth)
    (run,) = read_metrics(tmp_path)["runs"]
    assert run["covered"] == 5
    placements = json.loads((tmp_path / "placements.geojson").read_text())
    covered_at = [f["properties"]["hotspot_xy"] for f in placements["features"]]
    assert list(new_xy) in covered_at, covered_at


async def test_a_detection_from_the_detections_topic_gets_a_sensor(
    broker: Broker, tmp_path: Path
) -> None:
    mission = with_mqtt(small_mission(vehicles=2), broker.url(prefix="bee"))
    base = base_of(mission)
    lat, lon = cell_to_wgs84(mission, np.array([34.0, 34.0]))  # far from the four hotspots
    seen: list[dict[str, Any]] = []

    async def camera_pipeline(stub: Stub) -> None:
        async with listening(broker, f"{base}/cmd/ack") as ears:
            await ears.client.subscribe(f"{base}/events", qos=1)
            await ears.client.subscribe(f"{base}/status", qos=1)
            await ears.wait_for(
                f"{base}/status", lambda d: d["phase"] == "survey", timeout_s=_WAIT_S
            )
            detection = {"id": "cam-1", "lat": float(lat), "lon": float(lon), "source": "uav-9"}
            await ears.client.publish(f"{base}/detections", json.dumps(detection), qos=1)
            seen.append(await ack_of(ears, base, "cam-1"))
            event = await ears.wait_for(
                f"{base}/events", lambda d: d["event"] == "hotspot_detected", timeout_s=_WAIT_S
            )
            seen.append(event.doc)

    outcome, truth = await fly_with_stub(mission, tmp_path, during=camera_pipeline)
    ack, event = seen
    assert ack["accepted"] and ack["command"] == "detection", ack
    assert event["data"]["source"] == "uav-9" and event["data"]["index"] == 4
    assert outcome.status == "completed"
    assert outcome.covered == outcome.n_hotspots == 5
    assert_all_down(truth)
    placements = json.loads((tmp_path / "placements.geojson").read_text())
    covered_at = [f["properties"]["hotspot_xy"] for f in placements["features"]]
    assert [34.0, 34.0] in [[round(c, 6) for c in xy] for xy in covered_at], covered_at


async def test_malformed_and_unknown_commands_are_rejected(broker: Broker, tmp_path: Path) -> None:
    mission = with_mqtt(small_mission(vehicles=2), broker.url(prefix="bee"))
    base = base_of(mission)
    acks: dict[str, dict[str, Any]] = {}

    async def operator(stub: Stub) -> None:
        async with listening(broker, f"{base}/cmd/ack") as ears:
            await wait_surveying(stub, 1)
            await send(ears.client, base, b"{not json")
            acks["malformed"] = await ack_of(ears, base, None)
            await send(ears.client, base, {"id": "u1", "command": "fly_away"})
            acks["unknown"] = await ack_of(ears, base, "u1")
            await send(ears.client, base, {"id": "r1", "command": "resume"})  # the flight's call
            acks["resume"] = await ack_of(ears, base, "r1")

    outcome, truth = await fly_with_stub(mission, tmp_path, during=operator)
    assert not acks["malformed"]["accepted"]
    assert acks["malformed"]["reason"].startswith("payload: not JSON"), acks
    assert not acks["unknown"]["accepted"] and acks["unknown"]["command"] is None
    assert 'unknown command "fly_away"' in acks["unknown"]["reason"], acks
    assert acks["resume"] == acks["resume"] | {"accepted": False, "reason": "not paused"}
    assert outcome.status == "completed" and outcome.covered == outcome.n_hotspots
    assert_all_down(truth)
    (run,) = read_metrics(tmp_path)["runs"]
    assert run["mqtt"]["commands_rejected"] == 2  # by the bridge; the resume by the flight


async def test_broker_restart_mid_flight(broker: Broker, tmp_path: Path) -> None:
    mission = with_mqtt(small_mission(vehicles=2), broker.url(prefix="bee"))
    base = base_of(mission)
    states = f"{base}/vehicles/+/state"
    after: list[dict[str, Any]] = []

    async def chaos(stub: Stub) -> None:
        async with listening(broker, states) as ears:
            await ears.wait_for(states, timeout_s=_WAIT_S)
        await wait_surveying(stub, 1)
        await asyncio.to_thread(broker.stop)  # killed, as a crash would
        await sim_seconds_pass(stub, 2.0)  # the flight goes on without it
        await asyncio.to_thread(broker.start)  # the same port
        async with listening(broker, states) as ears:
            after.append((await ears.wait_for(states, timeout_s=_WAIT_S)).doc)

    outcome, truth = await fly_with_stub(mission, tmp_path, during=chaos)
    assert after, "no state published after the restart"
    assert outcome.status == "completed" and outcome.covered == outcome.n_hotspots
    assert_all_down(truth)
    (run,) = read_metrics(tmp_path)["runs"]
    assert run["mqtt"]["connections"] >= 2


async def test_wrong_credentials_one_error_and_the_flight_flies(
    make_broker: Callable[..., Broker], tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    caplog.set_level(logging.INFO)
    broker = make_broker(users={"field": "right-password"})
    await asyncio.to_thread(broker.start)
    url = broker.url(prefix="bee", user="field", password="wrong-s3cret")
    mission = with_mqtt(small_mission(vehicles=2), url)

    outcome, truth = await fly_with_stub(mission, tmp_path)
    assert outcome.status == "completed" and outcome.covered == outcome.n_hotspots
    assert_all_down(truth)
    errors = [r.getMessage() for r in caplog.records if r.levelno >= logging.ERROR]
    assert len(errors) == 1, errors
    assert "credentials of user 'field'" in errors[0], errors
    assert "wrong-s3cret" not in caplog.text
    (run,) = read_metrics(tmp_path)["runs"]
    assert run["mqtt"]["connections"] == 0 and run["mqtt"]["attempts"] >= 1
    assert "wrong-s3cret" not in (tmp_path / "metrics.json").read_text()


async def test_pause_holds_then_resume_completes(broker: Broker, tmp_path: Path) -> None:
    mission = with_mqtt(small_mission(vehicles=2), broker.url(prefix="bee"))
    base = base_of(mission)
    acks: dict[str, dict[str, Any]] = {}
    moved_m: dict[int, float] = {}

    async def operator(stub: Stub) -> None:
        async with listening(broker, f"{base}/cmd/ack") as ears:
            await wait_surveying(stub, 1)
            await send(ears.client, base, {"id": "p1", "command": "pause"})
            acks["pause"] = await ack_of(ears, base, "p1")
            await stopped(stub)  # braked, overshot and came back to the hold point
            held = await positions(stub)
            await sim_seconds_pass(stub, 4.0)
            now = await positions(stub)
            moved_m.update({k: math.dist(held[k], now[k]) for k in held})
            await send(ears.client, base, {"id": "r1", "command": "resume"})
            acks["resume"] = await ack_of(ears, base, "r1")

    outcome, truth = await fly_with_stub(mission, tmp_path, during=operator)
    assert acks["pause"]["accepted"] and acks["resume"]["accepted"], acks
    assert moved_m and all(d < 1.5 for d in moved_m.values()), moved_m
    assert outcome.status == "completed" and outcome.covered == outcome.n_hotspots
    assert_all_down(truth)
