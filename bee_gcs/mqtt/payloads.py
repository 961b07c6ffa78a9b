"""The wire format of docs/MQTT.md: topics, the snapshots the flight hands over, payloads.

Pure: values in, JSON bytes out; and command bytes in, a Command (through
`bee_gcs.commands`, the one validated path) or CommandRejected out.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from datetime import UTC, datetime
from typing import Any

from bee_gcs.commands import Command, CommandId, parse_command
from bee_gcs.coverage import CoverageState
from bee_gcs.errors import CommandRejected
from bee_gcs.geo import Origin
from bee_gcs.mission import Grid
from bee_gcs.model import GlobalSetpoint, VehicleState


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

    @property
    def detections(self) -> str:
        return f"{self.base}/detections"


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
    # The vehicle's part in the flight, passed through as the flight names it (plan,
    # returning, lost, pilot, "autopilot failsafe: MODE", quarantined, down, home, ...).
    role: str = "-"
    heading_deg: float | None = None
    age_s: float | None = None  # mission seconds since the vehicle was last heard
    setpoint: GlobalSetpoint | None = None  # the last one the ground station sent
    # A job of sorties (issue 20): sensors it still carries, and its sortie from 1.
    sensors_left: int | None = None
    sortie: int | None = None
    awaiting_reload: bool = False  # swapped on the ground, waiting for the operator's `reloaded`

    @classmethod
    def of(
        cls,
        state: VehicleState,
        *,
        xy: Iterable[float] | None,
        role: str,
        now_s: float | None = None,
        setpoint: GlobalSetpoint | None = None,
        sortie: tuple[int, int] | None = None,
        awaiting_reload: bool = False,
    ) -> VehicleSnapshot:
        """From a link's telemetry and the vehicle's grid position (nan or None: unknown)."""
        x: float | None = None
        y: float | None = None
        if xy is not None:
            x, y = (float(v) for v in xy)
        age = None if now_s is None else _finite(state.age_s(now_s))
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
            heading_deg=state.heading_deg,
            age_s=age,
            setpoint=setpoint,
            sensors_left=None if sortie is None else sortie[0],
            sortie=None if sortie is None else sortie[1],
            awaiting_reload=awaiting_reload,
        )


@dataclass(frozen=True)
class CoverageSnapshot:
    covered: int
    total: int
    weighted_covered: float
    weighted_total: float
    elapsed_s: float  # mission seconds since the survey (or the flight) started
    # Searching: P(a hotspot remains undetected), the stopping rule's measure (issue 19).
    residual_p: float | None = None

    @classmethod
    def of(cls, state: CoverageState, *, elapsed_s: float) -> CoverageSnapshot:
        return cls(
            covered=state.n_covered,
            total=state.n_hotspots,
            weighted_covered=state.weighted_covered,
            weighted_total=float(state.weights.sum()),
            elapsed_s=elapsed_s,
            residual_p=None if state.search is None else state.search.residual_p,
        )


@dataclass(frozen=True)
class SwarmSnapshot:
    """What the flight hands to `MqttBridge.update`: the latest of it is published."""

    t_s: float  # mission seconds
    phase: str  # the flight's phase: connect, preflight, takeoff, survey, return, done, abort
    vehicles: tuple[VehicleSnapshot, ...] = ()
    coverage: CoverageSnapshot | None = None


JsonScalar = str | int | float | bool | None

# -- commands in ---------------------------------------------------------------------------------


def read_command(
    payload: bytes,
    *,
    grid: Grid,
    origin: Origin,
    max_bytes: int = 4096,
    implied: str | None = None,
) -> Command:
    """One message from the cmd (or detections) topic as a Command; CommandRejected names why."""
    if len(payload) > max_bytes:
        raise CommandRejected(
            None, None, "payload", f"larger than {max_bytes} bytes ({len(payload)})"
        )
    try:
        doc = json.loads(payload.decode("utf-8"), parse_constant=_no_constant)
    except UnicodeDecodeError:
        raise CommandRejected(None, None, "payload", "not UTF-8 text") from None
    except ValueError as exc:
        raise CommandRejected(None, None, "payload", f"not JSON ({exc})") from None
    return parse_command(doc, grid=grid, origin=origin, implied=implied)


def _no_constant(name: str) -> Any:
    raise ValueError(f"{name} is not a JSON number")


# -- payloads out ----------------------------------------------------------------------------------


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
            **sortie_fields(v),
        }
    )


def sortie_fields(v: VehicleSnapshot) -> dict[str, int | bool]:
    """`sensors_left`, `sortie` and `awaiting_reload`, in a job of sorties only (else absent)."""
    if v.sensors_left is None or v.sortie is None:
        return {}
    return {
        "sensors_left": v.sensors_left,
        "sortie": v.sortie,
        "awaiting_reload": v.awaiting_reload,
    }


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
            # Only when searching, so a non-searching flight's payload is what it was.
            **({} if c.residual_p is None else {"residual_p": float(f"{c.residual_p:.4g}")}),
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
