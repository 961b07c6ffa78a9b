"""The mission file's schema and `load_mission(path) -> Mission`."""

from __future__ import annotations

import json
import math
import re
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any, Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from bee_gcs.errors import MissionError, Problem
from bee_gcs.geo import Origin, wgs84_to_cells


@dataclass(frozen=True)
class Grid:
    size_x: int
    size_y: int
    cell_m: float = 10.0


@dataclass(frozen=True)
class Hotspot:
    x: float
    y: float
    weight: float = 1.0


@dataclass(frozen=True)
class Vehicles:
    count: int
    connect: tuple[str, ...] = ("udpin:0.0.0.0:14550",)
    sysids: tuple[int, ...] | None = None  # None: the first `count` sysids heard


@dataclass(frozen=True)
class Algorithm:
    name: str = "abc-levy-assign"
    levy_weight: float = 3.0
    params: tuple[
        tuple[str, float], ...
    ] = ()  # algorithm-specific knobs, validated by make_planner


@dataclass(frozen=True)
class Limits:
    max_steps: int = 3000
    max_flight_time_s: float = 1800.0


@dataclass(frozen=True)
class Timeouts:
    connect_s: float = 30.0
    preflight_s: float = 120.0
    takeoff_s: float = 60.0
    return_s: float = 600.0
    command_s: float = 1.5
    command_retries: int = 3


@dataclass(frozen=True)
class Rates:
    setpoint_hz: float = 10.0
    telemetry_hz: float = 5.0
    heartbeat_hz: float = 1.0


@dataclass(frozen=True)
class Safety:
    min_separation_m: float = 5.0
    link_lost_s: float = 3.0
    min_battery_pct: float = 50.0  # preflight: no take-off below this
    reserve_battery_pct: float = 25.0  # in flight: go home below this
    on_abort: str = "rtl"  # rtl | land
    geofence_margin_cells: float = 0.0


@dataclass(frozen=True)
class LinkSettings:
    gcs_sysid: int = 255
    signing_key_env: str | None = None  # name of an environment variable holding the key


@dataclass(frozen=True)
class Mqtt:
    url: str | None = None
    state_rate_hz: float = 2.0
    ca_file: str | None = None


@dataclass(frozen=True)
class Mission:
    name: str
    path: str
    grid: Grid
    start: tuple[float, float]
    hotspots: tuple[Hotspot, ...]
    vehicles: Vehicles
    origin: Origin = field(default_factory=Origin)
    survey_altitude_m: float = 30.0
    cover_radius: float = 3.0
    max_step: float = 5.0
    cruise_speed_mps: float = 8.0
    algorithm: Algorithm = field(default_factory=Algorithm)
    limits: Limits = field(default_factory=Limits)
    timeouts: Timeouts = field(default_factory=Timeouts)
    rates: Rates = field(default_factory=Rates)
    safety: Safety = field(default_factory=Safety)
    link: LinkSettings = field(default_factory=LinkSettings)
    mqtt: Mqtt = field(default_factory=Mqtt)
    seed: int = 0
    locations: Mapping[str, tuple[int, int]] = field(
        default_factory=lambda: MappingProxyType({}), compare=False, repr=False
    )

    @property
    def step_period_s(self) -> float:
        """Seconds one planning step takes at cruise speed."""
        return self.max_step * self.grid.cell_m / self.cruise_speed_mps

    def problem(self, field_path: str, message: str) -> Problem:
        """A problem located at `field_path` (or its nearest ancestor) in this mission's file."""
        line, column = _nearest_location(self.locations, field_path)
        return Problem(self.path, line, column, field_path, message)


# Loading and validation
# ---------------------------------------------------------------------------

_URL = re.compile(r"^(udpin|udpout|udp|tcp|tcpin):[^:/\s]+:\d{1,5}$|^serial:[^:\s]+(:\d+)?$")
_MQTT_URL = re.compile(r"^mqtts?://([^@/\s]+@)?[^:/\s]+(:\d{1,5})?(/[^\s]*)?$")


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True, frozen=True)


