"""What the page draws, as JSON-ready dicts: the mission once, then a frame per update.

Pure: built from the mission, coverage and vehicle snapshots the flight (or
replay) already keeps. Positions go out as WGS84 so any base map lines up.
"""

from __future__ import annotations

import base64
import math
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
        "vehicles": [_vehicle(v) for v in swarm.vehicles],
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


def _vehicle(v: VehicleSnapshot) -> Json:
    sp = v.setpoint
    return {
        "key": str(v.sysid),
        "sysid": v.sysid,
        "lat": _round(v.lat_deg, 7),
        "lon": _round(v.lon_deg, 7),
        "heading_deg": _round(v.heading_deg, 1),
        "rel_alt_m": _round(v.rel_alt_m, 1),
        "battery_pct": _round(v.battery_pct, 0),
        "mode": v.mode,
        "armed": v.armed,
        "role": v.role,
        "link_pct": _round(v.link_pct, 0),
        "link_age_s": _round(v.age_s, 1),
        "setpoint": None if sp is None else [_round(sp.lat_deg, 7), _round(sp.lon_deg, 7)],
        **sortie_fields(v),
    }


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
