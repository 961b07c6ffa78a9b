"""The mosquitto fixtures of tests/mqtt, for the flight with MQTT on."""

from tests.mqtt.conftest import broker, make_broker

__all__ = ["broker", "make_broker"]
