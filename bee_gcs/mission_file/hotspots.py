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
from bee_gcs.mission_file.schema import CELL_HOTSPOT, WGS84_HOTSPOT, build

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
        try:
            if "lat" in item or "lon" in item:
                w = WGS84_HOTSPOT.model_validate(item)
                x, y = _wgs84_to_cell(origin, grid, w.lat, w.lon)  # type: ignore[attr-defined]
                yield field_path, build(Hotspot, w, x=x, y=y), False
            else:
                yield field_path, build(Hotspot, CELL_HOTSPOT.model_validate(item)), True
        except ValidationError as exc:
            problems.add_validation(exc, (prefix, i))


def geojson_entries(path: Path, origin: Origin, grid: Grid, problems: Problems) -> Iterator[Entry]:
    """The Point features of a GeoJSON FeatureCollection, each with an optional weight."""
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


def checked_hotspots(entries: list[Entry], problems: Problems, in_grid: GridCheck) -> list[Hotspot]:
    """The entries inside the grid and not duplicated; a problem for each of the others."""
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
    return hotspots


def _wgs84_to_cell(origin: Origin, grid: Grid, lat: float, lon: float) -> tuple[float, float]:
    xy = wgs84_to_cells(lat, lon, origin=origin, cell_m=grid.cell_m)
    return round(float(xy[0]), 9), round(float(xy[1]), 9)
