"""MQTT URLs, settings and payloads: validated before take-off, JSON that dashboards can read."""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from bee_gcs import coverage as cov
from bee_gcs.errors import InputError, MqttConfigError
from bee_gcs.geo import Origin
from bee_gcs.mission import Grid, Hotspot, Mission, Mqtt, Vehicles
from bee_gcs.model import LinkQuality, VehicleState
from bee_gcs.mqtt import MqttBridge, MqttUrl, parse_url
from bee_gcs.mqtt.payloads import (
    CoverageSnapshot,
    Topics,
    VehicleSnapshot,
    event_payload,
    state_payload,
    status_payload,
    topic_level,
)


@pytest.mark.parametrize(
    ("url", "expected"),
    [
        ("mqtt://localhost", MqttUrl(False, "localhost", 1883, "bee-gcs")),
        ("mqtt://broker:1884/field/team1", MqttUrl(False, "broker", 1884, "field/team1")),
        ("mqtt://broker/bee/", MqttUrl(False, "broker", 1883, "bee")),
        ("mqtts://broker.example.org/x", MqttUrl(True, "broker.example.org", 8883, "x")),
        ("mqtt://u:p%40ss@h:1/p", MqttUrl(False, "h", 1, "p", "u", "p@ss")),
        ("mqtt://user@h/p", MqttUrl(False, "h", 1883, "p", "user", None)),
        ("mqtt://[::1]:1883/p", MqttUrl(False, "::1", 1883, "p")),
    ],
)
def test_good_urls(url: str, expected: MqttUrl) -> None:
    assert parse_url(url) == expected


@pytest.mark.parametrize(
    ("url", "message"),
    [
        ("http://h/p", "the scheme must be mqtt:// or mqtts://"),
        ("h:1883", "the scheme must be mqtt:// or mqtts://"),
        ("mqtt://", "no host: write mqtt://host:port/prefix"),
        ("mqtt://:1883/p", "no host: write mqtt://host:port/prefix"),
        (
            "mqtt://h:99999/p",
            "not an MQTT URL like mqtt://[user:pass@]host:port/prefix: Port out of range 0-65535",
        ),
        (
            "mqtt://h:abc/p",
            "not an MQTT URL like mqtt://[user:pass@]host:port/prefix: "
            "Port could not be cast to integer value as 'abc'",
        ),
        ("mqtt://h:0/p", "the port must be 1..65535"),
        ("mqtt://h/p?x=1", "no ?query allowed"),
        ("mqtt://h/a/+/b", "the topic prefix may not contain + or NUL"),
        (
            "mqtt://h/a/#",
            "no # allowed: a topic prefix has no wildcards; write a # in a password as %23",
        ),
        ("mqtt://h/a//b", "the topic prefix has an empty level (//)"),
        ("mqtt://:pw@h/p", "a password needs a user name (user:pass@host)"),
    ],
)
def test_bad_urls_name_the_field(url: str, message: str) -> None:
    with pytest.raises(MqttConfigError) as caught:
        parse_url(url)
    assert isinstance(caught.value, InputError)
    shown = url.replace(":pw@", ":***@")
    assert str(caught.value) == f"mqtt.url: {message} (got {shown!r})"


def test_a_bad_url_never_shows_the_password() -> None:
    with pytest.raises(MqttConfigError) as caught:
        parse_url("mqtt://user:hunter2@h/a/#")
    assert "hunter2" not in str(caught.value)
    assert "user:***@h/a/#" in str(caught.value)
    url = parse_url("mqtt://user:hunter2@h:1/p")
    assert "hunter2" not in repr(url) and url.redacted == "mqtt://user@h:1/p"


def _mission(**mqtt: object) -> Mission:
    return Mission(
        name="paper 20/hotspots",
        path="m.yaml",
        grid=Grid(100, 100),
        start=(50.0, 0.0),
        hotspots=(Hotspot(1, 2),),
        vehicles=Vehicles(2),
        mqtt=Mqtt(**mqtt),  # type: ignore[arg-type]
    )


def test_from_mission_off_by_default_and_topics_from_the_name() -> None:
    assert MqttBridge.from_mission(_mission()) is None
    bridge = MqttBridge.from_mission(_mission(url="mqtt://h/bee", state_rate_hz=5.0))
    assert bridge is not None
    assert bridge.topics == Topics("bee/paper_20_hotspots")
    assert bridge.topics.vehicle_state(3) == "bee/paper_20_hotspots/vehicles/3/state"
    assert bridge.topics.ack == "bee/paper_20_hotspots/cmd/ack"


