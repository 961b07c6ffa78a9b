"""Live swarm state out and operator commands in over MQTT; the only package importing aiomqtt.

`connection` (URL, TLS), `payloads` (topics, snapshots, the JSON on the wire),
`inbox` (commands in, through `bee_gcs.commands`), `outbox` (bounded, drop
oldest), `bridge` (the background task the flight feeds) and `cancellation`
(two Python 3.11 asyncio workarounds it needs). docs/MQTT.md.
"""

from bee_gcs.model import EventKind
from bee_gcs.mqtt.bridge import MqttBridge, MqttParams, MqttStats
from bee_gcs.mqtt.connection import MqttUrl, parse_url
from bee_gcs.mqtt.payloads import CoverageSnapshot, SwarmSnapshot, VehicleSnapshot

__all__ = [
    "CoverageSnapshot",
    "EventKind",
    "MqttBridge",
    "MqttParams",
    "MqttStats",
    "MqttUrl",
    "SwarmSnapshot",
    "VehicleSnapshot",
    "parse_url",
]
