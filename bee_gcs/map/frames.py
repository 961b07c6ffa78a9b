"""What the page draws, as JSON-ready dicts: the mission once, then a frame per update.

Pure: built from the mission, coverage and vehicle snapshots the flight (or
replay) already keeps. Positions go out as WGS84 so any base map lines up.
"""

from __future__ import annotations

import base64
import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from bee_gcs.coverage import CoverageState
from bee_gcs.found import FoundState
from bee_gcs.geo import cell_to_wgs84
from bee_gcs.metrics import search_tally
from bee_gcs.mission import Mission
from bee_gcs.mqtt.payloads import SwarmSnapshot, VehicleSnapshot, sortie_fields

Json = dict[str, Any]
_MAX_HEAT_SIDE = 128  # heat layers are downsampled to at most this many cells a side
_MAX_GRID_LINES = 50  # per axis; a 1,000-cell grid draws every 20th line
_POSITION_DEG = 1e-7  # a vehicle's position unit: what MAVLink carries (1.1 cm)
_SETPOINT_DEG = 1e-6  # a setpoint's, from its vehicle: 11 cm, under a pixel at any zoom
# Parts of a frame that change far less often than the vehicles: the live server sends each
# to a page only when it differs from what that page last got (bee_gcs.map.feed).
LAYERS = ("hotspots", "detections", "drops", "heat", "posterior")
HEAT_LAYERS = ("heat", "posterior")  # of those, the ones that change a little every frame


def mission_doc(mission: Mission) -> Json:
    """The static part of the page: grid, start, estimates and search area, in WGS84."""
    sx, sy = mission.grid.size_x, mission.grid.size_y
    corners = _latlon(mission, [[0, 0], [sx, 0], [sx, sy], [0, sy]])
    lines = [_latlon(mission, [[x, 0], [x, sy]]) for x in _ticks(sx)] + [
        _latlon(mission, [[0, y], [sx, y]]) for y in _ticks(sy)
    ]
    doc: Json = {
        "name": mission.name,
        "grid": {"size_x": sx, "size_y": sy, "cell_m": mission.grid.cell_m},
        "corners": corners,
        "lines": lines,
        "start": _latlon(mission, [mission.start])[0],
        "cover_radius_m": mission.cover_radius * mission.grid.cell_m,
        "estimates": [
            {
                "index": i,
                "lat": ll[0],
                "lon": ll[1],
                "weight": h.weight,
                "sigma_m": float(getattr(h, "sigma_m", 0.0)),
                "p_exists": float(getattr(h, "p_exists", 1.0)),
            }
            for i, (h, ll) in enumerate(
                zip(
                    mission.hotspots,
                    _latlon(mission, [[h.x, h.y] for h in mission.hotspots]),
                    strict=True,
                )
            )
        ],
        "search_area": _search_area(mission),
    }
    if mission.vehicles.payload is not None:
        doc["payload"] = {"sensors": mission.vehicles.payload.sensors}
    return doc


def frame(
    mission: Mission,
    swarm: SwarmSnapshot,
    *,
    coverage: CoverageState | None,
    found: FoundState | None = None,
    heat: bool = True,
) -> Json:
    """One update: vehicles, hotspots as they stand, detections, coverage and posterior layers.

    `found` (a truth is known) lets a searching frame count true hotspots; `heat=False`
    leaves the layers out (a replay timeline carries them in some frames only).
    """
    doc: Json = {
        "t_s": round(swarm.t_s, 2),
        "phase": swarm.phase,
        "vehicles": vehicle_columns(swarm.vehicles),
    }
    if coverage is None:
        return doc
    hotspots = _latlon(mission, coverage.hotspots_xy)
    doc["hotspots"] = [
        {"lat": ll[0], "lon": ll[1], "weight": float(w), "covered": bool(c)}
        for ll, w, c in zip(hotspots, coverage.weights, coverage.covered, strict=True)
    ]
    search = coverage.search
    doc["coverage"] = (
        {"covered": coverage.n_covered, "total": coverage.n_hotspots}
        if search is None
        else _tally(coverage, found)
    )
    if search is not None:
        # The stopping rule's measure: the survey ends once it is below 1 - confidence.
        doc["coverage"]["residual_p"] = float(f"{search.residual_p:.4g}")
    doc["detections"] = [] if search is None else _latlon(mission, search.detections_xy)
    if coverage.release_only:
        # With a payload a covered row is a sensor released: its point is the drop's.
        rows = np.flatnonzero(coverage.covered)
        doc["drops"] = [
            {"row": int(k), "vehicle": int(coverage.covered_by[k]), "lat": ll[0], "lon": ll[1]}
            for k, ll in zip(rows, _latlon(mission, coverage.closest_xy[rows]), strict=True)
        ]
    if heat:
        doc["heat"] = heat_layer(coverage.visits)
        if search is not None:
            doc["posterior"] = heat_layer(search.posterior_grid())
    return doc


def _tally(coverage: CoverageState, found: FoundState | None) -> Json:
    """A search counted as fly's closing line counts it: never estimates plus detections."""
    tally = search_tally(coverage, found)
    return {
        "estimates": tally.estimates,
        "estimates_resolved": tally.estimates - tally.remaining,
        "detections": tally.detections,
        "detections_placed": tally.detections_placed,
        "n_true": tally.n_true,
        "found": tally.found,
        "placed": tally.placed,
        "text": tally.phrase(),
    }


