"""The report's data files: placements GeoJSON (RFC 7946), the tracks CSV, and their Track."""

from __future__ import annotations

import csv
import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from bee_gcs.coverage import BoolArray, CoverageState, FloatArray
from bee_gcs.geo import Framed, cell_to_wgs84
from bee_gcs.metrics import covered_hotspots


@dataclass(frozen=True)
class Track:
    """One vehicle's measured track: equal-length columns, one row per position sample."""

    vehicle_id: int
    t_s: FloatArray
    xy: FloatArray  # (m, 2) cells
    lat_deg: FloatArray
    lon_deg: FloatArray
    rel_alt_m: FloatArray
    surveying: BoolArray  # the sample counted for coverage (at survey altitude)

    def __len__(self) -> int:
        return int(self.t_s.shape[0])


def placements_geojson(
    coverage: CoverageState, frame: Framed, *, vehicle_ids: Sequence[int] | None = None
) -> dict[str, Any]:
    """One Point per covered hotspot, where the covering vehicle came closest to it;
    its `t_s` is on the mission clock (DESIGN.md), as `mission_time_to_cover_all_s`."""
    features = []
    order = covered_hotspots(coverage)
    if order.size:
        lat, lon = cell_to_wgs84(frame, coverage.closest_xy[order])
        h_lat, h_lon = cell_to_wgs84(frame, coverage.hotspots_xy[order])
    for j, k in enumerate(order):
        vehicle = int(coverage.covered_by[k])
        features.append(
            {
                "type": "Feature",
                "geometry": {
                    "type": "Point",
                    "coordinates": [round(float(lon[j]), 8), round(float(lat[j]), 8)],
                },
                "properties": {
                    "hotspot": int(k),
                    "weight": float(coverage.weights[k]),
                    "vehicle": vehicle_ids[vehicle] if vehicle_ids is not None else vehicle,
                    "t_s": round(float(coverage.covered_t_s[k]), 3),
                    "step": int(coverage.covered_step[k]),
                    "hotspot_lat": round(float(h_lat[j]), 8),
                    "hotspot_lon": round(float(h_lon[j]), 8),
                    "hotspot_xy": [float(v) for v in coverage.hotspots_xy[k]],
                },
            }
        )
    return {"type": "FeatureCollection", "features": features}


def write_placements(
    path: Path,
    coverage: CoverageState,
    frame: Framed,
    *,
    vehicle_ids: Sequence[int] | None = None,
) -> None:
    """Placements GeoJSON (RFC 7946: lon, lat)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    doc = placements_geojson(coverage, frame, vehicle_ids=vehicle_ids)
    path.write_text(json.dumps(doc, indent=2) + "\n", encoding="utf-8")


_CSV_COLUMNS = ("vehicle", "t_s", "lat_deg", "lon_deg", "rel_alt_m", "x", "y", "surveying")


def write_tracks_csv(path: Path, tracks: Sequence[Track]) -> None:
    """Every position sample of every vehicle, one row each, in mission time order per vehicle."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="", encoding="utf-8") as file:
        out = csv.writer(file)
        out.writerow(_CSV_COLUMNS)
        for track in tracks:
            for i in range(len(track)):
                out.writerow(
                    (
                        track.vehicle_id,
                        f"{track.t_s[i]:.3f}",
                        f"{track.lat_deg[i]:.7f}",
                        f"{track.lon_deg[i]:.7f}",
                        f"{track.rel_alt_m[i]:.2f}",
                        f"{track.xy[i, 0]:.3f}",
                        f"{track.xy[i, 1]:.3f}",
                        int(track.surveying[i]),
                    )
                )
