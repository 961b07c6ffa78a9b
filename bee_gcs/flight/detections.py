"""Detections into the flight: the vehicles' cameras' and the MQTT topic's, one path.

Every detection becomes a hotspot to place a sensor at, attributed to an
estimate when the flight searches (`coverage.with_detection`), a
`hotspot_detected` event and a log line naming who saw it. Camera reports
come from the router (`link/camera.py`, copies already folded); a report
within its accuracy (at least `SAME_M`) of an earlier camera detection, from
any vehicle and at any time, is the same hotspot seen again and is counted,
not added: a hotspot is detected once however often it is flown over.

`sources` says where a flight's detections can come from; a searching flight with
none (no truth, no MQTT, no camera heard) could never find anything and is
refused before take-off (`check_sources`, NoDetectionSourceError: exit 2).
"""

from __future__ import annotations

import asyncio
import logging
import math

import numpy as np

from bee_gcs import coverage as cov
from bee_gcs import found
from bee_gcs.errors import InputError
from bee_gcs.flight.context import Flight, FlyOptions
from bee_gcs.geo import wgs84_to_cell
from bee_gcs.link.camera import SAME_M, CameraDetection

log = logging.getLogger(__name__)

# A camera's HEARTBEAT is 1 Hz: after pre-flight, this long (mission seconds) to hear one.
_CAMERA_WAIT_S = 3.0
_CAMERA_LOOKS = 30
_OPTIONS = (
    "give --truth FILE (the ground runs the camera model on the tracks; with --sitl the "
    "stub's vehicles carry cameras that see it), fly vehicles whose cameras send "
    "CAMERA_TRACKING_GEO_STATUS (docs/FLY.md), or --mqtt URL for the detections topic"
)


class NoDetectionSourceError(InputError):
    """A searching flight nothing could ever detect a hotspot for."""


def planned_sources(options: FlyOptions, *, mqtt: bool) -> list[str]:
    """Where detections will come from besides real vehicles' cameras, known before connecting."""
    found: list[str] = []
    if options.truth is not None:
        found.append(
            "the stub's cameras (--sitl --truth)"
            if options.sitl
            else "the ground's camera model on the tracks (--truth) for vehicles without a camera"
        )
    elif options.sitl and "--truth" in options.sitl_args:
        found.append("the stub's cameras")
    if mqtt:
        found.append("the MQTT detections topic")
    return found


def refuse_before_connecting(searching: bool, options: FlyOptions, *, mqtt: bool) -> None:
    """With --sitl and no truth the stub has no camera: a search could find nothing."""
    if searching and options.sitl and not planned_sources(options, mqtt=mqtt):
        raise NoDetectionSourceError(
            "this mission searches (uncertain estimates), but nothing could detect a "
            f"hotspot: the stub has no camera without a truth; {_OPTIONS}"
        )


async def check_sources(f: Flight) -> None:
    """After pre-flight: say where detections come from; a search with none is refused.

    A real vehicle's camera is known only by its HEARTBEAT: given a few seconds to be
    heard before a search that nothing else feeds is refused (before take-off).
    """
    cameras = f.router.camera.cameras
    planned = planned_sources(f.options, mqtt=f.bridge is not None)
    if f.coverage.search is not None and not planned and not f.options.sitl and not cameras:
        for _ in range(_CAMERA_LOOKS):  # the router adds a camera as its HEARTBEAT comes
            if cameras:
                break
            await asyncio.sleep(f.clock.wall_s(_CAMERA_WAIT_S / _CAMERA_LOOKS))
        if not cameras:
            raise NoDetectionSourceError(
                "this mission searches (uncertain estimates), but nothing could detect a "
                f"hotspot: no vehicle's camera was heard; {_OPTIONS}"
            )
    if cameras:
        planned.append(f"the cameras heard on vehicles {sorted(cameras)}")
    log.info("detections from: %s", "; ".join(planned) or "nowhere (no camera heard)")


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
