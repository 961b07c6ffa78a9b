"""Command validation: a JSON object (or the cmd topic's bytes) -> a Command or the reason. Pure."""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Any, get_args

import pytest
from hypothesis import given
from hypothesis import strategies as st

from bee_gcs.commands import (
    AddHotspotCommand,
    Command,
    CommandId,
    DetectionCommand,
    LandCommand,
    PauseCommand,
    RejoinCommand,
    RemoveHotspotCommand,
    ResumeCommand,
    RtlCommand,
    parse_command,
)
from bee_gcs.errors import CommandRejected, InputError
from bee_gcs.geo import Origin, cells_to_wgs84
from bee_gcs.mission import Grid
from bee_gcs.mqtt.payloads import read_command

GRID = Grid(100, 50, 10.0)  # x 0..99, y 0..49
VEHICLE_ID = "a vehicle id: a sysid 1..254, plus 1000 per other network with that sysid"
ORIGIN = Origin()


@dataclass(frozen=True)
class Rejection:
    """What a CommandRejected says: the id and command it names, and FIELD: MESSAGE."""

    id: CommandId | None
    command: str | None
    reason: str


def outcome(call: Any, doc: Any, **kwargs: Any) -> Command | Rejection:
    try:
        return call(doc, grid=GRID, origin=ORIGIN, **kwargs)  # type: ignore[no-any-return]
    except CommandRejected as exc:
        assert isinstance(exc, InputError)
        assert str(exc) == f"{exc.field}: {exc.message}"
        return Rejection(exc.id, exc.command, str(exc))


def parse(doc: Any) -> Command | Rejection:
    """Through the one validated path, as the web map will call it: a decoded object."""
    return outcome(parse_command, doc)


def read(payload: bytes, **kwargs: Any) -> Command | Rejection:
    """As the MQTT bridge calls it: the cmd topic's bytes."""
    return outcome(read_command, payload, **kwargs)


@pytest.mark.parametrize(
    ("doc", "expected"),
    [
        ({"id": "a", "command": "pause"}, PauseCommand("a")),
        ({"id": 1, "command": "resume"}, ResumeCommand(1)),
        ({"id": "a", "command": "rtl"}, RtlCommand("a")),
        ({"id": "a", "command": "rtl", "sysid": None}, RtlCommand("a")),
        ({"id": "a", "command": "rtl", "sysid": 3}, RtlCommand("a", 3)),
        ({"id": "a", "command": "rejoin", "sysid": 2}, RejoinCommand("a", 2)),
        ({"id": 7, "command": "rejoin", "sysid": 254}, RejoinCommand(7, 254)),
        # Vehicle 3 on the second connection (link.identity's vehicle ids).
        ({"id": 8, "command": "rejoin", "sysid": 1003}, RejoinCommand(8, 1003)),
        ({"id": 9, "command": "land", "sysid": 2001}, LandCommand(9, 2001)),
        ({"id": "a", "command": "land"}, LandCommand("a")),
        ({"id": "a", "command": "land", "sysid": 254}, LandCommand("a", 254)),
        ({"id": "a", "command": "add_hotspot", "x": 12, "y": 40}, AddHotspotCommand("a", 12, 40)),
        (
            {"id": "a", "command": "add_hotspot", "x": 0, "y": 49.0, "weight": 2.5},
            AddHotspotCommand("a", 0.0, 49.0, 2.5),
        ),
        (
            {"id": "a", "command": "add_hotspot", "x": 99, "y": 0, "weight": 1},
            AddHotspotCommand("a", 99.0, 0.0, 1.0),
        ),
        ({"id": "a", "command": "remove_hotspot", "index": 0}, RemoveHotspotCommand("a", index=0)),
        (
            {"id": "a", "command": "remove_hotspot", "x": 5, "y": 6},
            RemoveHotspotCommand("a", x=5.0, y=6.0),
        ),
    ],
)
def test_valid_commands(doc: dict[str, Any], expected: Command) -> None:
    assert parse(doc) == expected
    assert read(json.dumps(doc).encode()) == expected


def test_a_detection_on_the_detections_topic_needs_no_command_key() -> None:
    lat, lon = cells_to_wgs84([30.0, 20.0], origin=ORIGIN, cell_m=GRID.cell_m)
    doc = {"id": "d1", "lat": float(lat), "lon": float(lon), "confidence": 0.8, "source": " cam "}
    got = read(json.dumps(doc).encode(), implied="detection")
    assert isinstance(got, DetectionCommand)
    assert (got.id, got.source, got.confidence) == ("d1", "cam", 0.8)
    assert got.x == pytest.approx(30.0, abs=1e-6) and got.y == pytest.approx(20.0, abs=1e-6)
    # The same object with its command named goes through the one path from anywhere.
    assert parse({**doc, "command": "detection"}) == got
    # Only detections on that topic.
    assert read(b'{"id": "d2", "command": "rtl"}', implied="detection") == Rejection(
        "d2", "rtl", 'command: only detection here (got "rtl")'
    )


