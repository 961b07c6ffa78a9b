"""Operator commands: the value types and their one validated path. Pure.

`parse_command` turns a decoded JSON object (from MQTT today, the web map
later) into a frozen Command, or raises CommandRejected naming the field and
the reason. Applying a command to a running flight is `flight`'s business.
Payload forms: docs/MQTT.md.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

from bee_gcs.errors import CommandRejected
from bee_gcs.geo import Origin, wgs84_to_cells
from bee_gcs.mission import Grid
from bee_gcs.model import CONNECTION_ID_STRIDE

CommandId = str | int
MAX_ID_CHARS = 64
MAX_SOURCE_CHARS = 64


@dataclass(frozen=True)
class PauseCommand:
    """Hold every vehicle where it is; the planner stops until resume."""

    name: ClassVar[str] = "pause"
    id: CommandId


@dataclass(frozen=True)
class ResumeCommand:
    name: ClassVar[str] = "resume"
    id: CommandId


@dataclass(frozen=True)
class RtlCommand:
    """Return to launch: every vehicle (sysid None) or one (its vehicle id, see model)."""

    name: ClassVar[str] = "rtl"
    id: CommandId
    sysid: int | None = None


@dataclass(frozen=True)
class LandCommand:
    """Land where it is: every vehicle (sysid None) or one."""

    name: ClassVar[str] = "land"
    id: CommandId
    sysid: int | None = None


@dataclass(frozen=True)
class RejoinCommand:
    """Hand one vehicle back to the plan after a pilot, failsafe or quarantine took it out."""

    name: ClassVar[str] = "rejoin"
    id: CommandId
    sysid: int


@dataclass(frozen=True)
class ReloadedCommand:
    """The crew has swapped one vehicle's battery and reloaded its sensors (confirm_swap)."""

    name: ClassVar[str] = "reloaded"
    id: CommandId
    sysid: int


@dataclass(frozen=True)
class AddHotspotCommand:
    """A new hotspot, in grid cells (a lat/lon one is converted through the origin)."""

    name: ClassVar[str] = "add_hotspot"
    id: CommandId
    x: float
    y: float
    weight: float = 1.0


@dataclass(frozen=True)
class DetectionCommand:
    """A hotspot someone or something detected (a person, a camera pipeline), in grid cells.

    `confidence` in (0, 1] is the detector's own; `source` names who saw it.
    """

    name: ClassVar[str] = "detection"
    id: CommandId
    x: float
    y: float
    source: str
    confidence: float = 1.0


@dataclass(frozen=True)
class RemoveHotspotCommand:
    """Remove hotspot `index` (the mission's order, additions appended), or the one at x, y."""

    name: ClassVar[str] = "remove_hotspot"
    id: CommandId
    index: int | None = None
    x: float | None = None
    y: float | None = None


Command = (
    PauseCommand
    | ResumeCommand
    | RtlCommand
    | LandCommand
    | RejoinCommand
    | ReloadedCommand
    | AddHotspotCommand
    | RemoveHotspotCommand
    | DetectionCommand
)

_ARGUMENTS: dict[str, frozenset[str]] = {
    "pause": frozenset(),
    "resume": frozenset(),
    "rtl": frozenset({"sysid"}),
    "land": frozenset({"sysid"}),
    "rejoin": frozenset({"sysid"}),
    "reloaded": frozenset({"sysid"}),
    "add_hotspot": frozenset({"x", "y", "lat", "lon", "weight"}),
    "remove_hotspot": frozenset({"index", "x", "y"}),
    "detection": frozenset({"x", "y", "lat", "lon", "confidence", "source"}),
}
COMMAND_NAMES = tuple(sorted(_ARGUMENTS))


class _Invalid(Exception):
    """Why a command is rejected, before its id and name are attached (internal)."""

    def __init__(self, field: str, message: str) -> None:
        self.field = field
        self.message = message
        super().__init__(field, message)