def heat_layer(grid: NDArray[Any], *, scale_max: float | None = None) -> Json:
    """A (size_y, size_x) grid as base64 bytes 0..255, block-max downsampled, row 0 south."""
    values = np.asarray(grid, dtype=np.float64)
    ny, nx = values.shape
    by, bx = math.ceil(ny / _MAX_HEAT_SIDE), math.ceil(nx / _MAX_HEAT_SIDE)
    if by > 1 or bx > 1:
        padded = np.zeros((math.ceil(ny / by) * by, math.ceil(nx / bx) * bx))
        padded[:ny, :nx] = values
        values = padded.reshape(padded.shape[0] // by, by, padded.shape[1] // bx, bx).max(
            axis=(1, 3)
        )
    top = float(values.max()) if scale_max is None else scale_max
    scaled = np.zeros(values.shape) if top <= 0 else np.clip(values / top, 0.0, 1.0) * 255.0
    return {
        "width": int(values.shape[1]),
        "height": int(values.shape[0]),
        "max": top,
        "data": base64.b64encode(np.rint(scaled).astype(np.uint8).tobytes()).decode("ascii"),
    }


def vehicle_columns(vehicles: Sequence[VehicleSnapshot]) -> Json:
    """The vehicles as columns, one entry per vehicle, each rounded to what the page shows.

    Positions are integers of 1e-7 degree from `origin` (the frame's south-west-most
    vehicle), setpoints of 1e-6 degree from their vehicle; `state` indexes `states`, the
    few distinct [mode, armed, role]; the link's age is in tenths of a second; a missing
    value is null. About 55 bytes a vehicle
    (250 as objects).
    """
    at = [_point(v.lat_deg, v.lon_deg) for v in vehicles]
    placed = [p for p in at if p is not None]
    origin = [round(min(p[k] for p in placed), 7) if placed else 0.0 for k in (0, 1)]
    states: dict[tuple[str, bool, str], int] = {}
    columns: dict[str, list[Any]] = {name: [] for name in _COLUMNS}
    for v, here in zip(vehicles, at, strict=True):
        aim = None if v.setpoint is None else _point(v.setpoint.lat_deg, v.setpoint.lon_deg)
        ahead = None if here is None or aim is None else (aim[0] - here[0], aim[1] - here[1])
        row = (
            v.sysid,
            None if here is None else _units(here[0] - origin[0], _POSITION_DEG),
            None if here is None else _units(here[1] - origin[1], _POSITION_DEG),
            _int(v.heading_deg),
            _round(v.rel_alt_m, 1),
            _int(v.battery_pct),
            states.setdefault((v.mode, v.armed, v.role), len(states)),
            _int(v.link_pct),
            _int(None if v.age_s is None else v.age_s * 10.0),
            None if ahead is None else _units(ahead[0], _SETPOINT_DEG),
            None if ahead is None else _units(ahead[1], _SETPOINT_DEG),
        )
        for name, value in zip(_COLUMNS, row, strict=True):
            columns[name].append(value)
    doc: Json = {"origin": origin, "states": [list(k) for k in states], **columns}
    if any(sortie_fields(v) for v in vehicles):
        # A job of sorties: its three fields, as on MQTT; null for a vehicle without them.
        for key in ("sensors_left", "sortie", "awaiting_reload"):
            doc[key] = [_json_int(sortie_fields(v).get(key)) for v in vehicles]
    return doc


_COLUMNS = (
    "sysid",
    "lat",
    "lon",
    "heading_deg",
    "rel_alt_m",
    "battery_pct",
    "state",
    "link_pct",
    "link_age_ds",
    "setpoint_dlat",
    "setpoint_dlon",
)


def _units(value_deg: float, unit_deg: float) -> int:
    return round(value_deg / unit_deg)


def _point(lat_deg: float | None, lon_deg: float | None) -> tuple[float, float] | None:
    if lat_deg is None or lon_deg is None or not math.isfinite(lat_deg + lon_deg):
        return None
    return (lat_deg, lon_deg)


def _int(value: float | None) -> int | None:
    return round(value) if value is not None and math.isfinite(value) else None


def _json_int(value: int | bool | None) -> int | None:
    return None if value is None else int(value)


def _latlon(mission: Mission, xy: Any) -> list[list[float]]:
    cells = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    if cells.shape[0] == 0:
        return []
    lat, lon = cell_to_wgs84(mission, cells)
    return [[round(float(a), 7), round(float(b), 7)] for a, b in zip(lat, lon, strict=True)]


def _ticks(size: int) -> range:
    return range(0, size + 1, max(1, math.ceil(size / _MAX_GRID_LINES)))


def _search_area(mission: Mission) -> Json | None:
    area = getattr(mission, "search_area", None)
    if area is None:
        return None
    return {
        "exterior": _latlon(mission, area.exterior),
        "holes": [_latlon(mission, hole) for hole in area.holes],
    }


def _round(value: float | None, digits: int) -> float | None:
    if value is None or not math.isfinite(value):
        return None
    return round(float(value), digits)
