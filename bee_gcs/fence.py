"""What each vehicle keeps to without us: the geofence, its landing spot, its return band.

Pure numpy over a validated Mission. The geofence is the search area (or the grid)
widened by `safety.geofence_margin_m` as one inclusion polygon, and each no-fly zone
as an exclusion polygon. Each vehicle lands on a spot of its own, at least
`safety.min_separation_m` from every other vehicle's, and comes home in an altitude
band of its own, the bands that far apart from the survey altitude up to
`safety.ceiling_m` (more vehicles than bands share them, in turn).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from bee_gcs.area import Area
from bee_gcs.geo import cell_to_wgs84
from bee_gcs.mission import Mission

FloatArray = NDArray[np.float64]
LatLon = tuple[float, float]
# Directions tried around a crowded launch point for a landing spot, per ring of spots.
_DIRECTIONS = 8
_RINGS = 20


@dataclass(frozen=True)
class Geofence:
    """The polygons a vehicle's geofence holds, as (lat_deg, lon_deg) vertices."""

    inclusion: tuple[LatLon, ...]
    exclusions: tuple[tuple[LatLon, ...], ...]


def geofence(mission: Mission) -> Geofence:
    """The search area's exterior widened by the margin, and its holes (the no-fly zones)."""
    area = mission.search_area
    if area is not None and area.fence:
        ring: tuple[tuple[float, float], ...] = area.fence
    else:
        m = mission.safety.geofence_margin_m / mission.grid.cell_m
        gx, gy = mission.grid.size_x - 1.0, mission.grid.size_y - 1.0
        ring = ((-m, -m), (gx + m, -m), (gx + m, gy + m), (-m, gy + m))
    holes = () if area is None else area.holes
    return Geofence(_wgs84(mission, ring), tuple(_wgs84(mission, h) for h in holes))


def _wgs84(mission: Mission, ring: tuple[tuple[float, float], ...]) -> tuple[LatLon, ...]:
    lat, lon = cell_to_wgs84(mission, np.asarray(ring, dtype=np.float64))
    return tuple((float(a), float(b)) for a, b in zip(lat, lon, strict=True))


def landing_spots(mission: Mission, launch_xy: FloatArray) -> FloatArray:
    """Each vehicle's landing spot in cells (n, 2), in index order: its launch point, or,
    if that is nearer than the separation to a spot already given, the first free spot
    on rings one separation apart around it, inside the area. Deterministic; a vehicle
    without a position (nan) gets none (nan)."""
    cell_m = mission.grid.cell_m
    sep = mission.safety.min_separation_m / cell_m
    area = Area.for_mission(mission)
    spots: list[FloatArray] = []
    taken: list[FloatArray] = []
    for launch in np.asarray(launch_xy, dtype=np.float64).reshape(-1, 2):
        if not np.isfinite(launch).all():
            spots.append(launch)  # no position: no spot (and nothing taken)
            continue
        spots.append(_free_spot(launch, taken, sep, area))
        taken.append(spots[-1])
    return np.asarray(spots, dtype=np.float64).reshape(-1, 2)


def _free_spot(launch: FloatArray, taken: list[FloatArray], sep: float, area: Area) -> FloatArray:
    def free(p: FloatArray) -> bool:
        return all(float(np.hypot(*(p - q))) >= sep * (1 - 1e-9) for q in taken)

    if sep <= 0.0 or free(launch):
        return launch
    for k in range(1, _RINGS + 1):
        for j in range(_DIRECTIONS * k):
            angle = 2.0 * math.pi * j / (_DIRECTIONS * k)
            p = launch + k * sep * np.array([math.cos(angle), math.sin(angle)])
            if free(p) and bool(area.contains(p)[0]):
                return np.asarray(p, dtype=np.float64)
    return launch  # a swarm too big for its area: the measured separation will say so


def return_bands(mission: Mission, count: int) -> tuple[float, ...]:
    """Each vehicle's return altitude above home (m), in index order: the survey altitude
    and up, one separation (at least 1 m) apart, the highest at least one separation
    below `safety.ceiling_m` (the geofence's), cycling when there are more vehicles."""
    step = max(mission.safety.min_separation_m, 1.0)
    low = mission.survey_altitude_m
    bands = max(1, int((mission.safety.ceiling_m - step - low) // step) + 1)
    return tuple(low + (i % bands) * step for i in range(count))