class _Grid(_Strict):
    size: list[int] = Field(min_length=2, max_length=2)
    cell_m: float = Field(default=10.0, gt=0)


class _Origin(_Strict):
    lat: float = Field(default=Origin.lat_deg, ge=-90, le=90)
    lon: float = Field(default=Origin.lon_deg, ge=-180, le=180)
    alt_m: float = Origin.alt_m


class _Vehicles(_Strict):
    count: int = Field(gt=0)
    connect: list[str] = Field(default_factory=lambda: list(Vehicles.connect), min_length=1)
    sysids: list[int] | None = None


class _Algorithm(_Strict):
    name: str = Algorithm.name
    levy_weight: float = Field(default=Algorithm.levy_weight, gt=0)
    params: dict[str, float] = Field(default_factory=dict)


class _Limits(_Strict):
    max_steps: int = Field(default=Limits.max_steps, gt=0)
    max_flight_time_s: float = Field(default=Limits.max_flight_time_s, gt=0)


class _Timeouts(_Strict):
    connect_s: float = Field(default=Timeouts.connect_s, gt=0)
    preflight_s: float = Field(default=Timeouts.preflight_s, gt=0)
    takeoff_s: float = Field(default=Timeouts.takeoff_s, gt=0)
    return_s: float = Field(default=Timeouts.return_s, gt=0)
    command_s: float = Field(default=Timeouts.command_s, gt=0)
    command_retries: int = Field(default=Timeouts.command_retries, ge=0)


class _Rates(_Strict):
    setpoint_hz: float = Field(default=Rates.setpoint_hz, ge=2)
    telemetry_hz: float = Field(default=Rates.telemetry_hz, gt=0)
    heartbeat_hz: float = Field(default=Rates.heartbeat_hz, gt=0)


class _Safety(_Strict):
    min_separation_m: float = Field(default=Safety.min_separation_m, ge=0)
    link_lost_s: float = Field(default=Safety.link_lost_s, gt=0)
    min_battery_pct: float = Field(default=Safety.min_battery_pct, ge=0, le=100)
    reserve_battery_pct: float = Field(default=Safety.reserve_battery_pct, ge=0, le=100)
    on_abort: Literal["rtl", "land"] = "rtl"
    geofence_margin_cells: float = Field(default=Safety.geofence_margin_cells, ge=0)


class _Link(_Strict):
    gcs_sysid: int = Field(default=LinkSettings.gcs_sysid, ge=1, le=255)
    signing_key_env: str | None = None


class _Mqtt(_Strict):
    url: str | None = None
    state_rate_hz: float = Field(default=Mqtt.state_rate_hz, gt=0)
    ca_file: str | None = None


class _Mission(_Strict):
    name: str = Field(min_length=1)
    grid: _Grid
    origin: _Origin = Field(default_factory=_Origin)
    start: list[float] = Field(min_length=2, max_length=2)
    survey_altitude_m: float = Field(default=30.0, gt=0)
    cover_radius: float = Field(default=3.0, gt=0)
    max_step: float = Field(default=5.0, gt=0)
    cruise_speed_mps: float = Field(default=8.0, gt=0)
    hotspots: list[Any] | None = None
    hotspots_file: str | None = None
    vehicles: _Vehicles
    algorithm: _Algorithm = Field(default_factory=_Algorithm)
    limits: _Limits = Field(default_factory=_Limits)
    timeouts: _Timeouts = Field(default_factory=_Timeouts)
    rates: _Rates = Field(default_factory=_Rates)
    safety: _Safety = Field(default_factory=_Safety)
    link: _Link = Field(default_factory=_Link)
    mqtt: _Mqtt = Field(default_factory=_Mqtt)
    seed: int = Field(default=0, ge=0)


class _CellHotspot(_Strict):
    x: float
    y: float
    weight: float = Field(default=1.0, gt=0)


class _Wgs84Hotspot(_Strict):
    lat: float = Field(ge=-90, le=90)
    lon: float = Field(ge=-180, le=180)
    weight: float = Field(default=1.0, gt=0)


def _path_str(loc: tuple[str | int, ...]) -> str:
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += f".{part}" if out else part
    return out