def test_bad_settings_fail_before_take_off(tmp_path: Path) -> None:
    with pytest.raises(MqttConfigError, match=r"^mqtt\.ca_file: only for mqtts:// URLs"):
        MqttBridge.from_mission(_mission(url="mqtt://h/p", ca_file="ca.pem"))
    with pytest.raises(MqttConfigError, match=r"^mqtt\.ca_file: no such file"):
        MqttBridge.from_mission(_mission(url="mqtts://h/p", ca_file=str(tmp_path / "no.pem")))
    junk = tmp_path / "junk.pem"
    junk.write_text("not a certificate")
    with pytest.raises(MqttConfigError, match=r"^mqtt\.ca_file: not a PEM CA bundle"):
        MqttBridge.from_mission(_mission(url="mqtts://h/p", ca_file=str(junk)))
    with pytest.raises(MqttConfigError, match=r"^mqtt\.state_rate_hz: must be > 0"):
        MqttBridge.from_mission(_mission(url="mqtt://h/p", state_rate_hz=0.0))


def test_topic_level_keeps_one_level() -> None:
    assert topic_level("a/b+c#d e") == "a_b_c_d_e"
    assert topic_level("") == "_"


def test_vehicle_snapshot_from_telemetry_and_nan_positions() -> None:
    state = VehicleState(
        sysid=4,
        mode="GUIDED",
        armed=True,
        lat_deg=-3.4,
        lon_deg=-62.2,
        rel_alt_m=29.5,
        battery_pct=80.0,
        link=LinkQuality(received=9, sequence_gaps=1),
    )
    v = VehicleSnapshot.of(state, xy=np.array([np.nan, 3.0]), role="plan")
    assert v == VehicleSnapshot(
        4,
        x=None,
        y=3.0,
        lat_deg=-3.4,
        lon_deg=-62.2,
        rel_alt_m=29.5,
        battery_pct=80.0,
        mode="GUIDED",
        armed=True,
        link_pct=90.0,
        role="plan",
    )
    doc = json.loads(state_payload(v, t_s=1.23456, phase="survey", wall_s=0.0))
    assert doc == {
        "sysid": 4,
        "t_s": 1.235,
        "time": "1970-01-01T00:00:00.000Z",
        "phase": "survey",
        "role": "plan",
        "x": None,
        "y": 3.0,
        "lat_deg": -3.4,
        "lon_deg": -62.2,
        "rel_alt_m": 29.5,
        "alt_amsl_m": None,
        "battery_pct": 80.0,
        "mode": "GUIDED",
        "armed": True,
        "link_pct": 90.0,
    }
    assert VehicleSnapshot.of(state, xy=None, role="-").x is None


@pytest.mark.parametrize(
    "role",
    ["plan", "returning", "lost", "pilot", "autopilot failsafe: SMART_RTL", "quarantined", "down"],
)
def test_the_role_string_is_published_as_the_flight_gives_it(role: str) -> None:
    v = VehicleSnapshot(2, role=role)
    assert json.loads(state_payload(v, t_s=0.0, phase="survey", wall_s=0.0))["role"] == role


def test_coverage_snapshot_from_the_coverage_state() -> None:
    state = cov.initial(
        np.array([[1.0, 1.0], [5.0, 5.0]]),
        np.array([2.0, 3.0]),
        grid_size=(10, 10),
        cover_radius=1.0,
        n_vehicles=1,
    )
    state = replace(state, covered=np.array([True, False]))
    assert CoverageSnapshot.of(state, elapsed_s=7.0) == CoverageSnapshot(1, 2, 2.0, 5.0, 7.0)


def test_payloads_are_strict_json_even_with_numpy_and_nan() -> None:
    raw = event_payload(
        "hotspot_covered",
        t_s=math.nan,
        wall_s=1.5,
        sysid=2,
        message="m",
        data={"index": np.int64(3), "x": np.float64(np.inf), "y": 2.0},  # type: ignore[dict-item]
    )
    doc = json.loads(raw)
    assert doc == {
        "event": "hotspot_covered",
        "t_s": None,
        "time": "1970-01-01T00:00:01.500Z",
        "sysid": 2,
        "message": "m",
        "data": {"index": 3, "x": None, "y": 2.0},
    }
    status = json.loads(status_payload("m", online=False, phase=None, reason="r", wall_s=None))
    assert status == {
        "state": "offline",
        "mission": "m",
        "phase": None,
        "reason": "r",
        "time": None,
    }


def test_wrong_grid_origin_types_are_not_needed_for_url_checks() -> None:
    with pytest.raises(MqttConfigError):
        MqttBridge("ftp://x", mission_name="m", grid=Grid(2, 2), origin=Origin())
