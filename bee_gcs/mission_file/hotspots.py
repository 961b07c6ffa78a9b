"""Hotspots from the mission file: inline cells or WGS84, or a GeoJSON file of Points."""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from bee_gcs.geo import Origin, wgs84_to_cells
from bee_gcs.mission import Grid, Hotspot
from bee_gcs.mission_file.document import describe
from bee_gcs.mission_file.problems import Problems
from bee_gcs.mission_file.schema import CELL_HOTSPOT, HOTSPOT_PROPERTIES, WGS84_HOTSPOT, build

# (axis, value) -> why it is outside the grid, or None
GridCheck = Callable[[int, float], str | None]

# (field path, hotspot, whether it was given in cells)
Entry = tuple[str, Hotspot, bool]


def grid_check(size_x: int, size_y: int) -> GridCheck:
    """Checks a coordinate against the grid's cells 0..size-1."""

    def check(axis: int, value: float) -> str | None:
        top = (size_x, size_y)[axis] - 1
        if not (math.isfinite(value) and 0 <= value <= top):
            return f"{value:g} is outside the grid (0..{top})"
        return None

    return check


def inline_entries(
    raw: tuple[Any, ...], prefix: str, origin: Origin, grid: Grid, problems: Problems
) -> Iterator[Entry]:
    """The hotspots of an inline list, each {x, y, weight} or {lat, lon, weight}."""
    for i, item in enumerate(raw):
        field_path = f"{prefix}[{i}]"
        if not isinstance(item, dict):
            problems.add(
                field_path,
                f"a hotspot is {{x, y, weight}} or {{lat, lon, weight}} (got {describe(item)})",
            )
            continue
        schema = WGS84_HOTSPOT if "lat" in item or "lon" in item else CELL_HOTSPOT
        try:
            if schema is WGS84_HOTSPOT:
                w = WGS84_HOTSPOT.model_validate(item)
                x, y = cell_of(origin, grid, w.lat, w.lon)  # type: ignore[attr-defined]
                yield field_path, build(Hotspot, w, x=x, y=y), False
            else:
                yield field_path, build(Hotspot, CELL_HOTSPOT.model_validate(item)), True
        except ValidationError as exc:
            problems.add_validation(exc, (prefix, i), schema=schema)


def geojson_entries(path: Path, origin: Origin, grid: Grid, problems: Problems) -> Iterator[Entry]:
    """The Point features of a GeoJSON FeatureCollection; weight, sigma_m, p_exists optional."""
    features: Any = None
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        why = str(exc)
    else:
        features = data.get("features") if isinstance(data, dict) else None
        why = "no features list"
    if not isinstance(features, list):
        problems.add(
            "hotspots_file", f"not a readable GeoJSON FeatureCollection ({why}) (got {str(path)!r})"
        )
        return
    known = HOTSPOT_PROPERTIES.model_fields
    for i, feature in enumerate(features):
        field_path = f"hotspots_file[{i}]"
        try:
            geometry = feature["geometry"]
            if geometry["type"] != "Point":
                problems.add(
                    field_path,
                    "not a Point feature with a weight property "
                    f"(geometry is {geometry['type']}, not Point)",
                )
                continue
            lon, lat = (float(v) for v in geometry["coordinates"][:2])
            properties = feature.get("properties") or {}
            given = {k: v for k, v in properties.items() if k in known}
        except (KeyError, TypeError, ValueError, AttributeError) as exc:
            problems.add(field_path, f"not a Point feature with a weight property ({exc})")
            continue
        try:
            values = HOTSPOT_PROPERTIES.model_validate(given)
        except ValidationError as exc:
            problems.add_validation(exc, ("hotspots_file", i))
            continue
        x, y = cell_of(origin, grid, lat, lon)
        yield field_path, build(Hotspot, values, x=x, y=y), False


def outside_grid(in_grid: GridCheck, x: float, y: float) -> str | None:
    """Why a point given in lat/lon lies outside the grid, or None."""
    for axis, value in enumerate((x, y)):
        why = in_grid(axis, value)
        if why:
            return f"its lat/lon lies at {'xy'[axis]} = " + why.replace(" is ", ", ")
    return None


def checked_hotspots(
    entries: list[Entry], problems: Problems, in_grid: GridCheck
) -> list[tuple[str, Hotspot]]:
    """The entries inside the grid and not duplicated; a problem for each of the others."""
    kept: list[tuple[str, Hotspot]] = []
    seen: dict[tuple[float, float], str] = {}
    for field_path, h, given_in_cells in entries:
        bad = False
        if given_in_cells:
            for axis, value in enumerate((h.x, h.y)):
                why = in_grid(axis, value)
                if why:
                    problems.add(f"{field_path}.{'xy'[axis]}", why)
                bad = bad or why is not None
        else:
            why = outside_grid(in_grid, h.x, h.y)
            if why:
                problems.add(field_path, why)
                bad = True
        key = (round(h.x, 6), round(h.y, 6))
        if key in seen:
            problems.add(field_path, f"duplicates {seen[key]} (got x={h.x:g}, y={h.y:g})")
            bad = True
        seen.setdefault(key, field_path)
        if not bad:
            kept.append((field_path, h))
    return kept


def cell_of(origin: Origin, grid: Grid, lat: float, lon: float) -> tuple[float, float]:
    """The cell of a lat/lon, rounded to 1e-9 cells so that the same point reads the same."""
    xy = wgs84_to_cells(lat, lon, origin=origin, cell_m=grid.cell_m)
    return round(float(xy[0]), 9), round(float(xy[1]), 9)