def _nearest_location(locations: Mapping[str, tuple[int, int]], path: str) -> tuple[int, int]:
    while path:
        if path in locations:
            return locations[path]
        cut = max(path.rfind("."), path.rfind("["))
        path = path[:cut] if cut > 0 else ""
    return locations.get("", (1, 1))


_CONSTRUCTOR = yaml.SafeLoader("")


def _construct(node: yaml.Node) -> Any:
    return _CONSTRUCTOR.construct_object(node, deep=True)


class _Located:
    """The document as plain Python values, with the line and column of every field path."""

    def __init__(self) -> None:
        self.locations: dict[str, tuple[int, int]] = {}
        self.key_locations: dict[str, tuple[int, int]] = {}
        self.duplicate_keys: list[tuple[str, tuple[int, int]]] = []

    def convert(self, node: yaml.Node, path: str) -> Any:
        self.locations[path] = (node.start_mark.line + 1, node.start_mark.column + 1)
        if isinstance(node, yaml.MappingNode):
            result: dict[Any, Any] = {}
            for key_node, value_node in node.value:
                key = _construct(key_node)
                sub = f"{path}.{key}" if path else str(key)
                where = (key_node.start_mark.line + 1, key_node.start_mark.column + 1)
                if key in result:
                    self.duplicate_keys.append((sub, where))
                self.key_locations[sub] = where
                result[key] = self.convert(value_node, sub)
            return result
        if isinstance(node, yaml.SequenceNode):
            return [self.convert(item, f"{path}[{i}]") for i, item in enumerate(node.value)]
        return _construct(node)


def _describe(value: Any) -> str:
    text = json.dumps(value, default=str) if not isinstance(value, str) else repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _pydantic_message(error: Mapping[str, Any]) -> str:
    kind = error["type"]
    if kind == "missing":
        return "required field is missing"
    if kind == "extra_forbidden":
        return f"unknown key (got {_describe(error['loc'][-1])})"
    msg = str(error["msg"])
    msg = msg[0].lower() + msg[1:] if msg else msg
    return f"{msg} (got {_describe(error.get('input'))})"


class _Collector:
    def __init__(self, path: str, doc: _Located) -> None:
        self.path = path
        self.doc = doc
        self.problems: list[Problem] = []

    def add(self, field_path: str, message: str, *, at_key: bool = False) -> None:
        where = self.doc.key_locations.get(field_path) if at_key else None
        line, column = where or _nearest_location(self.doc.locations, field_path)
        self.problems.append(Problem(self.path, line, column, field_path, message))

    def sorted(self) -> list[Problem]:
        return sorted(self.problems, key=lambda p: (p.line, p.column))

    def add_validation(self, exc: ValidationError, prefix: tuple[str | int, ...] = ()) -> None:
        for error in exc.errors():
            loc = prefix + tuple(error["loc"])
            self.add(
                _path_str(loc), _pydantic_message(error), at_key=error["type"] == "extra_forbidden"
            )


def load_mission(path: str | Path) -> Mission:
    """Read and validate a mission file; every problem at once in one MissionError."""
    p = Path(path)
    shown = str(path)
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise MissionError([Problem(shown, 0, 0, "", f"cannot read the file ({exc})")]) from exc
    doc = _Located()
    try:
        root = yaml.compose(text, Loader=yaml.SafeLoader)
        raw = doc.convert(root, "") if root is not None else None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        line, column = (mark.line + 1, mark.column + 1) if mark else (0, 0)
        reason = getattr(exc, "problem", None) or str(exc)
        raise MissionError([Problem(shown, line, column, "", f"not valid YAML: {reason}")]) from exc
    problems = _Collector(shown, doc)
    if not isinstance(raw, dict):
        problems.add("", f"a mission is a mapping of keys (got {_describe(raw)})")
        raise MissionError(problems.problems)
    for key_path, where in doc.duplicate_keys:
        problems.problems.append(Problem(shown, *where, key_path, "key given twice"))
    try:
        model = _Mission.model_validate(raw)
    except ValidationError as exc:
        problems.add_validation(exc)
        if isinstance(raw.get("hotspots"), list):
            # Report the hotspots' own problems too, so one run shows them all.
            list(_hotspot_entries(raw["hotspots"], "hotspots", Origin(), Grid(2, 2), problems))
        raise MissionError(problems.sorted()) from exc
    mission = _build(model, p, shown, doc, problems)
    if problems.problems or mission is None:
        raise MissionError(problems.sorted())
    return mission


