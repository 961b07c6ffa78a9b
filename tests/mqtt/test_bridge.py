"""The MQTT bridge against a real mosquitto broker: no mocks of aiomqtt."""

from __future__ import annotations

import asyncio
import logging
import os
import signal
import sys
import textwrap
from collections.abc import Callable
from pathlib import Path

import aiomqtt
import pytest

from bee_gcs.commands import DetectionCommand, RejoinCommand, RtlCommand
from bee_gcs.mqtt import CoverageSnapshot, MqttParams, SwarmSnapshot, VehicleSnapshot
from sitl_stub.process import free_tcp_port
from tests.mqtt.broker import (
    MISSION,
    Broker,
    eventually,
    listening,
    make_bridge,
    running,
)

BASE = f"test/{MISSION}"
ROOT = str(Path(__file__).resolve().parents[2])


def snapshot(t_s: float = 1.0, phase: str = "survey") -> SwarmSnapshot:
    return SwarmSnapshot(
        t_s=t_s,
        phase=phase,
        vehicles=(
            VehicleSnapshot(
                1,
                x=10.0,
                y=20.0,
                lat_deg=-3.46,
                lon_deg=-62.21,
                rel_alt_m=30.0,
                battery_pct=90.0,
                mode="GUIDED",
                armed=True,
                link_pct=99.0,
                role="plan",
            ),
            VehicleSnapshot(2, mode="STABILIZE"),
        ),
        coverage=CoverageSnapshot(
            covered=3, total=20, weighted_covered=5.0, weighted_total=30.0, elapsed_s=t_s
        ),
    )


async def test_subscriber_sees_state_coverage_events_and_retained_status(broker: Broker) -> None:
    bridge = make_bridge(broker)
    async with listening(broker) as sub, running(bridge):
        bridge.update(snapshot(t_s=4.5))
        bridge.event(
            "hotspot_covered",
            t_s=4.5,
            sysid=1,
            message="hotspot 3",
            data={"index": 3, "x": 12.0, "y": 40.0},
        )
        one = await sub.wait_for(f"{BASE}/vehicles/1/state")
        assert one.doc["sysid"] == 1 and one.doc["x"] == 10.0 and one.doc["armed"] is True
        assert one.doc["phase"] == "survey" and one.doc["role"] == "plan"
        assert one.doc["t_s"] == 4.5 and one.doc["mode"] == "GUIDED"
        two = await sub.wait_for(f"{BASE}/vehicles/2/state")
        assert two.doc["x"] is None and two.doc["battery_pct"] is None
        cov = await sub.wait_for(f"{BASE}/coverage")
        assert cov.doc["covered"] == 3 and cov.doc["total"] == 20 and cov.doc["fraction"] == 0.15
        assert cov.doc["weighted_covered"] == 5.0 and cov.doc["elapsed_s"] == 4.5
        hot = await sub.wait_for(f"{BASE}/events", lambda d: d["event"] == "hotspot_covered")
        assert hot.doc["sysid"] == 1 and hot.doc["data"] == {"index": 3, "x": 12.0, "y": 40.0}
        phase = await sub.wait_for(f"{BASE}/events", lambda d: d["event"] == "phase_changed")
        assert phase.doc["data"] == {"from": None, "to": "survey"}
        # The status is retained: a subscriber arriving later still gets it.
        await eventually(lambda: bridge.stats.published >= 3)
        async with listening(broker, f"{BASE}/status") as late:
            status = await late.wait_for(f"{BASE}/status")
        assert status.retain and status.doc["state"] == "online"
        assert status.doc["phase"] == "survey" and status.doc["mission"] == MISSION
        # States are sampled, not queued: two updates between samples publish only the latter.
        n = len(sub.on(f"{BASE}/vehicles/1/state"))
        bridge.update(snapshot(t_s=5.0))
        bridge.update(snapshot(t_s=6.0))
        latest = await sub.wait_for(f"{BASE}/vehicles/1/state", lambda d: d["t_s"] >= 5.0)
        assert latest.doc["t_s"] == 6.0
        assert len(sub.on(f"{BASE}/vehicles/1/state")) == n + 1


async def test_clean_exit_publishes_retained_offline(broker: Broker) -> None:
    bridge = make_bridge(broker)
    async with listening(broker, f"{BASE}/events") as sub:
        async with running(bridge):
            bridge.update(snapshot(phase="done"))
            await eventually(lambda: bridge.stats.published >= 2)
            # Queued just before the exit: flushed before the goodbye.
            bridge.event("failsafe", t_s=9.0, message="last words")
        last = await sub.wait_for(f"{BASE}/events", lambda d: d["message"] == "last words")
        assert last.doc["event"] == "failsafe"
    async with listening(broker, f"{BASE}/status") as late:
        status = await late.wait_for(f"{BASE}/status")
    assert status.retain
    assert status.doc["state"] == "offline" and status.doc["phase"] == "done"
    assert status.doc["reason"] == "ground station stopped"