def parse_command(
    doc: object, *, grid: Grid, origin: Origin, implied: str | None = None
) -> Command:
    """Validate one decoded JSON command; CommandRejected names the field and the reason.

    `implied`: the command a channel carries (the MQTT detections topic: "detection"),
    for objects without a `command` key; any other command there is refused.
    """
    if not isinstance(doc, dict):
        raise CommandRejected(
            None, None, "payload", f"a command is a JSON object (got {_kind(doc)})"
        )
    if implied is not None:
        doc = {"command": implied, **doc}
    raw_id, name = doc.get("id"), doc.get("command")
    command_id = raw_id if _valid_id(raw_id) else None
    known_name = name if isinstance(name, str) and name in _ARGUMENTS else None
    try:
        if "id" not in doc:
            raise _Invalid("id", "required field is missing")
        if command_id is None:
            raise _Invalid(
                "id",
                f"a non-empty string (at most {MAX_ID_CHARS} characters) or an integer "
                f"(got {_show(raw_id)})",
            )
        if "command" not in doc:
            raise _Invalid("command", "required field is missing")
        if implied is not None and name != implied:
            raise _Invalid("command", f"only {implied} here (got {_show(name)})")
        if known_name is None:
            raise _Invalid(
                "command", f"unknown command {_show(name)} (known: {', '.join(COMMAND_NAMES)})"
            )
        args = {k: v for k, v in doc.items() if k not in ("id", "command")}
        extra = sorted(set(args) - _ARGUMENTS[known_name])
        if extra:
            raise _Invalid(known_name, f"unknown key {', '.join(map(repr, extra))}")
        return _build(known_name, command_id, args, grid, origin)
    except _Invalid as exc:
        raise CommandRejected(command_id, known_name, exc.field, exc.message) from None


def _build(
    name: str, command_id: CommandId, args: dict[str, Any], grid: Grid, origin: Origin
) -> Command:
    if name == "pause":
        return PauseCommand(command_id)
    if name == "resume":
        return ResumeCommand(command_id)
    if name in ("rtl", "land"):
        sysid = args.get("sysid")
        if sysid is not None and not _is_vehicle_id(sysid):
            raise _Invalid(f"{name}.sysid", f"{_VEHICLE_ID}, or null for all (got {_show(sysid)})")
        return RtlCommand(command_id, sysid) if name == "rtl" else LandCommand(command_id, sysid)
    if name in ("rejoin", "reloaded"):
        sysid = args.get("sysid")
        if sysid is None:
            which = "the vehicle to hand back" if name == "rejoin" else "the vehicle reloaded"
            raise _Invalid(f"{name}.sysid", f"required field is missing ({which})")
        if not _is_vehicle_id(sysid):
            raise _Invalid(f"{name}.sysid", f"{_VEHICLE_ID} (got {_show(sysid)})")
        return (
            RejoinCommand(command_id, sysid)
            if name == "rejoin"
            else ReloadedCommand(command_id, sysid)
        )
    if name == "add_hotspot":
        x, y = _where(name, args, grid, origin)
        weight = _number(name, "weight", args.get("weight", 1.0))
        if not weight > 0:
            raise _Invalid(f"{name}.weight", f"must be greater than 0 (got {weight:g})")
        return AddHotspotCommand(command_id, x, y, weight)
    if name == "detection":
        x, y = _where(name, args, grid, origin)
        confidence = _number(name, "confidence", args.get("confidence", 1.0))
        if not 0 < confidence <= 1:
            raise _Invalid(f"{name}.confidence", f"a probability in (0, 1] (got {confidence:g})")
        source = args.get("source")
        if source is None:
            raise _Invalid(f"{name}.source", "required field is missing (who detected it)")
        if not (isinstance(source, str) and 0 < len(source.strip()) <= MAX_SOURCE_CHARS):
            raise _Invalid(
                f"{name}.source",
                f"a non-empty string of at most {MAX_SOURCE_CHARS} characters "
                f"(got {_show(source)})",
            )
        return DetectionCommand(command_id, x, y, source.strip(), confidence)
    # remove_hotspot
    has_index = "index" in args
    if has_index == ("x" in args or "y" in args):
        raise _Invalid(name, f"give index, or x and y (got {_keys(args)})")
    if has_index:
        index = args["index"]
        if not (_is_int(index) and index >= 0):
            raise _Invalid(f"{name}.index", f"an integer >= 0 (got {_show(index)})")
        return RemoveHotspotCommand(command_id, index=index)
    x, y = _where(name, args, grid, origin)
    return RemoveHotspotCommand(command_id, x=x, y=y)


