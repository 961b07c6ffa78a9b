"""A flight with MQTT on: state and events out, an operator's RTL in (a real mosquitto)."""

from __future__ import annotations

import asyncio
import json
from dataclasses import replace
from pathlib import Path
from typing import Any

import aiomqtt
import pytest

from sitl_stub.process import Stub
from tests.flight.helpers import read_metrics, small_mission
from tests.flight.test_fly import assert_all_down, fly_with_stub, wait_surveying
from tests.mqtt.broker import Broker

pytestmark = pytest.mark.slow


async def test_operator_rtl_over_mqtt_and_events(broker: Broker, tmp_path: Path) -> None:
    mission = small_mission(vehicles=3)
    mission = replace(mission, mqtt=replace(mission.mqtt, url=broker.url(prefix="bee")))
    base = f"bee/{mission.name}"
    seen: dict[str, list[Any]] = {"events": [], "cmd/ack": [], "state": []}

    async def operator(stub: Stub) -> None:
        async with aiomqtt.Client(broker.host, broker.port) as client:
            await client.subscribe(f"{base}/#")
            await wait_surveying(stub, 2)
            await client.publish(
                f"{base}/cmd", json.dumps({"id": "op-1", "command": "rtl", "sysid": 2}), qos=1
            )
            async with asyncio.timeout(60):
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