_BRIDGE_PROCESS = textwrap.dedent(
    """
    import asyncio, sys
    from bee_gcs.geo import Origin
    from bee_gcs.mission import Grid
    from bee_gcs.mqtt import MqttBridge, SwarmSnapshot

    async def main():
        bridge = MqttBridge(sys.argv[1], mission_name=sys.argv[2], grid=Grid(100, 100),
                            origin=Origin())
        bridge.update(SwarmSnapshot(t_s=0.0, phase="survey"))
        await bridge.run()

    asyncio.run(main())
    """
)


async def test_last_will_marks_offline_when_the_process_dies(broker: Broker) -> None:
    proc = await asyncio.create_subprocess_exec(
        sys.executable,
        "-c",
        _BRIDGE_PROCESS,
        broker.url(),
        MISSION,
        env={**os.environ, "PYTHONPATH": ROOT},
    )
    try:
        async with listening(broker, f"{BASE}/status") as sub:
            online = await sub.wait_for(f"{BASE}/status", lambda d: d["state"] == "online")
            assert online.doc["phase"] == "survey"
            proc.send_signal(signal.SIGKILL)
            await proc.wait()
            offline = await sub.wait_for(f"{BASE}/status", lambda d: d["state"] == "offline")
        assert offline.doc == {
            "state": "offline",
            "mission": MISSION,
            "phase": None,
            "reason": "connection lost",
            "time": None,
        }
        async with listening(broker, f"{BASE}/status") as late:
            retained = await late.wait_for(f"{BASE}/status")
        assert retained.retain and retained.doc["state"] == "offline"
    finally:
        if proc.returncode is None:
            proc.kill()
            await proc.wait()


async def publish(
    broker: Broker, payload: bytes | str, *, retain: bool = False, topic: str = f"{BASE}/cmd"
) -> None:
    async with aiomqtt.Client(broker.host, broker.port) as client:
        await client.publish(topic, payload, qos=1, retain=retain)


async def test_malformed_and_unknown_commands_are_rejected_on_the_ack_topic(
    broker: Broker,
) -> None:
    # A retained command would be replayed at every reconnect: refused when it comes so.
    await publish(broker, '{"id": "r1", "command": "pause"}', retain=True)
    bridge = make_bridge(broker)
    async with listening(broker, f"{BASE}/cmd/ack") as sub, running(bridge):
        retained = await sub.wait_for(f"{BASE}/cmd/ack", lambda d: d["id"] == "r1")
        assert retained.doc["reason"] == "retained: publish commands without retain"
        await publish(broker, b"{not json")
        bad = await sub.wait_for(f"{BASE}/cmd/ack", lambda d: d["id"] is None)
        assert bad.doc["id"] is None and bad.doc["accepted"] is False
        assert bad.doc["reason"].startswith("payload: not JSON")
        await publish(broker, '{"id": "u1", "command": "fly_away"}')
        unknown = await sub.wait_for(f"{BASE}/cmd/ack", lambda d: d["id"] == "u1")
        assert unknown.doc["accepted"] is False and unknown.doc["command"] is None
        assert 'unknown command "fly_away"' in unknown.doc["reason"]
        await publish(broker, '{"id": 7, "command": "add_hotspot", "x": 140, "y": 3}')
        outside = await sub.wait_for(f"{BASE}/cmd/ack", lambda d: d["id"] == 7)
        assert outside.doc["command"] == "add_hotspot"
        assert outside.doc["reason"] == "add_hotspot.x: 140 is outside the grid (0..99)"
        assert bridge.command_nowait() is None
        assert bridge.stats.commands_rejected == 4 and bridge.stats.commands_received == 0
    await publish(broker, b"", retain=True)  # clear the retained command