def _where(name: str, args: dict[str, Any], grid: Grid, origin: Origin) -> tuple[float, float]:
    """x, y in cells from {x, y} or {lat, lon}, inside the grid."""
    cells = "x" in args or "y" in args
    wgs84 = "lat" in args or "lon" in args
    if cells and wgs84:
        raise _Invalid(name, f"give x and y, or lat and lon, not both (got {_keys(args)})")
    if not (cells or wgs84):
        raise _Invalid(name, f"give x and y, or lat and lon (got {_keys(args)})")
    top = {"x": grid.size_x - 1, "y": grid.size_y - 1}
    if cells:
        x, y = _number(name, "x", args.get("x")), _number(name, "y", args.get("y"))
        for axis, value in (("x", x), ("y", y)):
            if not 0 <= value <= top[axis]:
                raise _Invalid(f"{name}.{axis}", f"{value:g} is outside the grid (0..{top[axis]})")
        return x, y
    lat, lon = _number(name, "lat", args.get("lat")), _number(name, "lon", args.get("lon"))
    if not -90 <= lat <= 90:
        raise _Invalid(f"{name}.lat", f"a latitude is -90..90 (got {lat:g})")
    if not -180 <= lon <= 180:
        raise _Invalid(f"{name}.lon", f"a longitude is -180..180 (got {lon:g})")
    xy = wgs84_to_cells(lat, lon, origin=origin, cell_m=grid.cell_m)
    x, y = round(float(xy[0]), 9), round(float(xy[1]), 9)
    for axis, value in (("x", x), ("y", y)):
        if not 0 <= value <= top[axis]:
            raise _Invalid(
                name,
                f"its lat/lon lies at {axis} = {value:.1f}, outside the grid (0..{top[axis]})",
            )
    return x, y


def _number(name: str, key: str, value: Any) -> float:
    if value is None:
        raise _Invalid(f"{name}.{key}", "required field is missing")
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise _Invalid(f"{name}.{key}", f"must be a number (got {_show(value)})")
    return float(value)


_VEHICLE_ID = (
    f"a vehicle id: a sysid 1..254, plus {CONNECTION_ID_STRIDE} per other network with that sysid"
)
_MAX_CONNECTIONS = 1000


def _is_vehicle_id(value: Any) -> bool:
    """A sysid 1..254 on connection 0, 1, ...: as the flight shows and publishes vehicles."""
    if not (_is_int(value) and 0 < value < _MAX_CONNECTIONS * CONNECTION_ID_STRIDE):
        return False
    return bool(1 <= value % CONNECTION_ID_STRIDE <= 254)


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _valid_id(value: Any) -> bool:
    if isinstance(value, str):
        return 0 < len(value) <= MAX_ID_CHARS
    return _is_int(value)


def _kind(value: object) -> str:
    """What a JSON value is, in words, for rejections: 'an array', 'null', ..."""
    return {list: "an array", str: "a string", bool: "a boolean"}.get(
        type(value), "null" if value is None else "a number"
    )


def _show(value: Any) -> str:
    text = json.dumps(value)
    return text if len(text) <= 40 else text[:37] + "..."


def _keys(args: Mapping[str, Any]) -> str:
    return ", ".join(sorted(args)) or "no arguments"