@pytest.mark.parametrize(
    ("args", "reason"),
    [
        ({"x": 1, "y": 2}, "detection.source: required field is missing (who detected it)"),
        (
            {"x": 1, "y": 2, "source": ""},
            'detection.source: a non-empty string of at most 64 characters (got "")',
        ),
        (
            {"x": 1, "y": 2, "source": 3},
            "detection.source: a non-empty string of at most 64 characters (got 3)",
        ),
        (
            {"x": 1, "y": 2, "source": "c", "confidence": 0},
            "detection.confidence: a probability in (0, 1] (got 0)",
        ),
        (
            {"x": 1, "y": 2, "source": "c", "confidence": 1.5},
            "detection.confidence: a probability in (0, 1] (got 1.5)",
        ),
        (
            {"x": 1, "y": 2, "source": "c", "confidence": "high"},
            'detection.confidence: must be a number (got "high")',
        ),
        ({"x": 100, "y": 2, "source": "c"}, "detection.x: 100 is outside the grid (0..99)"),
        ({"source": "c"}, "detection: give x and y, or lat and lon (got source)"),
        ({"x": 1, "y": 2, "source": "c", "weight": 2}, "detection: unknown key 'weight'"),
    ],
)
def test_bad_detections_are_rejected_naming_the_field(args: dict[str, Any], reason: str) -> None:
    assert read(json.dumps({"id": "d", **args}).encode(), implied="detection") == Rejection(
        "d", "detection", reason
    )


def test_add_hotspot_in_wgs84_is_converted_to_cells() -> None:
    lat, lon = cells_to_wgs84([30.0, 20.0], origin=ORIGIN, cell_m=GRID.cell_m)
    got = parse({"id": "h", "command": "add_hotspot", "lat": float(lat), "lon": float(lon)})
    assert isinstance(got, AddHotspotCommand)
    assert got.x == pytest.approx(30.0, abs=1e-6) and got.y == pytest.approx(20.0, abs=1e-6)
    assert got.weight == 1.0


@pytest.mark.parametrize(
    ("payload", "reason"),
    [
        (
            b"{not json",
            "payload: not JSON (Expecting property name enclosed in double quotes: "
            "line 1 column 2 (char 1))",
        ),
        (b"", "payload: not JSON (Expecting value: line 1 column 1 (char 0))"),
        (b"\xff\xfe", "payload: not UTF-8 text"),
        (
            b'{"id": "a", "command": "add_hotspot", "x": NaN, "y": 1}',
            "payload: not JSON (NaN is not a JSON number)",
        ),
        (
            b'{"id": "a", "command": "add_hotspot", "x": Infinity, "y": 1}',
            "payload: not JSON (Infinity is not a JSON number)",
        ),
        (b"[1, 2]", "payload: a command is a JSON object (got an array)"),
        (b'"rtl"', "payload: a command is a JSON object (got a string)"),
        (b"42", "payload: a command is a JSON object (got a number)"),
        (b"null", "payload: a command is a JSON object (got null)"),
        (b"true", "payload: a command is a JSON object (got a boolean)"),
        (b" " * 4097, "payload: larger than 4096 bytes (4097)"),
    ],
)
def test_unreadable_payloads_are_rejected_without_an_id(payload: bytes, reason: str) -> None:
    assert read(payload) == Rejection(None, None, reason)


