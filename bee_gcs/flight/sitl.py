"""`fly --sitl`: the in-repo SITL stub, started through its own launcher.

The stub runs as a separate process (`sitl_stub.process.open_stub`) at the
mission's start, sending to the GCS's own UDP port; its log goes to
OUT/sitl.log. Only this module of bee_gcs imports sitl_stub, and sitl_stub
never imports bee_gcs.
"""

from __future__ import annotations

import contextlib
import logging
from collections.abc import AsyncIterator
from datetime import UTC, datetime

import numpy as np

from bee_gcs.errors import MissionFailedError
from bee_gcs.flight.context import Flight
from bee_gcs.geo import cell_to_wgs84
from bee_gcs.search_state import detect_radius_m
from bee_gcs.truth import truth_geojson
from sitl_stub.process import Stub, StubError, open_stub

log = logging.getLogger(__name__)

_READY_S = 30.0  # wall time: the stub's start-up is not mission time
_SPACING_M = 5.0

# Our own ephemeral port; the stub is told to send there.
SITL_URL = "udpin:127.0.0.1:0"


@contextlib.asynccontextmanager
async def open_sitl(f: Flight) -> AsyncIterator[None]:
    """The stub, ready, for as long as the flight runs."""
    local = f.router.transports[0].local_address
    if local is None:
        raise MissionFailedError("connect", "the GCS's UDP port for the SITL stub is not open")
    mission = f.mission
    lat, lon = cell_to_wgs84(mission, np.asarray(mission.start, dtype=np.float64))
    log_path = f.options.out_dir / "sitl.log"
    running: list[Stub] = []
    # Appended to by the stub (its log, at INFO) and by us (its lifecycle), line by line.
    with log_path.open("ab", buffering=0) as stub_log:

        def lifecycle(what: str) -> None:
            stamp = datetime.now(UTC).isoformat(timespec="milliseconds")
            stub_log.write(f"{stamp} INFO bee_gcs: SITL stub {what}\n".encode())

        lifecycle(
            f"starting: {mission.vehicles.count} {f.options.sitl_autopilot} vehicles, "
            f"--speedup {f.options.speedup:g}, sending to udp 127.0.0.1:{local[1]}"
        )
        try:
            async with open_stub(
                vehicles=mission.vehicles.count,
                autopilot=f.options.sitl_autopilot,
                gcs=f"udpout:127.0.0.1:{local[1]}",
                speedup=f.options.speedup,
                home=(float(lat), float(lon), mission.origin.alt_m),
                # Side by side with room to spare: never closer than the safe distance.
                spacing_m=max(_SPACING_M, 1.5 * mission.safety.min_separation_m),
                extra_args=(
                    "--log-level",
                    "INFO",
                    *_camera_args(f),
                    *_payload_args(f),
                    *f.options.sitl_args,
                ),
                ready_timeout_s=_READY_S,
                stderr=stub_log,
                new_session=True,  # the operator's Ctrl-C is for the GCS only
            ) as stub:
                running.append(stub)
                log.info("SITL stub started (pid %d, log %s)", stub.process.pid, log_path)
                lifecycle(f"ready (pid {stub.process.pid}): vehicles {list(stub.sysids)}")
                try:
                    yield
                finally:
                    lifecycle("stopping")
        except (StubError, TimeoutError) as exc:
            if running:  # the flight's own, passing through
                raise
            lifecycle(f"did not start: {exc or 'no READY'}")
            raise MissionFailedError(
                "connect", f"the SITL stub did not start ({exc or 'no READY'}; see {log_path})"
            ) from None
        finally:
            if running:
                lifecycle(f"stopped (exit code {running[0].process.returncode})")


def _payload_args(f: Flight) -> tuple[str, ...]:
    """The mission's payload and battery on every stub vehicle: its sensors, a pack that
    hovers `endurance_s`, and the crew's reload after `swap_s` on the ground."""
    vehicles = f.mission.vehicles
    args: tuple[str, ...] = ()
    if vehicles.payload is not None:
        args += ("--payload", str(vehicles.payload.sensors))
    if vehicles.battery is not None:
        args += ("--endurance-s", repr(float(vehicles.battery.endurance_s)))
        args += ("--swap-s", repr(float(vehicles.battery.swap_s)))
    return args


def _camera_args(f: Flight) -> tuple[str, ...]:
    """With a truth, every stub vehicle carries a camera: its detections come over MAVLink
    as a real vehicle's would (and the ground's detector model is not run for it).

    The truth goes to the stub as OUT/truth.geojson, the mission's sensing as its footprint.
    """
    truth = f.options.truth
    if truth is None:
        return ()
    path = f.options.out_dir / "truth.geojson"
    path.write_text(truth_geojson(truth, f.mission), "utf-8")
    sensing = f.mission.sensing
    return (
        "--truth",
        str(path),
        "--detect-radius-m",
        repr(detect_radius_m(f.mission)),
        "--p-detect",
        repr(float(sensing.p_detect)),
    )
