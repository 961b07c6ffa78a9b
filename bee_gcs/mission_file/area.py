"""`search_area`: a polygon given inline or in a GeoJSON or KML file, minus no-fly zones.

shapely checks the geometry (a ring that crosses itself, a hole outside its
polygon, no-fly zones that cut the area in pieces) and answers whether the
start and the hotspot estimates lie inside; fastkml reads KML. The Mission
gets plain open rings in cells (mission.SearchArea): nothing past the loader
imports either library.
"""

from __future__ import annotations

import json
import logging
import re
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any
from xml.etree import ElementTree

import numpy as np
import shapely
from shapely.geometry import Point, Polygon
from shapely.geometry.polygon import orient

from bee_gcs.errors import Problem
from bee_gcs.geo import Origin, cells_to_wgs84, wgs84_to_cells
from bee_gcs.mission import Grid, SearchArea
from bee_gcs.mission_file.hotspots import GridCheck, outside_grid
from bee_gcs.mission_file.problems import Problems
from bee_gcs.mission_file.schema import AreaFile

FILE_FIELD = "search_area.file"
_SUFFIXES = (".geojson", ".json", ".kml")
_KML_ROOT = "{http://www.opengis.net/kml/2.2}kml"

# shapely's reasons (GEOS's words) as the operator reads them
_REASONS = {
    "Self-intersection": "crosses itself",
    "Ring Self-intersection": "crosses itself",
    "Hole lies outside shell": "has a hole outside it",
    "Nested holes": "has a hole inside another hole",
    "Interior is disconnected": "is cut in pieces by its holes",
    "Too few points in geometry component": "has too few distinct vertices",
    "Duplicate Rings": "has one ring twice",
}
_REASON = re.compile(r"^(?P<what>.*?)\[(?P<x>\S+) (?P<y>\S+)\]$")


@dataclass(frozen=True)
class _Ring:
    """One ring as the file gave it, in lat/lon, and how to name it in a problem."""

    field: str
    label: str  # '' when the field path says it all (inline rings)
    lat_lon: tuple[tuple[float, float], ...]
    inline: bool


@dataclass(frozen=True)
class CheckedArea:
    """The search area for the Mission, and its shape in cells for the loader's checks."""

    value: SearchArea
    shape: Polygon

    def fenced(self, margin_cells: float) -> SearchArea:
        """The area with its geofence: the exterior widened by `margin_cells` (mitred
        corners, so a square stays a square of four vertices)."""
        widened = Polygon(self.shape.exterior).buffer(margin_cells, join_style="mitre")
        return replace(self.value, fence=_open_ring(orient(widened).exterior.coords))

    def why_not_inside(self, x: float, y: float) -> str | None:
        """Why cell (x, y) is not in the area (boundary included), or None."""
        point = Point(x, y)
        if self.shape.covers(point):
            return None
        if Polygon(self.shape.exterior).covers(point):
            return "lies in a no-fly zone of the search area"
        return "lies outside the search area"


def checked_area(
    form: AreaFile | None,
    mission_path: Path,
    shown: str,
    origin: Origin,
    grid: Grid,
    in_grid: GridCheck,
    problems: Problems,
) -> CheckedArea | None:
    """The search area, or None without one or with a problem (added to `problems`)."""
    if form is None:
        return None
    if (form.polygon is None) == (form.file is None):
        problems.add("search_area", "give exactly one of search_area.polygon or search_area.file")
        return None
    if form.polygon is not None:
        rings: list[_Ring] | None = [_Ring("search_area.polygon", "", form.polygon, True)]
    else:
        file_shown = str(Path(shown).parent / form.file) if form.file else ""
        rings = _file_rings(mission_path.parent / str(form.file), file_shown, problems)
    if rings is None:
        return None
    no_fly = [_Ring(f"search_area.no_fly[{i}]", "", r, True) for i, r in enumerate(form.no_fly)]
    cells = [_cells(r, origin, grid, in_grid, problems) for r in (*rings, *no_fly)]
    bad = any(c is None for c in cells)
    shell_rings = [c for c in cells[: len(rings)] if c is not None]
    if len(shell_rings) == len(rings):
        bad |= _invalid(
            Polygon(shell_rings[0], holes=shell_rings[1:]), rings[0], origin, grid, problems
        )
    zones = []
    for ring_cells, ring in zip(cells[len(rings) :], no_fly, strict=True):
        if ring_cells is not None:
            zones.append(Polygon(ring_cells))
            bad |= _invalid(zones[-1], ring, origin, grid, problems)
    if bad:
        return None
    shell = Polygon(shell_rings[0], holes=shell_rings[1:])
    area = shell.difference(shapely.union_all(zones)) if zones else shell
    if area.is_empty:
        problems.add("search_area.no_fly", "the no-fly zones cover the whole search area")
        return None
    if not isinstance(area, Polygon):
        pieces = len(getattr(area, "geoms", ()))
        problems.add(
            "search_area.no_fly",
            f"the no-fly zones cut the search area into {pieces} pieces; it must stay one piece",
        )
        return None
    area = orient(area)
    value = SearchArea(
        exterior=_open_ring(area.exterior.coords),
        holes=tuple(_open_ring(r.coords) for r in area.interiors),
    )
    return CheckedArea(value, area)


