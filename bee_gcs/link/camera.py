"""Camera reports: a vehicle's camera component's geo-located detections.

A camera or companion computer speaks MAVLink as a component of its vehicle
(the vehicle's sysid, compid 100..105, `MAV_COMP_ID_CAMERA`..`CAMERA6`) and
reports each detection as CAMERA_TRACKING_GEO_STATUS. Radios lose packets,
so senders repeat a report (the stub: 3 copies 0.25 s apart); here the same
vehicle reporting a position within `SAME_M` metres within `SAME_S` mission
seconds is one detection. What remains waits in one bounded queue per flight
(the router's) until the flight takes it; past `QUEUE_MAX` the oldest is
dropped and counted, so a chattering camera cannot grow the GCS's memory.
"""

from __future__ import annotations

import logging
import math
from collections import deque
from collections.abc import Mapping
from dataclasses import dataclass, replace

log = logging.getLogger(__name__)

CAMERA_COMPIDS = range(100, 106)  # MAV_COMP_ID_CAMERA .. MAV_COMP_ID_CAMERA6
SAME_M = 1.0
SAME_S = 2.0  # mission seconds
QUEUE_MAX = 1024
_EARTH_M_PER_DEG = 111_320.0


@dataclass(frozen=True, slots=True)
class CameraDetection:
    """One detection on the ground, as a vehicle's camera reported it."""

    vehicle_id: int  # the router's id of the vehicle whose camera saw it
    compid: int
    lat_deg: float
    lon_deg: float
    alt_m: float  # AMSL; NaN when the camera did not say
    h_acc_m: float  # horizontal accuracy; NaN when unknown
    t_s: float  # mission time it arrived


def _metres(a: CameraDetection, b: CameraDetection) -> float:
    dy = (a.lat_deg - b.lat_deg) * _EARTH_M_PER_DEG
    dx = (a.lon_deg - b.lon_deg) * _EARTH_M_PER_DEG * math.cos(math.radians(a.lat_deg))
    return math.hypot(dx, dy)


class CameraReports:
    """Every camera's detections, copies folded, for the flight to take in order."""

    def __init__(self, maxlen: int = QUEUE_MAX) -> None:
        self._queue: deque[CameraDetection] = deque()
        self._maxlen = maxlen
        # Within SAME_S, for copies; bounded too, so a flood costs at most maxlen per report.
        self._recent: deque[CameraDetection] = deque(maxlen=maxlen)
        self.cameras: set[int] = set()  # vehicle ids whose camera HEARTBEAT was heard
        self.received = 0
        self.copies = 0
        self.dropped = 0  # oldest detections dropped from a full queue
        self.invalid = 0  # reports without a position (tracking not active, lat/lon 0)

    def heard_camera(self, vehicle_id: int) -> None:
        if vehicle_id not in self.cameras:
            log.info("vehicle %d: camera heard", vehicle_id, extra={"vehicle_id": vehicle_id})
            self.cameras.add(vehicle_id)

    def report(self, detection: CameraDetection) -> bool:
        """Take in one report; False when it is a copy of one taken within SAME_S."""
        self.received += 1
        while self._recent and detection.t_s - self._recent[0].t_s > SAME_S:
            self._recent.popleft()
        for seen in self._recent:
            if seen.vehicle_id == detection.vehicle_id and _metres(seen, detection) <= SAME_M:
                self.copies += 1
                return False
        self._recent.append(detection)
        if len(self._queue) >= self._maxlen:
            self._queue.popleft()
            self.dropped += 1
        self._queue.append(detection)
        return True

    def renumber(self, ids: Mapping[int, int]) -> None:
        """Vehicles given new ids (`ids`: old -> new), before the flight knows them."""
        self.cameras = {ids.get(v, v) for v in self.cameras}
        for kept in (self._queue, self._recent):
            moved = [replace(d, vehicle_id=ids.get(d.vehicle_id, d.vehicle_id)) for d in kept]
            kept.clear()
            kept.extend(moved)

    def take(self) -> list[CameraDetection]:
        """Every detection not yet taken, oldest first."""
        out = list(self._queue)
        self._queue.clear()
        return out