async def test_a_valid_command_reaches_the_flight_and_its_ack_is_published(broker: Broker) -> None:
    bridge = make_bridge(broker)
    async with listening(broker, f"{BASE}/cmd/ack") as sub, running(bridge):
        await eventually(lambda: bridge.stats.connected)
        await publish(broker, '{"id": "c1", "command": "rtl", "sysid": 2}')
        async with asyncio.timeout(10):
            command = await anext(aiter(bridge.commands()))
        assert command == RtlCommand("c1", sysid=2)
        bridge.ack(command, accepted=False, reason="vehicle 2 is not in this flight")
        ack = await sub.wait_for(f"{BASE}/cmd/ack", lambda d: d["id"] == "c1")
        assert ack.doc["command"] == "rtl" and ack.doc["accepted"] is False
        assert ack.doc["reason"] == "vehicle 2 is not in this flight"
        # The same id again is a duplicate: rejected by the bridge, never seen by the flight.
        await publish(broker, '{"id": "c1", "command": "rtl"}')
        dup = await sub.wait_for(f"{BASE}/cmd/ack", lambda d: d["reason"].startswith("duplicate"))
        assert dup.doc["id"] == "c1"
        await publish(broker, '{"id": "c2", "command": "land"}')
        await eventually(lambda: bridge.stats.commands_received == 2)
        land = bridge.command_nowait()
        assert land is not None and land.name == "land" and land.id == "c2"
        bridge.ack(land, accepted=True)
        ok = await sub.wait_for(f"{BASE}/cmd/ack", lambda d: d["id"] == "c2")
        assert ok.doc == {**ok.doc, "command": "land", "accepted": True, "reason": ""}
        # The operator hands vehicle 3 back to the plan (issue 14).
        await publish(broker, '{"id": "c3", "command": "rejoin", "sysid": 3}')
        async with asyncio.timeout(10):
            assert await anext(aiter(bridge.commands())) == RejoinCommand("c3", sysid=3)


async def test_detections_topic_feeds_detections_through_the_same_path(broker: Broker) -> None:
    bridge = make_bridge(broker)
    topic = f"{BASE}/detections"
    async with listening(broker, f"{BASE}/cmd/ack") as sub, running(bridge):
        await eventually(lambda: bridge.stats.connected)
        await publish(broker, '{"id": "d1", "x": 12, "y": 40, "source": "team-2"}', topic=topic)
        async with asyncio.timeout(10):
            got = await anext(aiter(bridge.commands()))
        assert got == DetectionCommand("d1", 12.0, 40.0, "team-2", 1.0)
        await publish(broker, '{"id": "d2", "x": 12, "y": 40, "confidence": 2}', topic=topic)
        bad = await sub.wait_for(f"{BASE}/cmd/ack", lambda d: d["id"] == "d2")
        assert bad.doc["command"] == "detection" and bad.doc["accepted"] is False
        assert bad.doc["reason"] == "detection.confidence: a probability in (0, 1] (got 2)"
        await publish(broker, '{"id": "d3", "command": "land"}', topic=topic)
        land = await sub.wait_for(f"{BASE}/cmd/ack", lambda d: d["id"] == "d3")
        assert land.doc["reason"] == 'command: only detection here (got "land")'
        # QoS 1 may deliver twice: the same id is a duplicate, never fed twice.
        await publish(broker, '{"id": "d1", "x": 12, "y": 40, "source": "team-2"}', topic=topic)
        dup = await sub.wait_for(f"{BASE}/cmd/ack", lambda d: d["reason"].startswith("duplicate"))
        assert dup.doc["id"] == "d1"
        assert bridge.command_nowait() is None


async def test_a_full_command_queue_rejects_instead_of_growing(broker: Broker) -> None:
    bridge = make_bridge(broker, params=MqttParams(command_queue_size=2))
    async with listening(broker, f"{BASE}/cmd/ack") as sub, running(bridge):
        await eventually(lambda: bridge.stats.connected)
        for i in range(3):
            await publish(broker, f'{{"id": {i}, "command": "pause"}}')
        busy = await sub.wait_for(f"{BASE}/cmd/ack", lambda d: d["id"] == 2)
        assert busy.doc["reason"] == "busy: 2 commands not yet handled"
        assert [bridge.command_nowait(), bridge.command_nowait(), bridge.command_nowait()] == [
            bridge_cmd for bridge_cmd in _pauses(2)
        ] + [None]


def _pauses(n: int) -> list[object]:
    from bee_gcs.commands import PauseCommand

    return [PauseCommand(i) for i in range(n)]


