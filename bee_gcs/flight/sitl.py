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

import numpy as np

from bee_gcs.errors import MissionFailedError
from bee_gcs.flight.context import Flight
from bee_gcs.geo import cell_to_wgs84
from sitl_stub.process import StubError, open_stub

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
    started = False
    with log_path.open("wb") as stub_log:
        try:
            async with open_stub(
                vehicles=mission.vehicles.count,
                autopilot=f.options.sitl_autopilot,
                gcs=f"udpout:127.0.0.1:{local[1]}",
                speedup=f.options.speedup,
                home=(float(lat), float(lon), mission.origin.alt_m),
                # Side by side with room to spare: never closer than the safe distance.
                spacing_m=max(_SPACING_M, 1.5 * mission.safety.min_separation_m),
                extra_args=f.options.sitl_args,
                ready_timeout_s=_READY_S,
                stderr=stub_log,
                new_session=True,  # the operator's Ctrl-C is for the GCS only
            ) as stub:
                started = True
                log.info("SITL stub started (pid %d, log %s)", stub.process.pid, log_path)
                yield
        except (StubError, TimeoutError) as exc:
            if started:  # the flight's own, passing through
                raise
            raise MissionFailedError(
                "connect", f"the SITL stub did not start ({exc or 'no READY'}; see {log_path})"
            ) from None
