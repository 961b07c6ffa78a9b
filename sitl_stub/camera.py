"""A simulated downward camera with a detection model (`sitl-stub --truth FILE`).

The truth is a GeoJSON file of Points (WGS84 `[lon, lat]`) with a `weight` property:
the true hotspots. While a vehicle flies (in the air, at least `MIN_ALT_M` up), its
footprint is the disc of `detect_radius_m` about its true horizontal position. A *pass*
over a hotspot starts when the hotspot enters the footprint and ends when it is more
than `EXIT_FACTOR` radii away. At the start of each pass the detector fires with
probability `p_detect` (drawn from the vehicle's own seeded generator); if it fires, the
camera component reports it with CAMERA_TRACKING_GEO_STATUS, `COPIES` times,
`COPY_SPACING_S` apart (identical copies, against radio loss). docs/STUB.md has the
message and its fields.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from sitl_stub.world import World

M = mavlink2
COMPID: int = M.MAV_COMP_ID_CAMERA  # 100: the camera is its own MAVLink component
MIN_ALT_M = 1.0
EXIT_FACTOR = 1.2  # hysteresis: a hovering vehicle at the edge makes one pass, not many
COPIES = 3
COPY_SPACING_S = 0.25
MAX_HOTSPOTS = 100_000


@dataclass(frozen=True)
class Hotspot:
    lat_deg: float
    lon_deg: float
    weight: float


@dataclass(frozen=True)
class CameraParams:
    hotspots: tuple[Hotspot, ...]
    detect_radius_m: float = 10.0
    p_detect: float = 1.0


class TruthError(ValueError):
    """A truth file that cannot be used; the message names the file and the feature."""


def load_truth(path: Path) -> tuple[Hotspot, ...]:
    """The true hotspots of a GeoJSON FeatureCollection of Points with `weight`."""
    try:
        doc = json.loads(path.read_text())
    except OSError as exc:
        raise TruthError(f"{path}: {exc.strerror or exc}") from None
    except (ValueError, UnicodeDecodeError) as exc:
        raise TruthError(f"{path}: not JSON ({exc})") from None
    features = doc.get("features") if isinstance(doc, dict) else None
    if not isinstance(features, list):
        raise TruthError(f"{path}: wants a GeoJSON FeatureCollection with `features`")
    if len(features) > MAX_HOTSPOTS:
        raise TruthError(f"{path}: {len(features)} features, at most {MAX_HOTSPOTS}")
    return tuple(_hotspot(path, k, f) for k, f in enumerate(features))


def _hotspot(path: Path, k: int, feature: object) -> Hotspot:
    where = f"{path}: features[{k}]"
    geometry = feature.get("geometry") if isinstance(feature, dict) else None
    if not isinstance(geometry, dict) or geometry.get("type") != "Point":
        raise TruthError(f"{where}.geometry: wants a Point")
    coords = geometry.get("coordinates")
    if not isinstance(coords, list) or len(coords) not in (2, 3):
        raise TruthError(f"{where}.geometry.coordinates: wants [lon, lat]")
    if not all(isinstance(c, int | float) and math.isfinite(c) for c in coords):
        raise TruthError(f"{where}.geometry.coordinates: wants numbers")
    lon, lat = float(coords[0]), float(coords[1])
    if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
        raise TruthError(f"{where}.geometry.coordinates: [{lon}, {lat}] is not [lon, lat]")
    props = feature.get("properties") if isinstance(feature, dict) else None
    weight = props.get("weight", 1.0) if isinstance(props, dict) else 1.0
    if not isinstance(weight, int | float) or not math.isfinite(weight) or weight < 0:
        raise TruthError(f"{where}.properties.weight: wants a number >= 0, got {weight!r}")
    return Hotspot(lat, lon, float(weight))


class Camera:
    """One vehicle's camera: its passes, its detector, and the reports it has to send."""

    def __init__(self, params: CameraParams, world: World, rng: np.random.Generator) -> None:
        self.params = params
        self.rng = rng
        ne = [world.to_ned(h.lat_deg, h.lon_deg) for h in params.hotspots]
        self.north_m = np.array([p[0] for p in ne], dtype=np.float64)
        self.east_m = np.array([p[1] for p in ne], dtype=np.float64)
        self.ground_amsl_m = world.home_alt_m
        self.in_pass = np.zeros(len(ne), dtype=np.bool_)
        self.passes = 0
        self.detections = 0
        self._due: list[tuple[float, int, float]] = []  # (send at, hotspot, slant range)
        self.next_heartbeat_s = 0.0

    def tick(self, pos_ned: list[float], flying: bool, now_s: float) -> None:
        """Start and end passes for the vehicle now at `pos_ned`; fire the detector."""
        n, e, d = pos_ned
        if not flying or -d < MIN_ALT_M or not len(self.in_pass):
            self.in_pass[:] = False
            return
        dist = np.hypot(self.north_m - n, self.east_m - e)
        radius = self.params.detect_radius_m
        entering = (dist <= radius) & ~self.in_pass
        self.in_pass = (self.in_pass & (dist <= EXIT_FACTOR * radius)) | entering
        for k in np.flatnonzero(entering).tolist():
            self.passes += 1
            if self.rng.random() < self.params.p_detect:
                self.detections += 1
                slant_m = math.hypot(float(dist[k]), d)
                self._due += [(now_s + c * COPY_SPACING_S, k, slant_m) for c in range(COPIES)]

    def due(self, now_s: float) -> list[mavlink2.MAVLink_message]:
        """The reports to send now (each copy once)."""
        ready = [item for item in self._due if item[0] <= now_s]
        if not ready:
            return []
        self._due = [item for item in self._due if item[0] > now_s]
        return [self._report(k, slant_m) for _, k, slant_m in ready]

    def _report(self, k: int, slant_m: float) -> mavlink2.MAVLink_message:
        h = self.params.hotspots[k]
        nan = math.nan
        return M.MAVLink_camera_tracking_geo_status_message(
            M.CAMERA_TRACKING_STATUS_FLAGS_ACTIVE,
            round(h.lat_deg * 1e7), round(h.lon_deg * 1e7), self.ground_amsl_m,
            0.0, nan,  # h_acc: the stub's camera places the hotspot exactly; v_acc unknown
            0.0, 0.0, 0.0, nan,  # a hotspot does not move
            slant_m, nan, nan,
            0,  # camera_device_id 0: a MAVLink camera with its own component id
        )  # fmt: skip

    def heartbeat(self) -> mavlink2.MAVLink_message:
        return M.MAVLink_heartbeat_message(
            M.MAV_TYPE_CAMERA, M.MAV_AUTOPILOT_INVALID, 0, 0, M.MAV_STATE_ACTIVE, 3
        )