def _build(m: _Mission, p: Path, shown: str, doc: _Located, problems: _Collector) -> Mission | None:
    size_x, size_y = m.grid.size
    for i, n in enumerate(m.grid.size):
        if n < 2:
            problems.add(f"grid.size[{i}]", f"a grid needs at least 2 cells a side (got {n})")
    origin = Origin(m.origin.lat, m.origin.lon, m.origin.alt_m)
    grid = Grid(size_x, size_y, m.grid.cell_m)
    in_grid = _grid_check(size_x, size_y)
    for i, v in enumerate(m.start):
        why = in_grid(i, v)
        if why:
            problems.add(f"start[{i}]", why)

    hotspots = _load_hotspots(m, p, origin, grid, problems, in_grid)

    for i, url in enumerate(m.vehicles.connect):
        if not _URL.match(url):
            problems.add(
                f"vehicles.connect[{i}]",
                "not a connection URL like udpin:0.0.0.0:14550, udpout:HOST:PORT, "
                f"tcp:HOST:PORT or serial:DEVICE:BAUD (got {url!r})",
            )
    if m.vehicles.sysids is not None:
        ids = m.vehicles.sysids
        if len(ids) != m.vehicles.count:
            problems.add(
                "vehicles.sysids",
                f"lists {len(ids)} sysids for {m.vehicles.count} vehicles (got {ids})",
            )
        for i, s in enumerate(ids):
            if not 1 <= s <= 254:
                problems.add(f"vehicles.sysids[{i}]", f"a sysid is 1..254 (got {s})")
        if len(set(ids)) != len(ids):
            problems.add("vehicles.sysids", f"sysids must differ (got {ids})")
    if m.safety.reserve_battery_pct >= m.safety.min_battery_pct:
        problems.add(
            "safety.reserve_battery_pct",
            f"must be below safety.min_battery_pct ({m.safety.min_battery_pct:g}) "
            f"(got {m.safety.reserve_battery_pct:g})",
        )
    if m.mqtt.url is not None and not _MQTT_URL.match(m.mqtt.url):
        problems.add(
            "mqtt.url",
            f"not an MQTT URL like mqtt://[user:pass@]host:port/prefix (got {m.mqtt.url!r})",
        )
    if problems.problems:
        return None
    return Mission(
        name=m.name,
        path=shown,
        grid=grid,
        start=(float(m.start[0]), float(m.start[1])),
        hotspots=tuple(hotspots),
        vehicles=Vehicles(
            count=m.vehicles.count,
            connect=tuple(m.vehicles.connect),
            sysids=tuple(m.vehicles.sysids) if m.vehicles.sysids is not None else None,
        ),
        origin=origin,
        survey_altitude_m=m.survey_altitude_m,
        cover_radius=m.cover_radius,
        max_step=m.max_step,
        cruise_speed_mps=m.cruise_speed_mps,
        algorithm=Algorithm(
            name=m.algorithm.name,
            levy_weight=m.algorithm.levy_weight,
            params=tuple(sorted(m.algorithm.params.items())),
        ),
        limits=Limits(**m.limits.model_dump()),
        timeouts=Timeouts(**m.timeouts.model_dump()),
        rates=Rates(**m.rates.model_dump()),
        safety=Safety(**m.safety.model_dump()),
        link=LinkSettings(**m.link.model_dump()),
        mqtt=Mqtt(**m.mqtt.model_dump()),
        seed=m.seed,
        locations=MappingProxyType(dict(doc.locations)),
    )


def _grid_check(size_x: int, size_y: int) -> Any:
    def check(axis: int, value: float) -> str | None:
        top = (size_x, size_y)[axis] - 1
        if not (math.isfinite(value) and 0 <= value <= top):
            return f"{value:g} is outside the grid (0..{top})"
        return None

    return check