def _open_ring(coords: Any) -> tuple[tuple[float, float], ...]:
    points = [(round(float(x), 9), round(float(y), 9)) for x, y, *_ in coords]
    return tuple(points[:-1] if len(points) > 1 and points[0] == points[-1] else points)


def _where(ring: _Ring, vertex: int | None = None) -> tuple[str, str]:
    """(field path, message prefix) for a problem with `ring` or one of its vertices."""
    if ring.inline:
        return (ring.field if vertex is None else f"{ring.field}[{vertex}]"), ""
    return ring.field, ring.label + ("" if vertex is None else f" vertex {vertex + 1}") + ": "


def _cells(
    ring: _Ring, origin: Origin, grid: Grid, in_grid: GridCheck, problems: Problems
) -> list[tuple[float, float]] | None:
    """The ring's vertices in cells, or None if it has too few or some lie outside the grid."""
    points = list(ring.lat_lon)
    if len(points) > 1 and points[0] == points[-1]:
        points.pop()
    if len(set(points)) < 3:
        field_path, prefix = _where(ring)
        problems.add(field_path, f"{prefix}a polygon needs at least 3 vertices (got {len(points)})")
        return None
    lat_lon = np.array(points, dtype=np.float64)
    xy = wgs84_to_cells(lat_lon[:, 0], lat_lon[:, 1], origin=origin, cell_m=grid.cell_m)
    outside = [(j, why) for j, (x, y) in enumerate(xy) if (why := outside_grid(in_grid, x, y))]
    if outside:
        j, why = outside[0]
        field_path, prefix = _where(ring, j)
        more = f" ({len(outside) - 1} more vertices outside too)" if len(outside) > 1 else ""
        problems.add(field_path, f"{prefix}{why}{more}")
        return None
    return [(float(x), float(y)) for x, y in xy]


def _invalid(polygon: Polygon, ring: _Ring, origin: Origin, grid: Grid, problems: Problems) -> bool:
    """Add a problem and say True when the polygon is not simple or encloses nothing."""
    field_path, prefix = _where(ring)
    if polygon.is_valid:
        if polygon.area > 0:
            return False
        problems.add(field_path, f"{prefix}the polygon encloses no area")
        return True
    reason = shapely.is_valid_reason(polygon)
    match = _REASON.match(reason)
    if match is None:
        problems.add(field_path, f"{prefix}not a simple polygon ({reason})")
        return True
    what = _REASONS.get(match["what"], match["what"].lower())
    lat, lon = cells_to_wgs84(
        [float(match["x"]), float(match["y"])], origin=origin, cell_m=grid.cell_m
    )
    problems.add(
        field_path,
        f"{prefix}the polygon {what} near lat {float(lat):.6f}, lon {float(lon):.6f}",
    )
    return True


