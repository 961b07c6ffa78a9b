"""Detections into the flight: the vehicles' cameras' and the MQTT topic's, one path.

Every detection becomes a hotspot to place a sensor at, attributed to an
estimate when the flight searches (`coverage.with_detection`), a
`hotspot_detected` event and a log line naming who saw it. Camera reports
come from the router (`link/camera.py`, copies already folded); a report
within its accuracy (at least `SAME_M`) of an earlier camera detection, from
any vehicle and at any time, is the same hotspot seen again and is counted,
not added: a hotspot is detected once however often it is flown over.
"""

from __future__ import annotations

import logging
import math

import numpy as np

from bee_gcs import coverage as cov
from bee_gcs import found
from bee_gcs.flight.context import Flight
from bee_gcs.geo import wgs84_to_cell
from bee_gcs.link.camera import SAME_M, CameraDetection

log = logging.getLogger(__name__)


def detected(
    f: Flight,
    x: float,
    y: float,
    *,
    source: str,
    confidence: float = 1.0,
    sysid: int | None = None,
) -> None:
    """A hotspot seen at cell (x, y): one more to place a sensor at."""
    f.coverage = cov.with_detection(f.coverage, x, y)
    message = f"detection at ({x:g}, {y:g}) by {source}"
    log.info("%s, confidence %g", message, confidence)
    if f.bridge is not None:
        f.bridge.event(
            "hotspot_detected",
            t_s=f.clock.now_s(),
            sysid=sysid,
            message=message,
            data={
                "index": f.coverage.n_hotspots - 1,
                "x": x,
                "y": y,
                "confidence": confidence,
                "source": source,
            },
        )


def take_camera(f: Flight, step: int) -> list[CameraDetection]:
    """Every camera detection that arrived, each new hotspot fed to the flight; the new ones.

    With a truth (`fly --truth`) a detection finds the nearest true hotspot within the
    footprint (`found.with_find`): that vehicle's camera, not the ground's model, found it.
    """
    vehicle_index = {m.sysid: m.index for m in f.members}
    new: list[CameraDetection] = []
    cell_m = f.mission.grid.cell_m
    for d in f.router.camera.take():
        x, y = (float(v) for v in np.asarray(wgs84_to_cell(f.mission, d.lat_deg, d.lon_deg)))
        accuracy_m = d.h_acc_m if math.isfinite(d.h_acc_m) else 0.0
        tolerance = max(SAME_M, accuracy_m) / cell_m
        if any(math.dist((x, y), seen) <= tolerance for seen in f.camera_hotspots):
            f.camera_seen_again += 1
            continue
        f.camera_hotspots.append((x, y))
        new.append(d)
        detected(f, x, y, source=f"vehicle {d.vehicle_id} camera", sysid=d.vehicle_id)
        index = vehicle_index.get(d.vehicle_id)
        if f.found is not None and f.coverage.search is not None and index is not None:
            f.found, _ = found.with_find(
                f.found,
                np.array([x, y]),
                within=f.coverage.search.detect_radius + tolerance,
                vehicle=index,
                t_s=d.t_s,
                step=step,
            )
    return new