def _load_hotspots(
    m: _Mission, p: Path, origin: Origin, grid: Grid, problems: _Collector, in_grid: Any
) -> list[Hotspot]:
    if (m.hotspots is None) == (m.hotspots_file is None):
        problems.add("hotspots", "give exactly one of hotspots or hotspots_file")
        return []
    if m.hotspots is not None:
        entries = list(_hotspot_entries(m.hotspots, "hotspots", origin, grid, problems))
    else:
        assert m.hotspots_file is not None
        entries = list(_geojson_hotspots(p.parent / m.hotspots_file, origin, grid, problems))
    hotspots: list[Hotspot] = []
    seen: dict[tuple[float, float], str] = {}
    for field_path, h, given_in_cells in entries:
        bad = False
        for axis, value in enumerate((h.x, h.y)):
            why = in_grid(axis, value)
            if why and given_in_cells:
                problems.add(f"{field_path}.{'xy'[axis]}", why)
            elif why:
                problems.add(
                    field_path, f"its lat/lon lies at {'xy'[axis]} = " + why.replace(" is ", ", ")
                )
            bad = bad or why is not None
        key = (round(h.x, 6), round(h.y, 6))
        if key in seen:
            problems.add(field_path, f"duplicates {seen[key]} (got x={h.x:g}, y={h.y:g})")
            bad = True
        seen.setdefault(key, field_path)
        if not bad:
            hotspots.append(h)
    if not entries and not problems.problems:
        problems.add("hotspots", "a mission needs at least one hotspot (got none)")
    return hotspots


def _hotspot_entries(
    raw: list[Any], prefix: str, origin: Origin, grid: Grid, problems: _Collector
) -> Iterator[tuple[str, Hotspot, bool]]:
    for i, item in enumerate(raw):
        field_path = f"{prefix}[{i}]"
        if not isinstance(item, dict):
            problems.add(
                field_path,
                f"a hotspot is {{x, y, weight}} or {{lat, lon, weight}} (got {_describe(item)})",
            )
            continue
        try:
            if "lat" in item or "lon" in item:
                w = _Wgs84Hotspot.model_validate(item)
                x, y = _wgs84_to_cell(origin, grid, w.lat, w.lon)
                yield field_path, Hotspot(x, y, w.weight), False
            else:
                c = _CellHotspot.model_validate(item)
                yield field_path, Hotspot(c.x, c.y, c.weight), True
        except ValidationError as exc:
            problems.add_validation(exc, (prefix, i))


def _geojson_hotspots(
    path: Path, origin: Origin, grid: Grid, problems: _Collector
) -> Iterator[tuple[str, Hotspot, bool]]:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
        features = data["features"]
        if not isinstance(features, list):
            raise TypeError("features is not a list")
    except (OSError, ValueError, KeyError, TypeError) as exc:
        problems.add(
            "hotspots_file", f"not a readable GeoJSON FeatureCollection ({exc}) (got {str(path)!r})"
        )
        return
    for i, feature in enumerate(features):
        field_path = f"hotspots_file[{i}]"
        try:
            geometry = feature["geometry"]
            if geometry["type"] != "Point":
                raise ValueError(f"geometry is {geometry['type']}, not Point")
            lon, lat = (float(v) for v in geometry["coordinates"][:2])
            weight = float((feature.get("properties") or {}).get("weight", 1.0))
            if not weight > 0:
                raise ValueError(f"weight must be greater than 0 (got {weight:g})")
        except (KeyError, TypeError, ValueError, AttributeError) as exc:
            problems.add(field_path, f"not a Point feature with a weight property ({exc})")
            continue
        x, y = _wgs84_to_cell(origin, grid, lat, lon)
        yield field_path, Hotspot(x, y, weight), False


def _wgs84_to_cell(origin: Origin, grid: Grid, lat: float, lon: float) -> tuple[float, float]:
    xy = wgs84_to_cells(lat, lon, origin=origin, cell_m=grid.cell_m)
    return round(float(xy[0]), 9), round(float(xy[1]), 9)