async def test_broker_killed_and_restarted_publishing_resumes(broker: Broker) -> None:
    bridge = make_bridge(broker)
    async with running(bridge):
        async with listening(broker, f"{BASE}/vehicles/#") as sub:
            bridge.update(snapshot(t_s=1.0))
            await sub.wait_for(f"{BASE}/vehicles/1/state", lambda d: d["t_s"] == 1.0)
        await asyncio.to_thread(broker.stop)
        await eventually(lambda: not bridge.stats.connected)
        # The flight keeps feeding it while the broker is down: nothing blocks or raises.
        bridge.update(snapshot(t_s=2.0))
        bridge.event("vehicle_lost", t_s=2.0, sysid=2, message="link lost")
        await asyncio.to_thread(broker.start)
        async with listening(broker, f"{BASE}/#") as sub:
            state = await sub.wait_for(f"{BASE}/vehicles/1/state", lambda d: d["t_s"] == 2.0)
            assert state.doc["sysid"] == 1
            status = await sub.wait_for(f"{BASE}/status")
            assert status.doc["state"] == "online"
        assert bridge.stats.connections == 2


async def test_broker_down_at_start_does_not_block_and_connects_later(
    make_broker: Callable[..., Broker],
) -> None:
    broker = make_broker(port=free_tcp_port())
    bridge = make_bridge(broker)
    async with running(bridge) as task:
        bridge.update(snapshot(t_s=3.0))  # returns at once with no broker
        await eventually(lambda: bridge.stats.attempts >= 3)
        assert not task.done() and not bridge.stats.connected
        assert bridge.stats.last_error
        await asyncio.to_thread(broker.start)
        await eventually(lambda: bridge.stats.connected)
        async with listening(broker) as sub:
            await sub.wait_for(f"{BASE}/vehicles/1/state", lambda d: d["t_s"] == 3.0)
            status = await sub.wait_for(f"{BASE}/status")
        assert status.retain and status.doc == {**status.doc, "state": "online", "phase": "survey"}


async def test_wrong_credentials_log_one_clear_error_and_raise_nothing(
    make_broker: Callable[..., Broker], caplog: pytest.LogCaptureFixture
) -> None:
    broker = make_broker(users={"field": "s3cret"})
    broker.start()
    bridge = make_bridge(broker, url=broker.url(user="field", password="wrong"))
    with caplog.at_level(logging.INFO, logger="bee_gcs.mqtt"):
        async with running(bridge) as task:
            bridge.update(snapshot())
            await eventually(lambda: bridge.stats.attempts >= 4)
            assert not task.done() and bridge.stats.connections == 0
    # Ours only: aiomqtt 2.5.1 may log an asyncio callback error when cancelled mid-connect.
    errors = [
        r
        for r in caplog.records
        if r.levelno >= logging.ERROR and r.name.startswith("bee_gcs.mqtt.")
    ]
    assert len(errors) == 1, [r.getMessage() for r in errors]
    message = errors[0].getMessage()
    assert "refused the credentials of user 'field'" in message
    assert "wrong" not in message  # never log the password
    # The right password connects.
    good = make_bridge(broker, url=broker.url(user="field", password="s3cret"))
    async with running(good):
        await eventually(lambda: good.stats.connected)


async def test_outbox_drops_the_oldest_when_full_and_counts(broker: Broker) -> None:
    bridge = make_bridge(broker, params=MqttParams(outbox_size=5, backoff_max_s=0.2))
    for i in range(12):  # not connected yet: they wait in the outbox
        bridge.event("failsafe", t_s=float(i), sysid=1, data={"seq": i})
    assert bridge.stats.dropped == 7
    async with listening(broker, f"{BASE}/events") as sub, running(bridge):
        await sub.wait_for(f"{BASE}/events", lambda d: d["data"]["seq"] == 11)
        assert [d["data"]["seq"] for d in sub.on(f"{BASE}/events")] == [7, 8, 9, 10, 11]
        assert bridge.stats.published == 5 and bridge.stats.dropped == 7


async def test_mqtts_with_a_ca_file(make_broker: Callable[..., Broker]) -> None:
    broker = make_broker(tls=True)
    broker.start()
    ca_file = str(broker.directory / "ca.pem")
    url = f"mqtts://{broker.host}:{broker.tls_port}/test"
    bridge = make_bridge(broker, url=url, ca_file=ca_file)
    async with listening(broker) as sub, running(bridge):  # the listener uses the plain port
        bridge.update(snapshot(t_s=8.0))
        state = await sub.wait_for(f"{BASE}/vehicles/1/state", lambda d: d["t_s"] == 8.0)
        assert state.doc["sysid"] == 1
    # Without the CA the server's certificate is not trusted: it logs and keeps retrying.
    untrusted = make_bridge(broker, url=url)
    async with running(untrusted):
        await eventually(lambda: untrusted.stats.attempts >= 2)
        assert not untrusted.stats.connected
        assert "CERTIFICATE_VERIFY_FAILED" in (untrusted.stats.last_error or "")