@pytest.mark.parametrize(
    ("doc", "expected"),
    [
        ({"command": "rtl"}, Rejection(None, "rtl", "id: required field is missing")),
        (
            {"id": "", "command": "rtl"},
            Rejection(
                None, "rtl", 'id: a non-empty string (at most 64 characters) or an integer (got "")'
            ),
        ),
        (
            {"id": True, "command": "rtl"},
            Rejection(
                None,
                "rtl",
                "id: a non-empty string (at most 64 characters) or an integer (got true)",
            ),
        ),
        (
            {"id": 1.5, "command": "rtl"},
            Rejection(
                None,
                "rtl",
                "id: a non-empty string (at most 64 characters) or an integer (got 1.5)",
            ),
        ),
        (
            {"id": "x" * 65, "command": "rtl"},
            Rejection(
                None,
                "rtl",
                "id: a non-empty string (at most 64 characters) or an "
                f'integer (got "{"x" * 36}...)',
            ),
        ),
        ({"id": "a"}, Rejection("a", None, "command: required field is missing")),
        (
            {"id": "a", "command": "fly_away"},
            Rejection(
                "a",
                None,
                'command: unknown command "fly_away" (known: add_hotspot, detection, '
                "land, pause, rejoin, reloaded, remove_hotspot, resume, rtl)",
            ),
        ),
        (
            {"id": "a", "command": 3},
            Rejection(
                "a",
                None,
                "command: unknown command 3 (known: add_hotspot, detection, land, "
                "pause, rejoin, reloaded, remove_hotspot, resume, rtl)",
            ),
        ),
        (
            {"id": "a", "command": "RTL"},
            Rejection(
                "a",
                None,
                'command: unknown command "RTL" (known: add_hotspot, detection, land, '
                "pause, rejoin, reloaded, remove_hotspot, resume, rtl)",
            ),
        ),
        (
            {"id": "a", "command": "pause", "sysid": 1},
            Rejection("a", "pause", "pause: unknown key 'sysid'"),
        ),
        (
            {"id": "a", "command": "rejoin"},
            Rejection(
                "a",
                "rejoin",
                "rejoin.sysid: required field is missing (the vehicle to hand back)",
            ),
        ),
        (
            {"id": "a", "command": "rejoin", "sysid": None},
            Rejection(
                "a",
                "rejoin",
                "rejoin.sysid: required field is missing (the vehicle to hand back)",
            ),
        ),
        (
            {"id": "a", "command": "rejoin", "sysid": 0},
            Rejection("a", "rejoin", f"rejoin.sysid: {VEHICLE_ID} (got 0)"),
        ),
        (
            {"id": "a", "command": "rejoin", "sysid": "2"},
            Rejection("a", "rejoin", f'rejoin.sysid: {VEHICLE_ID} (got "2")'),
        ),
        (
            {"id": "a", "command": "rejoin", "sysid": 1, "x": 3},
            Rejection("a", "rejoin", "rejoin: unknown key 'x'"),
        ),
        (
            {"id": "a", "command": "rtl", "sysid": 1, "speed": 3, "alt": 2},
            Rejection("a", "rtl", "rtl: unknown key 'alt', 'speed'"),
        ),
        (
            {"id": "a", "command": "rtl", "sysid": 0},
            Rejection("a", "rtl", f"rtl.sysid: {VEHICLE_ID}, or null for all (got 0)"),
        ),
        (
            {"id": "a", "command": "land", "sysid": 1000},
            Rejection("a", "land", f"land.sysid: {VEHICLE_ID}, or null for all (got 1000)"),
        ),
        (
            {"id": "a", "command": "land", "sysid": 1255},
            Rejection("a", "land", f"land.sysid: {VEHICLE_ID}, or null for all (got 1255)"),
        ),
        (
            {"id": "a", "command": "land", "sysid": 255},
            Rejection("a", "land", f"land.sysid: {VEHICLE_ID}, or null for all (got 255)"),
        ),
        (
            {"id": "a", "command": "land", "sysid": "3"},
            Rejection("a", "land", f'land.sysid: {VEHICLE_ID}, or null for all (got "3")'),
        ),
        (
            {"id": "a", "command": "rtl", "sysid": 2.0},
            Rejection("a", "rtl", f"rtl.sysid: {VEHICLE_ID}, or null for all (got 2.0)"),
        ),
        (
            {"id": "a", "command": "add_hotspot", "x": 140, "y": 3},
            Rejection("a", "add_hotspot", "add_hotspot.x: 140 is outside the grid (0..99)"),
        ),
        (
            {"id": "a", "command": "add_hotspot", "x": 3, "y": 50},
            Rejection("a", "add_hotspot", "add_hotspot.y: 50 is outside the grid (0..49)"),
        ),
        (
            {"id": "a", "command": "add_hotspot", "x": -0.5, "y": 3},
            Rejection("a", "add_hotspot", "add_hotspot.x: -0.5 is outside the grid (0..99)"),
        ),
        (
            {"id": "a", "command": "add_hotspot", "x": 3},
            Rejection("a", "add_hotspot", "add_hotspot.y: required field is missing"),
        ),
        (
            {"id": "a", "command": "add_hotspot"},
            Rejection(
                "a", "add_hotspot", "add_hotspot: give x and y, or lat and lon (got no arguments)"
            ),
        ),
        (
            {"id": "a", "command": "add_hotspot", "weight": 2},
            Rejection("a", "add_hotspot", "add_hotspot: give x and y, or lat and lon (got weight)"),
        ),
        (
            {"id": "a", "command": "add_hotspot", "x": 1, "y": 2, "lat": 0, "lon": 0},
            Rejection(
                "a",
                "add_hotspot",
                "add_hotspot: give x and y, or lat and lon, not both (got lat, lon, x, y)",
            ),
        ),
        (
            {"id": "a", "command": "add_hotspot", "x": "1", "y": 2},
            Rejection("a", "add_hotspot", 'add_hotspot.x: must be a number (got "1")'),
        ),
        (
            {"id": "a", "command": "add_hotspot", "x": True, "y": 2},
            Rejection("a", "add_hotspot", "add_hotspot.x: must be a number (got true)"),
        ),
        (
            {"id": "a", "command": "add_hotspot", "x": 1, "y": 2, "weight": 0},
            Rejection("a", "add_hotspot", "add_hotspot.weight: must be greater than 0 (got 0)"),
        ),
        (
            {"id": "a", "command": "add_hotspot", "x": 1, "y": 2, "weight": -1},
            Rejection("a", "add_hotspot", "add_hotspot.weight: must be greater than 0 (got -1)"),
        ),
        (
            {"id": "a", "command": "add_hotspot", "x": 1, "y": 2, "weight": None},
            Rejection("a", "add_hotspot", "add_hotspot.weight: required field is missing"),
        ),
        (
            {"id": "a", "command": "add_hotspot", "lat": 91, "lon": 0},
            Rejection("a", "add_hotspot", "add_hotspot.lat: a latitude is -90..90 (got 91)"),
        ),
        (
            {"id": "a", "command": "add_hotspot", "lat": 0, "lon": -181},
            Rejection("a", "add_hotspot", "add_hotspot.lon: a longitude is -180..180 (got -181)"),
        ),
        (
            {
                "id": "a",
                "command": "add_hotspot",
                "lat": ORIGIN.lat_deg - 0.001,
                "lon": ORIGIN.lon_deg,
            },
            Rejection(
                "a",
                "add_hotspot",
                "add_hotspot: its lat/lon lies at y = -11.1, outside the grid (0..49)",
            ),
        ),
        (
            {"id": "a", "command": "remove_hotspot"},
            Rejection(
                "a", "remove_hotspot", "remove_hotspot: give index, or x and y (got no arguments)"
            ),
        ),
        (
            {"id": "a", "command": "remove_hotspot", "index": 1, "x": 2},
            Rejection(
                "a", "remove_hotspot", "remove_hotspot: give index, or x and y (got index, x)"
            ),
        ),
        (
            {"id": "a", "command": "remove_hotspot", "index": -1},
            Rejection("a", "remove_hotspot", "remove_hotspot.index: an integer >= 0 (got -1)"),
        ),
        (
            {"id": "a", "command": "remove_hotspot", "index": 1.0},
            Rejection("a", "remove_hotspot", "remove_hotspot.index: an integer >= 0 (got 1.0)"),
        ),
        (
            {"id": "a", "command": "remove_hotspot", "x": 100, "y": 1},
            Rejection("a", "remove_hotspot", "remove_hotspot.x: 100 is outside the grid (0..99)"),
        ),
        (
            {"id": "a", "command": "remove_hotspot", "lat": 0, "lon": 0},
            Rejection("a", "remove_hotspot", "remove_hotspot: unknown key 'lat', 'lon'"),
        ),
    ],
)
def test_invalid_commands_are_rejected_with_their_id_and_a_reason(
    doc: dict[str, Any], expected: Rejection
) -> None:
    assert parse(doc) == expected
    assert read(json.dumps(doc).encode()) == expected


