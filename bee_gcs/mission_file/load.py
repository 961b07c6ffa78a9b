"""`load_mission(path) -> Mission`: read, validate, and report every problem at once."""

from __future__ import annotations

import math
import re
from pathlib import Path
from types import MappingProxyType
from typing import Any

from bee_gcs.errors import MissionError
from bee_gcs.geo import Origin
from bee_gcs.mission import (
    MAX_VEHICLES_PER_CONNECTION,
    Battery,
    Grid,
    Hotspot,
    Mission,
    too_many_vehicles,
)
from bee_gcs.mission_file.area import CheckedArea, checked_area
from bee_gcs.mission_file.document import Document, read_document
from bee_gcs.mission_file.hotspots import (
    GridCheck,
    checked_hotspots,
    geojson_entries,
    grid_check,
    inline_entries,
)
from bee_gcs.mission_file.problems import Problems, validated
from bee_gcs.mission_file.schema import MISSION_FILE, build
from bee_gcs.mission_file.sizes import too_big

_URL = re.compile(r"^(udpin|udpout|udp|tcp|tcpin):[^:/\s]+:\d{1,5}$|^serial:[^:\s]+(:\d+)?$")
_MQTT_URL = re.compile(r"^mqtts?://([^@/\s]+@)?[^:/\s]+(:\d{1,5})?(/[^\s]*)?$")


def load_mission(path: str | Path) -> Mission:
    """Read and validate a mission file; every problem at once in one MissionError."""
    p = Path(path)
    shown = str(path)
    raw, doc = read_document(p, shown)
    model, problems = validated(raw, doc, shown, MISSION_FILE, "mission")
    if model is None:
        if isinstance(raw, dict) and isinstance(raw.get("hotspots"), tuple):
            # Report the hotspots' own problems too, so one run shows them all.
            list(inline_entries(raw["hotspots"], "hotspots", Origin(), Grid(2, 2), problems))
        raise MissionError(problems.in_order())
    mission = _checked(model, p, shown, doc, problems)
    if problems.found or mission is None:
        raise MissionError(problems.in_order())
    return mission


def _checked(m: Any, p: Path, shown: str, doc: Document, problems: Problems) -> Mission | None:
    """The Mission, after the checks that span fields; None if any failed."""
    grid: Grid = build(Grid, m.grid)
    origin: Origin = build(Origin, m.origin)
    for i, n in enumerate(m.grid.size):
        if n < 2:
            problems.add(f"grid.size[{i}]", f"a grid needs at least 2 cells a side (got {n})")
    in_grid = grid_check(grid.size_x, grid.size_y)
    start_ok = True
    for i, v in enumerate(m.start):
        why = in_grid(i, v)
        if why:
            problems.add(f"start[{i}]", why)
            start_ok = False
    hotspots = _hotspots(m, p, origin, grid, problems, in_grid)
    area = checked_area(m.search_area, p, shown, origin, grid, in_grid, problems)
    if area is not None:
        _check_inside(area, m.start if start_ok else None, hotspots, problems)
    _check_links(m, problems)
    _check_sorties(m, grid, m.start if start_ok else None, hotspots, problems)
    hotspots_field = "hotspots" if m.hotspots is not None else "hotspots_file"
    oversized = too_big(
        grid.size_x, grid.size_y, m.vehicles.count, len(hotspots), hotspots_field=hotspots_field
    )
    if oversized:
        problems.add(*oversized)
    if problems.found:
        return None
    mission: Mission = build(
        Mission,
        m,
        path=shown,
        hotspots=tuple(h for _, h in hotspots),
        search_area=(
            None if area is None else area.fenced(m.safety.geofence_margin_m / grid.cell_m)
        ),
        locations=MappingProxyType(dict(doc.locations)),
    )
    return mission


def _hotspots(
    m: Any, p: Path, origin: Origin, grid: Grid, problems: Problems, in_grid: GridCheck
) -> list[tuple[str, Hotspot]]:
    """The valid hotspots with their field paths."""
    if (m.hotspots is None) == (m.hotspots_file is None):
        problems.add("hotspots", "give exactly one of hotspots or hotspots_file")
        return []
    if m.hotspots is not None:
        entries = list(inline_entries(m.hotspots, "hotspots", origin, grid, problems))
    else:
        entries = list(geojson_entries(p.parent / m.hotspots_file, origin, grid, problems))
    hotspots = checked_hotspots(entries, problems, in_grid)
    if not entries and not problems.found and m.search.unlisted_expected <= 0.0:
        # With hotspots expected that nobody listed, an empty list is a pure search of the area.
        problems.add(
            "hotspots",
            "a mission needs at least one hotspot, or search.unlisted_expected > 0 (got none)",
        )
    return hotspots