def _file_rings(path: Path, shown: str, problems: Problems) -> list[_Ring] | None:
    """The outer ring and the holes of the one polygon in a GeoJSON or KML file."""
    if path.suffix.lower() not in _SUFFIXES:
        problems.add(FILE_FIELD, f"not a .geojson, .json or .kml file (got {shown!r})")
        return None
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        problems.add(FILE_FIELD, f"cannot read {shown!r} ({exc.strerror or exc})")
        return None
    except UnicodeDecodeError as exc:
        problems.add(FILE_FIELD, f"cannot read {shown!r} (not UTF-8 text: {exc.reason})")
        return None
    if path.suffix.lower() == ".kml":
        geometry = _kml_geometry(path, text, shown, problems)
    else:
        geometry = _geojson_geometry(text, shown, problems)
    if geometry is None:
        return None
    try:
        polygons = _polygons(geometry)
    except (KeyError, TypeError, AttributeError, IndexError) as exc:
        problems.add(FILE_FIELD, f"{shown}: not a GeoJSON object ({exc!r})")
        return None
    if len(polygons) != 1:
        problems.add(
            FILE_FIELD,
            f"{shown}: holds {len(polygons) or 'no'} polygon{'s' if len(polygons) != 1 else ''}; "
            "a search area is one polygon (no-fly zones are its holes or search_area.no_fly)",
        )
        return None
    if not polygons[0]:
        problems.add(FILE_FIELD, f"{shown}: its polygon has no rings")
        return None
    rings: list[_Ring] = []
    for i, coordinates in enumerate(polygons[0]):
        label = f"{shown}, outer ring" if i == 0 else f"{shown}, hole {i}"
        lat_lon = _lat_lon(coordinates)
        if isinstance(lat_lon, str):
            problems.add(FILE_FIELD, f"{label}: {lat_lon}")
            return None
        rings.append(_Ring(FILE_FIELD, label, lat_lon, False))
    return rings


def _lat_lon(coordinates: Any) -> tuple[tuple[float, float], ...] | str:
    """A GeoJSON ring ([lon, lat(, alt)] positions) as (lat, lon), or why it is not one."""
    out: list[tuple[float, float]] = []
    try:
        for j, position in enumerate(coordinates):
            lon, lat = float(position[0]), float(position[1])
            if not (-90 <= lat <= 90 and -180 <= lon <= 180):
                return f"vertex {j + 1} [{lon:g}, {lat:g}] is not a WGS84 [lon, lat]"
            out.append((lat, lon))
    except (TypeError, ValueError, IndexError) as exc:
        return f"coordinates are not [lon, lat] numbers ({exc})"
    return tuple(out)


def _polygons(obj: Any) -> list[Any]:
    """The rings of every polygon in a GeoJSON object (or __geo_interface__ mapping)."""
    kind = obj["type"]
    if kind == "FeatureCollection":
        return [p for feature in obj["features"] for p in _polygons(feature)]
    if kind == "Feature":
        return _polygons(obj["geometry"]) if obj.get("geometry") else []
    if kind == "GeometryCollection":
        return [p for g in obj["geometries"] for p in _polygons(g)]
    if kind == "Polygon":
        return [obj["coordinates"]]
    if kind == "MultiPolygon":
        return list(obj["coordinates"])
    return []


def _geojson_geometry(text: str, shown: str, problems: Problems) -> Any:
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        problems.found.append(
            Problem(shown, exc.lineno, exc.colno, FILE_FIELD, f"not valid JSON: {exc.msg}")
        )
        return None


def _kml_geometry(path: Path, text: str, shown: str, problems: Problems) -> Any:
    """The KML's placemark geometries as one GeoJSON GeometryCollection."""
    try:
        root = ElementTree.fromstring(text)  # strict XML first: its errors carry the line
    except ElementTree.ParseError as exc:
        line, column = exc.position
        reason = str(exc).split(":")[0]
        problems.found.append(
            Problem(shown, line, column + 1, FILE_FIELD, f"not valid XML: {reason}")
        )
        return None
    if root.tag != _KML_ROOT:
        why = "<kml> has no xmlns" if root.tag == "kml" else f"its root is <{root.tag}>"
        problems.add(FILE_FIELD, f"{shown}: not a KML 2.2 document ({why})")
        return None
    from fastkml import kml  # only for KML files: it takes a while to import
    from fastkml.exceptions import FastKMLError

    # fastkml also logs what it raises; the problem line says it once.
    quiet = logging.getLogger("fastkml")
    level = quiet.level
    quiet.setLevel(logging.CRITICAL)
    try:
        document = kml.KML.parse(path, validate=False)
    except (FastKMLError, ValueError) as exc:
        problems.add(FILE_FIELD, f"{shown}: not a KML document ({exc})")
        return None
    finally:
        quiet.setLevel(level)
    geometries = []
    pending = list(document.features)
    while pending:
        feature = pending.pop(0)
        pending.extend(getattr(feature, "features", None) or [])
        geometry = getattr(feature, "geometry", None)
        if geometry is not None:
            geometries.append(geometry.__geo_interface__)
    return {"type": "GeometryCollection", "geometries": geometries}