def test_a_smaller_size_limit_applies() -> None:
    payload = json.dumps({"id": "a", "command": "pause"}).encode()
    got = read(payload, max_bytes=10)
    assert got == Rejection(None, None, f"payload: larger than 10 bytes ({len(payload)})")


_json = (
    st.none()
    | st.booleans()
    | st.integers(-300, 300)
    | st.floats(allow_nan=False, allow_infinity=False)
    | st.text(max_size=4)
    | st.lists(st.integers(), max_size=2)
)


@given(st.binary(max_size=200), st.sampled_from([None, "detection"]))
def test_any_bytes_give_a_command_or_a_rejection(payload: bytes, implied: str | None) -> None:
    assert isinstance(read(payload, implied=implied), (Rejection, *get_args(Command)))


@given(
    st.sampled_from(
        [
            "pause",
            "resume",
            "rtl",
            "land",
            "rejoin",
            "add_hotspot",
            "remove_hotspot",
            "detection",
            "x",
        ]
    ),
    st.dictionaries(
        st.sampled_from(
            ["sysid", "x", "y", "lat", "lon", "weight", "index", "confidence", "source", "other"]
        ),
        _json,
    ),
)
def test_any_object_gives_a_command_or_a_rejection_naming_the_field(
    name: str, args: dict[str, Any]
) -> None:
    got = parse({"id": "q", "command": name, **args})
    if isinstance(got, Rejection):
        assert got.id == "q" and got.reason
        assert got.reason.split(":")[0].split(".")[0] in (name, "command")
    else:
        assert got.name == name and got.id == "q"
