"""Live swarm state out and operator commands in over MQTT; the only aiomqtt importer.

`MqttBridge` is an observability component: the flight starts `run()` as a
named task and feeds it through non-blocking calls (`update`, `event`, `ack`);
it reads commands from `commands()` or `command_nowait()`. Nothing here ever
blocks the flight or raises into it: the bridge connects in the background,
reconnects with backoff, samples the latest snapshot at `state_rate_hz`
instead of queueing states, and keeps events and acks in a bounded outbox that
drops the oldest (and counts the drops). Topics and payloads: docs/MQTT.md.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import math
import ssl
import time
from collections import deque
from collections.abc import AsyncIterator, Callable, Iterable, Mapping
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, ClassVar, Literal
from urllib.parse import unquote, urlsplit

import aiomqtt
from aiomqtt.exceptions import MqttConnectError

from bee_gcs.coverage import CoverageState
from bee_gcs.errors import MqttConfigError
from bee_gcs.geo import Origin, wgs84_to_cells
from bee_gcs.mission import Grid, Mission
from bee_gcs.model import VehicleState

log = logging.getLogger(__name__)

DEFAULT_PREFIX = "bee-gcs"
_DEFAULT_PORTS = {"mqtt": 1883, "mqtts": 8883}
# CONNACK codes that mean "your credentials": MQTT 3.1.1 (4, 5) and MQTT 5 (134, 135).
_AUTH_CODES = frozenset({4, 5, 134, 135})

# -- configuration ---------------------------------------------------------------------------


@dataclass(frozen=True)
class MqttUrl:
    """A parsed `mqtt://[user:pass@]host:port/prefix` (or `mqtts://`)."""

    tls: bool
    host: str
    port: int
    prefix: str
    username: str | None = None
    password: str | None = None

    def __repr__(self) -> str:
        return f"MqttUrl({self.redacted!r})"

    @property
    def redacted(self) -> str:
        """The URL without the password, for logs."""
        user = f"{self.username}@" if self.username is not None else ""
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"{'mqtts' if self.tls else 'mqtt'}://{user}{host}:{self.port}/{self.prefix}"


def parse_url(url: str, *, field: str = "mqtt.url") -> MqttUrl:
    """Parse and validate an MQTT URL; MqttConfigError naming `field` if it is bad."""

    def bad(message: str) -> MqttConfigError:
        return MqttConfigError(field, f"{message} (got {_redact(url)!r})")

    try:
        parts = urlsplit(url.strip())
        port = parts.port
    except ValueError as exc:
        raise bad(f"not an MQTT URL like mqtt://[user:pass@]host:port/prefix: {exc}") from exc
    if parts.scheme not in _DEFAULT_PORTS:
        raise bad("the scheme must be mqtt:// or mqtts://")
    if not parts.hostname:
        raise bad("no host: write mqtt://host:port/prefix")
    if "#" in url:
        raise bad("no # allowed: a topic prefix has no wildcards; write a # in a password as %23")
    if parts.query:
        raise bad("no ?query allowed")
    if port == 0:
        raise bad("the port must be 1..65535")
    if parts.password is not None and not parts.username:
        raise bad("a password needs a user name (user:pass@host)")
    prefix = parts.path.strip("/") or DEFAULT_PREFIX
    if any(c in prefix for c in "+\0"):
        raise bad("the topic prefix may not contain + or NUL")
    if "" in prefix.split("/"):
        raise bad("the topic prefix has an empty level (//)")
    return MqttUrl(
        tls=parts.scheme == "mqtts",
        host=parts.hostname,
        port=port or _DEFAULT_PORTS[parts.scheme],
        prefix=prefix,
        username=unquote(parts.username) if parts.username else None,
        password=unquote(parts.password) if parts.password is not None else None,
    )


def _honour_cancellation() -> None:
    """Raise CancelledError if this task was asked to stop but did not hear it.

    Python 3.11's asyncio.wait_for (which aiomqtt awaits on) can swallow a
    cancellation that races with its result; the request stays pending.
    """
    task = asyncio.current_task()
    if task is not None and task.cancelling():
        raise asyncio.CancelledError


async def _first_to_fail(*tasks: asyncio.Task[None]) -> None:
    """Wait until one task ends, cancel and await the others, re-raise the first one's error.

    Not a TaskGroup: in Python 3.11 a child's failure while the group waits to exit
    leaves the parent task's cancellation count raised for good (fixed in 3.12), which
    would hide a real cancellation from `run`.
    """
    try:
        done, _ = await asyncio.wait(tasks, return_when=asyncio.FIRST_COMPLETED)
    finally:
        for task in tasks:
            task.cancel()
        await asyncio.wait(tasks)
    for task in done:
        task.result()


def _is_auth_failure(error: Exception | None) -> bool:
    rc = getattr(error, "rc", None)
    return isinstance(error, MqttConnectError) and getattr(rc, "value", rc) in _AUTH_CODES


def _redact(url: str) -> str:
    scheme, sep, rest = url.partition("://")
    auth, at, host = rest.rpartition("@")
    if not (sep and at):
        return url
    user = auth.partition(":")[0]
    return f"{scheme}://{user}:***@{host}"


def tls_context(url: MqttUrl, ca_file: str | None) -> ssl.SSLContext | None:
    """The TLS context for `mqtts://` (system CAs, or `ca_file`); None for plain `mqtt://`."""
    if not url.tls:
        if ca_file is not None:
            raise MqttConfigError("mqtt.ca_file", f"only for mqtts:// URLs (got {ca_file!r})")
        return None
    if ca_file is not None and not Path(ca_file).is_file():
        raise MqttConfigError("mqtt.ca_file", f"no such file (got {ca_file!r})")
    try:
        context = ssl.create_default_context(cafile=ca_file)
    except (ssl.SSLError, OSError) as exc:
        raise MqttConfigError(
            "mqtt.ca_file", f"not a PEM CA bundle: {exc} (got {ca_file!r})"
        ) from exc
    context.sslsocket_class = _ClosingSSLSocket
    return context


class _ClosingSSLSocket(ssl.SSLSocket):
    """paho-mqtt 2.2 leaves the socket of a failed TLS handshake open: close it here."""

    def do_handshake(self, block: bool = False) -> None:
        try:
            super().do_handshake(block)
        except (ssl.SSLWantReadError, ssl.SSLWantWriteError):
            raise
        except OSError:
            self.close()
            raise


@dataclass(frozen=True)
class MqttParams:
    """Tunables of the bridge. Seconds are wall seconds (a sped-up stub does not change them)."""

    outbox_size: int = 1000  # events, acks, status; full: the oldest is dropped and counted
    command_queue_size: int = 16  # valid commands not yet read by the flight; full: rejected
    incoming_queue_size: int = 64  # aiomqtt's max_queued_incoming_messages; full: discarded
    backoff_initial_s: float = 0.5
    backoff_max_s: float = 30.0
    keepalive_s: int = 15  # the broker publishes the last will after 1.5x this of silence
    connect_timeout_s: float = 10.0
    operation_timeout_s: float = 5.0  # publish, subscribe, CONNACK
    goodbye_timeout_s: float = 2.0  # on exit: flush the outbox, then the offline status
    max_payload_bytes: int = 4096  # larger commands are rejected unread
    recent_ids: int = 256  # command ids remembered to reject duplicates


@dataclass(frozen=True)
class Topics:
    """Every topic of one mission: `PREFIX/MISSION/...`."""

    base: str

    @classmethod
    def of(cls, prefix: str, mission_name: str) -> Topics:
        return cls(f"{prefix}/{topic_level(mission_name)}")

    def vehicle_state(self, sysid: int) -> str:
        return f"{self.base}/vehicles/{sysid}/state"

    @property
    def status(self) -> str:
        return f"{self.base}/status"

    @property
    def coverage(self) -> str:
        return f"{self.base}/coverage"

    @property
    def events(self) -> str:
        return f"{self.base}/events"

    @property
    def cmd(self) -> str:
        return f"{self.base}/cmd"

    @property
    def ack(self) -> str:
        return f"{self.base}/cmd/ack"


def topic_level(name: str) -> str:
    """`name` as one topic level: '/', '+', '#', NUL and whitespace become '_'."""
    return "".join("_" if c in "/+#\0" or c.isspace() else c for c in name) or "_"


# -- what the flight sends ---------------------------------------------------------------------


@dataclass(frozen=True)
class VehicleSnapshot:
    """One vehicle as the flight sees it at one instant (None: not known yet)."""

    sysid: int
    x: float | None = None  # mission grid cells
    y: float | None = None
    lat_deg: float | None = None
    lon_deg: float | None = None
    rel_alt_m: float | None = None  # above the vehicle's home
    alt_amsl_m: float | None = None
    battery_pct: float | None = None
    mode: str = "?"
    armed: bool = False
    link_pct: float = 100.0
    role: str = "-"  # the vehicle's part in the flight: ground, takeoff, plan, lost, home, down

    @classmethod
    def of(cls, state: VehicleState, *, xy: Iterable[float] | None, role: str) -> VehicleSnapshot:
        """From a link's telemetry and the vehicle's grid position (nan or None: unknown)."""
        x: float | None = None
        y: float | None = None
        if xy is not None:
            x, y = (float(v) for v in xy)
        return cls(
            sysid=state.sysid,
            x=_finite(x),
            y=_finite(y),
            lat_deg=state.lat_deg,
            lon_deg=state.lon_deg,
            rel_alt_m=state.rel_alt_m,
            alt_amsl_m=state.alt_amsl_m,
            battery_pct=state.battery_pct,
            mode=state.mode,
            armed=state.armed,
            link_pct=state.link.quality_pct,
            role=role,
        )


@dataclass(frozen=True)
class CoverageSnapshot:
    covered: int
    total: int
    weighted_covered: float
    weighted_total: float
    elapsed_s: float  # mission seconds since the survey (or the flight) started

    @classmethod
    def of(cls, state: CoverageState, *, elapsed_s: float) -> CoverageSnapshot:
        return cls(
            covered=state.n_covered,
            total=state.n_hotspots,
            weighted_covered=state.weighted_covered,
            weighted_total=float(state.weights.sum()),
            elapsed_s=elapsed_s,
        )


@dataclass(frozen=True)
class SwarmSnapshot:
    """What the flight hands to `MqttBridge.update`: the latest of it is published."""

    t_s: float  # mission seconds
    phase: str  # the flight's phase: connect, preflight, takeoff, survey, return, done, abort
    vehicles: tuple[VehicleSnapshot, ...] = ()
    coverage: CoverageSnapshot | None = None


EventKind = Literal[
    "hotspot_covered", "vehicle_lost", "vehicle_rejoined", "failsafe", "phase_changed"
]
JsonScalar = str | int | float | bool | None

# -- commands ----------------------------------------------------------------------------------

CommandId = str | int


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
    """Return to launch: every vehicle (sysid None) or one."""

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
class AddHotspotCommand:
    """A new hotspot, in grid cells (a lat/lon one is converted through the origin)."""

    name: ClassVar[str] = "add_hotspot"
    id: CommandId
    x: float
    y: float
    weight: float = 1.0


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
    | AddHotspotCommand
    | RemoveHotspotCommand
)


@dataclass(frozen=True)
class Rejection:
    """A command refused before the flight sees it; `id` is None when it had no usable id."""

    id: CommandId | None
    command: str | None
    reason: str


_ARGUMENTS: dict[str, frozenset[str]] = {
    "pause": frozenset(),
    "resume": frozenset(),
    "rtl": frozenset({"sysid"}),
    "land": frozenset({"sysid"}),
    "add_hotspot": frozenset({"x", "y", "lat", "lon", "weight"}),
    "remove_hotspot": frozenset({"index", "x", "y"}),
}
_MAX_ID_CHARS = 64


class _Invalid(Exception):
    """Why a command is rejected (internal to parse_command)."""


def parse_command(
    payload: bytes, *, grid: Grid, origin: Origin, max_bytes: int = 4096
) -> Command | Rejection:
    """Validate one message from the cmd topic. Pure: bytes in, a Command or a Rejection out."""
    if len(payload) > max_bytes:
        return Rejection(None, None, f"payload: larger than {max_bytes} bytes ({len(payload)})")
    try:
        doc = json.loads(payload.decode("utf-8"), parse_constant=_no_constant)
    except UnicodeDecodeError:
        return Rejection(None, None, "payload: not UTF-8 text")
    except ValueError as exc:
        return Rejection(None, None, f"payload: not JSON ({exc})")
    if not isinstance(doc, dict):
        return Rejection(None, None, f"payload: a command is a JSON object (got {_kind(doc)})")
    raw_id, name = doc.get("id"), doc.get("command")
    command_id = raw_id if _valid_id(raw_id) else None
    shown_name = name if isinstance(name, str) and name in _ARGUMENTS else None
    try:
        if "id" not in doc:
            raise _Invalid("id: required field is missing")
        if command_id is None:
            raise _Invalid(
                f"id: a non-empty string (at most {_MAX_ID_CHARS} characters) or an integer "
                f"(got {_show(raw_id)})"
            )
        if "command" not in doc:
            raise _Invalid("command: required field is missing")
        if shown_name is None:
            raise _Invalid(
                f"command: unknown command {_show(name)} (known: {', '.join(sorted(_ARGUMENTS))})"
            )
        args = {k: v for k, v in doc.items() if k not in ("id", "command")}
        extra = sorted(set(args) - _ARGUMENTS[shown_name])
        if extra:
            raise _Invalid(f"{shown_name}: unknown key {', '.join(map(repr, extra))}")
        return _build_command(shown_name, command_id, args, grid, origin)
    except _Invalid as exc:
        return Rejection(command_id, shown_name, str(exc))


def _build_command(
    name: str, command_id: CommandId, args: dict[str, Any], grid: Grid, origin: Origin
) -> Command:
    if name == "pause":
        return PauseCommand(command_id)
    if name == "resume":
        return ResumeCommand(command_id)
    if name in ("rtl", "land"):
        sysid = args.get("sysid")
        if sysid is not None and not (_is_int(sysid) and 1 <= sysid <= 254):
            raise _Invalid(f"{name}.sysid: a sysid is 1..254, or null for all (got {_show(sysid)})")
        return RtlCommand(command_id, sysid) if name == "rtl" else LandCommand(command_id, sysid)
    if name == "add_hotspot":
        x, y = _where(name, args, grid, origin)
        weight = _number(name, "weight", args.get("weight", 1.0))
        if not weight > 0:
            raise _Invalid(f"{name}.weight: must be greater than 0 (got {weight:g})")
        return AddHotspotCommand(command_id, x, y, weight)
    # remove_hotspot
    has_index = "index" in args
    if has_index == ("x" in args or "y" in args):
        raise _Invalid(f"{name}: give index, or x and y (got {_keys(args)})")
    if has_index:
        index = args["index"]
        if not (_is_int(index) and index >= 0):
            raise _Invalid(f"{name}.index: an integer >= 0 (got {_show(index)})")
        return RemoveHotspotCommand(command_id, index=index)
    x, y = _where(name, args, grid, origin)
    return RemoveHotspotCommand(command_id, x=x, y=y)


def _where(name: str, args: dict[str, Any], grid: Grid, origin: Origin) -> tuple[float, float]:
    """x, y in cells from {x, y} or {lat, lon}, inside the grid."""
    cells = "x" in args or "y" in args
    wgs84 = "lat" in args or "lon" in args
    if cells and wgs84:
        raise _Invalid(f"{name}: give x and y, or lat and lon, not both (got {_keys(args)})")
    if not (cells or wgs84):
        raise _Invalid(f"{name}: give x and y, or lat and lon (got {_keys(args)})")
    top = (grid.size_x - 1, grid.size_y - 1)
    if cells:
        x, y = _number(name, "x", args.get("x")), _number(name, "y", args.get("y"))
        for axis, value in (("x", x), ("y", y)):
            if not 0 <= value <= top["xy".index(axis)]:
                raise _Invalid(
                    f"{name}.{axis}: {value:g} is outside the grid (0..{top['xy'.index(axis)]})"
                )
        return x, y
    lat, lon = _number(name, "lat", args.get("lat")), _number(name, "lon", args.get("lon"))
    if not -90 <= lat <= 90:
        raise _Invalid(f"{name}.lat: a latitude is -90..90 (got {lat:g})")
    if not -180 <= lon <= 180:
        raise _Invalid(f"{name}.lon: a longitude is -180..180 (got {lon:g})")
    xy = wgs84_to_cells(lat, lon, origin=origin, cell_m=grid.cell_m)
    x, y = round(float(xy[0]), 9), round(float(xy[1]), 9)
    for axis, value in (("x", x), ("y", y)):
        if not 0 <= value <= top["xy".index(axis)]:
            raise _Invalid(
                f"{name}: its lat/lon lies at {axis} = {value:.1f}, outside the grid "
                f"(0..{top['xy'.index(axis)]})"
            )
    return x, y


def _number(name: str, key: str, value: Any) -> float:
    if value is None:
        raise _Invalid(f"{name}.{key}: required field is missing")
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise _Invalid(f"{name}.{key}: must be a number (got {_show(value)})")
    return float(value)


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _valid_id(value: Any) -> bool:
    if isinstance(value, str):
        return 0 < len(value) <= _MAX_ID_CHARS
    return _is_int(value)


def _no_constant(name: str) -> Any:
    raise ValueError(f"{name} is not a JSON number")


def _kind(value: Any) -> str:
    return {list: "an array", str: "a string", bool: "a boolean"}.get(
        type(value), "null" if value is None else "a number"
    )


def _show(value: Any) -> str:
    text = json.dumps(value)
    return text if len(text) <= 40 else text[:37] + "..."


def _keys(args: Mapping[str, Any]) -> str:
    return ", ".join(sorted(args)) or "no arguments"


# -- payloads ----------------------------------------------------------------------------------


def iso_time(wall_s: float) -> str:
    """UTC ISO 8601 with milliseconds: 2026-12-13T02:30:00.123Z."""
    stamp = datetime.fromtimestamp(wall_s, UTC).isoformat(timespec="milliseconds")
    return stamp.replace("+00:00", "Z")


def state_payload(v: VehicleSnapshot, *, t_s: float, phase: str, wall_s: float) -> bytes:
    return _dumps(
        {
            "sysid": v.sysid,
            "t_s": _round(t_s, 3),
            "time": iso_time(wall_s),
            "phase": phase,
            "role": v.role,
            "x": _round(v.x, 3),
            "y": _round(v.y, 3),
            "lat_deg": _round(v.lat_deg, 7),
            "lon_deg": _round(v.lon_deg, 7),
            "rel_alt_m": _round(v.rel_alt_m, 2),
            "alt_amsl_m": _round(v.alt_amsl_m, 2),
            "battery_pct": _round(v.battery_pct, 1),
            "mode": v.mode,
            "armed": v.armed,
            "link_pct": _round(v.link_pct, 1),
        }
    )


def coverage_payload(c: CoverageSnapshot, *, t_s: float, wall_s: float) -> bytes:
    return _dumps(
        {
            "t_s": _round(t_s, 3),
            "time": iso_time(wall_s),
            "covered": c.covered,
            "total": c.total,
            "fraction": _round(c.covered / c.total if c.total else 1.0, 4),
            "weighted_covered": _round(c.weighted_covered, 4),
            "weighted_total": _round(c.weighted_total, 4),
            "elapsed_s": _round(c.elapsed_s, 3),
        }
    )


def event_payload(
    kind: str,
    *,
    t_s: float,
    wall_s: float,
    sysid: int | None,
    message: str,
    data: Mapping[str, JsonScalar],
) -> bytes:
    return _dumps(
        {
            "event": kind,
            "t_s": _round(t_s, 3),
            "time": iso_time(wall_s),
            "sysid": sysid,
            "message": message,
            "data": dict(data),
        }
    )


def ack_payload(
    command_id: CommandId | None, command: str | None, *, accepted: bool, reason: str, wall_s: float
) -> bytes:
    return _dumps(
        {
            "id": command_id,
            "command": command,
            "accepted": accepted,
            "reason": reason,
            "time": iso_time(wall_s),
        }
    )


def status_payload(
    mission: str, *, online: bool, phase: str | None, reason: str, wall_s: float | None
) -> bytes:
    return _dumps(
        {
            "state": "online" if online else "offline",
            "mission": mission,
            "phase": phase,
            "reason": reason,
            "time": None if wall_s is None else iso_time(wall_s),
        }
    )


def _finite(value: float | None) -> float | None:
    return value if value is not None and math.isfinite(value) else None


def _round(value: float | None, digits: int) -> float | None:
    value = _finite(None if value is None else float(value))
    return None if value is None else round(value, digits)


def _clean(value: Any) -> Any:
    """JSON-safe: non-finite floats to null, numpy scalars to Python, unknowns to strings."""
    if isinstance(value, dict):
        return {str(k): _clean(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_clean(v) for v in value]
    if isinstance(value, bool | str | int) or value is None:
        return value
    if isinstance(value, float):
        return _finite(value)
    item = getattr(value, "item", None)  # numpy scalars
    return _clean(item()) if callable(item) else str(value)


def _dumps(doc: Mapping[str, Any]) -> bytes:
    return json.dumps(_clean(doc), separators=(",", ":"), allow_nan=False).encode()


# -- the bridge --------------------------------------------------------------------------------


@dataclass(frozen=True)
class MqttStats:
    """Counters of one bridge, for logs, tests and metrics.json."""

    connected: bool
    attempts: int  # connection attempts
    connections: int  # successful ones
    published: int  # outbox messages delivered (states and coverage are not counted)
    dropped: int  # outbox messages dropped because it was full
    commands_received: int  # valid commands handed to the flight
    commands_rejected: int  # rejected by the bridge (malformed, unknown, duplicate, queue full)
    last_error: str | None


@dataclass(frozen=True)
class _Outgoing:
    topic: str
    payload: bytes
    qos: int
    retain: bool


class MqttBridge:
    """The flight's MQTT side. Start `run()` as a task; feed it with `update`, `event`, `ack`.

    Every method but `run` and `commands` is synchronous and never blocks or raises.
    """

    def __init__(
        self,
        url: str,
        *,
        mission_name: str,
        grid: Grid,
        origin: Origin,
        ca_file: str | None = None,
        state_rate_hz: float = 2.0,
        params: MqttParams | None = None,
        wall_clock: Callable[[], float] = time.time,
    ) -> None:
        """Validate everything now (MqttConfigError is an InputError): bad settings fail early."""
        self.url = parse_url(url)
        self._tls = tls_context(self.url, ca_file)
        if not (math.isfinite(state_rate_hz) and state_rate_hz > 0):
            raise MqttConfigError("mqtt.state_rate_hz", f"must be > 0 (got {state_rate_hz:g})")
        self.mission_name = mission_name
        self.topics = Topics.of(self.url.prefix, mission_name)
        self._grid = grid
        self._origin = origin
        self._period_s = 1.0 / state_rate_hz
        self._params = params or MqttParams()
        self._wall = wall_clock
        self._outbox: deque[_Outgoing] = deque(maxlen=self._params.outbox_size)
        self._wake = asyncio.Event()
        self._commands: asyncio.Queue[Command] = asyncio.Queue(self._params.command_queue_size)
        self._recent_ids: deque[CommandId] = deque(maxlen=self._params.recent_ids)
        self._snapshot: SwarmSnapshot | None = None
        self._phase: str | None = None
        self._connected = False
        self._attempts = 0
        self._connections = 0
        self._published = 0
        self._dropped = 0
        self._received = 0
        self._rejected = 0
        self._last_error: str | None = None
        self._warned_drop = False
        self._warned_auth = False

    @classmethod
    def from_mission(
        cls, mission: Mission, *, params: MqttParams | None = None
    ) -> MqttBridge | None:
        """The bridge the mission's `mqtt:` block asks for; None when `mqtt.url` is not set."""
        if mission.mqtt.url is None:
            return None
        return cls(
            mission.mqtt.url,
            mission_name=mission.name,
            grid=mission.grid,
            origin=mission.origin,
            ca_file=mission.mqtt.ca_file,
            state_rate_hz=mission.mqtt.state_rate_hz,
            params=params,
        )

    # -- the flight's side: synchronous, never blocking, never raising -------------------------

    def update(self, snapshot: SwarmSnapshot) -> None:
        """The latest swarm state (replaces the previous one; published at state_rate_hz).

        A phase different from the last one publishes the retained status and a
        `phase_changed` event at once.
        """
        self._snapshot = snapshot
        if snapshot.phase != self._phase:
            previous, self._phase = self._phase, snapshot.phase
            self._enqueue(self.topics.status, self._status(online=True), qos=1, retain=True)
            self.event(
                "phase_changed",
                t_s=snapshot.t_s,
                message=f"phase {snapshot.phase}",
                data={"from": previous, "to": snapshot.phase},
            )

    def event(
        self,
        kind: EventKind,
        *,
        t_s: float,
        sysid: int | None = None,
        message: str = "",
        data: Mapping[str, JsonScalar] | None = None,
    ) -> None:
        """Publish one event on PREFIX/MISSION/events (through the bounded outbox)."""
        payload = event_payload(
            kind, t_s=t_s, wall_s=self._wall(), sysid=sysid, message=message, data=data or {}
        )
        self._enqueue(self.topics.events, payload, qos=1)

    def ack(self, command: Command, *, accepted: bool, reason: str = "") -> None:
        """The flight's verdict on a command it read: published on PREFIX/MISSION/cmd/ack."""
        level = logging.INFO if accepted else logging.WARNING
        log.log(
            level,
            "mqtt: command %s %r %s%s",
            command.name,
            command.id,
            "accepted" if accepted else "refused",
            f": {reason}" if reason else "",
        )
        payload = ack_payload(
            command.id, command.name, accepted=accepted, reason=reason, wall_s=self._wall()
        )
        self._enqueue(self.topics.ack, payload, qos=1)

    def command_nowait(self) -> Command | None:
        """The next valid command, or None (for a flight loop that polls once per tick)."""
        try:
            return self._commands.get_nowait()
        except asyncio.QueueEmpty:
            return None

    async def commands(self) -> AsyncIterator[Command]:
        """Valid commands, in arrival order, forever; the flight acks each with `ack`."""
        while True:
            yield await self._commands.get()

    @property
    def stats(self) -> MqttStats:
        return MqttStats(
            connected=self._connected,
            attempts=self._attempts,
            connections=self._connections,
            published=self._published,
            dropped=self._dropped,
            commands_received=self._received,
            commands_rejected=self._rejected,
            last_error=self._last_error,
        )

    # -- the background task ---------------------------------------------------------------------

    async def run(self) -> None:
        """Connect, publish and receive until cancelled, reconnecting with backoff.

        Failure policy: observability never takes the flight down, so this
        returns only by cancellation and raises nothing else; errors are logged.
        """
        p = self._params
        backoff_s = p.backoff_initial_s
        failing = False  # in a streak of failed attempts: only the first one is logged
        while True:
            self._attempts += 1
            connections = self._connections
            error: Exception | None = None
            try:
                await self._session()
            except (aiomqtt.MqttError, OSError) as exc:
                error = exc
            except Exception as exc:
                # A bug of ours: log it with its traceback, then carry on as after a drop.
                error = exc
                log.error("mqtt: internal error, reconnecting", exc_info=exc)
            self._connected = False
            self._last_error = str(error)
            _honour_cancellation()
            if self._connections > connections:
                backoff_s = p.backoff_initial_s
                log.warning(
                    "mqtt: connection to %s lost (%s); reconnecting", self.url.redacted, error
                )
            elif _is_auth_failure(error):
                if not self._warned_auth:
                    self._warned_auth = True
                    log.error(
                        "mqtt: %s refused the credentials of user %r (%s): fix the user and "
                        "password in mqtt.url; retrying up to every %g s, the flight goes on",
                        self.url.redacted,
                        self.url.username,
                        error,
                        p.backoff_max_s,
                    )
            elif not failing:
                log.warning(
                    "mqtt: cannot reach %s (%s); retrying with backoff up to %g s, "
                    "the flight goes on",
                    self.url.redacted,
                    error,
                    p.backoff_max_s,
                )
            failing = True
            await asyncio.sleep(backoff_s)
            backoff_s = min(backoff_s * 2, p.backoff_max_s)

    async def _session(self) -> None:
        """One connection: subscribe, then send and receive until it breaks or we are cancelled."""
        p = self._params
        client = aiomqtt.Client(
            self.url.host,
            self.url.port,
            username=self.url.username,
            password=self.url.password,
            will=aiomqtt.Will(
                self.topics.status,
                status_payload(
                    self.mission_name,
                    online=False,
                    phase=None,
                    reason="connection lost",
                    wall_s=None,
                ),
                qos=1,
                retain=True,
            ),
            keepalive=p.keepalive_s,
            timeout=p.operation_timeout_s,
            max_queued_incoming_messages=p.incoming_queue_size,
            tls_context=self._tls,
        )
        async with contextlib.AsyncExitStack() as stack:
            async with asyncio.timeout(p.connect_timeout_s):
                await stack.enter_async_context(client)
            self._connected = True
            self._connections += 1
            self._last_error = None
            log.info("mqtt: connected to %s", self.url.redacted)
            try:
                await client.publish(
                    self.topics.status, self._status(online=True), qos=1, retain=True
                )
                await self._subscribe(client)
                await _first_to_fail(
                    asyncio.create_task(self._receive(client), name="mqtt.receive"),
                    asyncio.create_task(self._send(client), name="mqtt.send"),
                )
            except asyncio.CancelledError:
                await self._goodbye(client)
                raise

    async def _subscribe(self, client: aiomqtt.Client) -> None:
        granted = await client.subscribe(self.topics.cmd, qos=1)
        codes = [getattr(g, "value", g) for g in granted]
        if any(not isinstance(c, int) or c >= 0x80 for c in codes):
            log.error(
                "mqtt: the broker refused the subscription to %s: no commands", self.topics.cmd
            )

    async def _goodbye(self, client: aiomqtt.Client) -> None:
        """On a clean exit: what is left in the outbox, then the retained offline status."""
        try:
            async with asyncio.timeout(self._params.goodbye_timeout_s):
                await self._drain(client)
                status = self._status(online=False, reason="ground station stopped")
                await client.publish(self.topics.status, status, qos=1, retain=True)
            log.info("mqtt: offline status published")
        except (aiomqtt.MqttError, OSError, TimeoutError) as exc:
            log.warning("mqtt: could not publish the offline status (%s)", exc)

    async def _send(self, client: aiomqtt.Client) -> None:
        loop = asyncio.get_running_loop()
        next_state_s = loop.time()
        while True:
            _honour_cancellation()
            self._wake.clear()
            await self._drain(client)
            if loop.time() >= next_state_s:
                await self._publish_snapshot(client)
                # Behind schedule (a slow broker): skip, never burst to catch up.
                next_state_s = max(next_state_s + self._period_s, loop.time())
            with contextlib.suppress(TimeoutError):
                async with asyncio.timeout_at(next_state_s):
                    await self._wake.wait()

    async def _drain(self, client: aiomqtt.Client) -> None:
        while self._outbox:
            item = self._outbox.popleft()
            try:
                await client.publish(item.topic, item.payload, qos=item.qos, retain=item.retain)
            except BaseException:
                # Not delivered: back to the front, unless newer messages filled the outbox.
                if len(self._outbox) < self._params.outbox_size:
                    self._outbox.appendleft(item)
                else:
                    self._dropped += 1
                raise
            self._published += 1
        self._warned_drop = False

    async def _publish_snapshot(self, client: aiomqtt.Client) -> None:
        snap = self._snapshot
        if snap is None:
            return
        wall_s = self._wall()
        for v in snap.vehicles:
            payload = state_payload(v, t_s=snap.t_s, phase=snap.phase, wall_s=wall_s)
            await client.publish(self.topics.vehicle_state(v.sysid), payload, qos=0)
        if snap.coverage is not None:
            payload = coverage_payload(snap.coverage, t_s=snap.t_s, wall_s=wall_s)
            await client.publish(self.topics.coverage, payload, qos=0)

    async def _receive(self, client: aiomqtt.Client) -> None:
        async for message in client.messages:
            raw = message.payload
            payload = bytes(raw) if isinstance(raw, bytes | bytearray) else str(raw).encode()
            self._handle(payload, retained=message.retain)

    def _handle(self, payload: bytes, *, retained: bool) -> None:
        """One message from the cmd topic: to the flight, or rejected on the ack topic."""
        result = parse_command(
            payload, grid=self._grid, origin=self._origin, max_bytes=self._params.max_payload_bytes
        )
        if isinstance(result, Rejection):
            self._reject(result)
        elif retained:
            # A retained command would be obeyed again at every reconnect.
            self._reject(
                Rejection(result.id, result.name, "retained: publish commands without retain")
            )
        elif result.id in self._recent_ids:
            self._reject(Rejection(result.id, result.name, "duplicate id: already received"))
        else:
            self._recent_ids.append(result.id)
            try:
                self._commands.put_nowait(result)
            except asyncio.QueueFull:
                size = self._params.command_queue_size
                self._reject(
                    Rejection(result.id, result.name, f"busy: {size} commands not yet handled")
                )
                return
            self._received += 1
            log.info("mqtt: command %s %r received", result.name, result.id)

    def _reject(self, r: Rejection) -> None:
        self._rejected += 1
        log.warning("mqtt: command %r rejected: %s", r.id, r.reason)
        payload = ack_payload(r.id, r.command, accepted=False, reason=r.reason, wall_s=self._wall())
        self._enqueue(self.topics.ack, payload, qos=1)

    def _status(self, *, online: bool, reason: str = "") -> bytes:
        return status_payload(
            self.mission_name, online=online, phase=self._phase, reason=reason, wall_s=self._wall()
        )

    def _enqueue(self, topic: str, payload: bytes, *, qos: int, retain: bool = False) -> None:
        if len(self._outbox) == self._outbox.maxlen:
            self._dropped += 1  # the deque drops the oldest on append
            if not self._warned_drop:
                self._warned_drop = True
                log.warning(
                    "mqtt: outbox full (%d): dropping the oldest messages", self._params.outbox_size
                )
        self._outbox.append(_Outgoing(topic, payload, qos, retain))
        self._wake.set()