def _check_inside(
    area: CheckedArea,
    start: tuple[float, float] | None,
    hotspots: list[tuple[str, Hotspot]],
    problems: Problems,
) -> None:
    """The start and every hotspot estimate lie in the search area."""
    if start is not None:
        why = area.why_not_inside(*start)
        if why:
            problems.add("start", f"({start[0]:g}, {start[1]:g}) {why}")
    for field_path, h in hotspots:
        why = area.why_not_inside(h.x, h.y)
        if why:
            problems.add(field_path, f"{why} (x={h.x:g}, y={h.y:g})")


def _check_sorties(
    m: Any,
    grid: Grid,
    start: tuple[float, float] | None,
    hotspots: list[tuple[str, Hotspot]],
    problems: Problems,
) -> None:
    """The payload's release fits its keys, and every hotspot is within a sortie's reach."""
    payload, battery = m.vehicles.payload, m.vehicles.battery
    if payload is not None:
        if payload.release == "servo" and payload.servo is None:
            problems.add(
                "vehicles.payload.servo", "release: servo needs servo: {channel, pwm} (got none)"
            )
        if payload.release == "gripper" and payload.servo is not None:
            problems.add("vehicles.payload.servo", "servo is for release: servo (got gripper)")
        if payload.drop_altitude_m > m.survey_altitude_m:
            problems.add(
                "vehicles.payload.drop_altitude_m",
                f"must be at most survey_altitude_m ({m.survey_altitude_m:g})"
                f" (got {payload.drop_altitude_m:g})",
            )
    if battery is None or start is None:
        return
    usable_s = build(Battery, battery).usable_s
    dwell_s = payload.dwell_s if payload is not None else 0.0
    speed = m.cruise_speed_mps
    reach_m = max(usable_s - dwell_s, 0.0) * speed / 2.0
    for field_path, h in hotspots:
        away_m = math.hypot(h.x - start[0], h.y - start[1]) * grid.cell_m
        if away_m > reach_m:
            problems.add(
                field_path,
                f"{away_m:,.0f} m from the launch point, out of a sortie's reach: out and back"
                f" at {speed:g} m/s with the {dwell_s:g} s dwell takes"
                f" {2.0 * away_m / speed + dwell_s:,.0f} s, more than the {usable_s:,.0f} s of"
                f" vehicles.battery (endurance {battery.endurance_s:g} s less the"
                f" {battery.reserve:.0%} reserve), which reach {reach_m:,.0f} m",
            )


def _check_links(m: Any, problems: Problems) -> None:
    """Connection URLs, sysids, battery thresholds and the MQTT URL."""
    for i, url in enumerate(m.vehicles.connect):
        if not _URL.match(url):
            problems.add(
                f"vehicles.connect[{i}]",
                "not a connection URL like udpin:0.0.0.0:14550, udpout:HOST:PORT, "
                f"tcp:HOST:PORT or serial:DEVICE:BAUD (got {url!r})",
            )
    connections = len(m.vehicles.connect)
    if m.vehicles.count > MAX_VEHICLES_PER_CONNECTION * connections:
        problems.add("vehicles.count", too_many_vehicles(m.vehicles.count, connections))
    if m.vehicles.sysids is not None:
        ids = list(m.vehicles.sysids)
        if len(ids) != m.vehicles.count:
            problems.add(
                "vehicles.sysids",
                f"lists {len(ids)} sysids for {m.vehicles.count} vehicles (got {ids})",
            )
        for i, s in enumerate(ids):
            if not 1 <= s <= 254:
                problems.add(f"vehicles.sysids[{i}]", f"a sysid is 1..254 (got {s})")
            elif s == m.link.gcs_sysid:
                problems.add(
                    f"vehicles.sysids[{i}]",
                    f"is the ground station's own, link.gcs_sysid (got {s})",
                )
        if len(set(ids)) != len(ids):
            problems.add("vehicles.sysids", f"sysids must differ (got {ids})")
    if m.safety.reserve_battery_pct >= m.safety.min_battery_pct:
        problems.add(
            "safety.reserve_battery_pct",
            f"must be below safety.min_battery_pct ({m.safety.min_battery_pct:g}) "
            f"(got {m.safety.reserve_battery_pct:g})",
        )
    lowest_ceiling_m = m.survey_altitude_m + max(m.safety.min_separation_m, 1.0)
    if m.safety.ceiling_m < lowest_ceiling_m:
        problems.add(
            "safety.ceiling_m",
            f"must be at least one separation above survey_altitude_m "
            f"({lowest_ceiling_m:g} m; got {m.safety.ceiling_m:g})",
        )
    if m.mqtt.url is not None and not _MQTT_URL.match(m.mqtt.url):
        problems.add(
            "mqtt.url",
            f"not an MQTT URL like mqtt://[user:pass@]host:port/prefix (got {m.mqtt.url!r})",
        )
