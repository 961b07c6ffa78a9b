"""--mqtt: a replay streams the swarm through the MQTT bridge to a real broker (mosquitto)."""

from __future__ import annotations

import asyncio
import json
import shutil
from pathlib import Path

import aiomqtt
import pytest

from bee_gcs.mission import Mission
from bee_gcs.replay import ReplayOptions, replay
from sitl_stub.process import free_tcp_port

from .logs import two_vehicle_flight
from .test_truth import write_truth

pytestmark = pytest.mark.slow


async def test_replay_publishes_vehicle_states_and_covered_events(
    tmp_path: Path, hand_mission: Mission
) -> None:
    port = free_tcp_port()
    conf = tmp_path / "mosquitto.conf"
    conf.write_text(f"listener {port} 127.0.0.1\nallow_anonymous true\n")
    broker = await asyncio.create_subprocess_exec(
        shutil.which("mosquitto") or "mosquitto", "-c", str(conf),
        stdout=asyncio.subprocess.DEVNULL, stderr=asyncio.subprocess.DEVNULL,
    )  # fmt: skip
    tlog = two_vehicle_flight(hand_mission).write(tmp_path / "hand.tlog")
    # The listed hotspots as the truth: each is found (and told) when it is covered.
    points = [{"x": h.x, "y": h.y} for h in hand_mission.hotspots]
    truth = write_truth(tmp_path / "truth.geojson", hand_mission, points)
    got: dict[str, list[dict]] = {}
    try:
        async with asyncio.timeout(30):
            while True:
                try:
                    client = aiomqtt.Client("127.0.0.1", port)
                    await client.__aenter__()
                    break
                except aiomqtt.MqttError:
                    await asyncio.sleep(0.1)
        try:
            await client.subscribe("bees/#", qos=1)

            async def collect() -> None:
                async for message in client.messages:
                    payload = message.payload
                    assert isinstance(payload, bytes)
                    got.setdefault(str(message.topic), []).append(json.loads(payload))

            async with asyncio.TaskGroup() as tg:
                listener = tg.create_task(collect(), name="test.collect")
                summary = await replay(
                    tlog,
                    hand_mission,
                    ReplayOptions(speed=8.0, mqtt=f"mqtt://127.0.0.1:{port}/bees", truth=truth),
                )
                # The bridge flushed its outbox on the way out: wait for it to arrive.
                async with asyncio.timeout(10):
                    while len(_events(got, "hotspot_detected")) < 3:  # noqa: ASYNC110
                        await asyncio.sleep(0.02)
                listener.cancel()
        finally:
            await client.__aexit__(None, None, None)
    finally:
        broker.terminate()
        await broker.wait()
    assert summary.covered == 3
    base = "bees/replay-hand"
    assert got.get(f"{base}/vehicles/1/state") and got.get(f"{base}/vehicles/2/state")
    for kind in ("hotspot_covered", "hotspot_detected"):
        # Covered: the listed hotspots (0..2), and each find's own row (3..5) as well.
        told = sorted((e["sysid"], e["data"]["hotspot"]) for e in _events(got, kind))
        assert [t for t in told if t[1] < 3] == [(1, 0), (1, 1), (2, 2)], (kind, told)


def _events(got: dict[str, list[dict]], kind: str) -> list[dict]:
    """The published events of one kind."""
    events = got.get("bees/replay-hand/events", [])
    return [e for e in events if e.get("event") == kind]
