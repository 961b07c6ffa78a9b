"""`fly --truth`: no camera on the vehicles, the detector model runs on the ground on telemetry."""

from __future__ import annotations

import asyncio
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from bee_gcs.flight import FlyOptions, fly
from bee_gcs.geo import cell_to_wgs84
from bee_gcs.truth import draw_truth, truth_rng
from sitl_stub.process import free_udp_port, open_stub
from tests.flight.helpers import mission_for_tests, read_metrics

# Whole flights whose own deadlines pass the suite's 120 s default on a loaded machine.
pytestmark = [pytest.mark.slow, pytest.mark.timeout(480)]


async def test_the_paper_mission_with_sigma_30_m_places_every_true_hotspot(tmp_path: Path) -> None:
    base = mission_for_tests(vehicles=5)
    hotspots = tuple(replace(h, sigma_m=30.0) for h in base.hotspots)
    mission = replace(
        base,
        hotspots=hotspots,
        algorithm=replace(base.algorithm, name="abc-search"),
        limits=replace(base.limits, max_flight_time_s=1500.0),
    )
    truth = draw_truth(mission, truth_rng(3))
    assert truth.count == 20
    port = free_udp_port()
    lat, lon = cell_to_wgs84(mission, np.asarray(mission.start, dtype=np.float64))
    speedup = 20.0
    async with open_stub(
        vehicles=5,
        speedup=speedup,
        fast_boot=True,
        home=(float(lat), float(lon), mission.origin.alt_m),
        gcs=f"udpout:127.0.0.1:{port}",
    ):
        options = FlyOptions(
            connect=(f"udpin:127.0.0.1:{port}",),
            speedup=speedup,
            out_dir=tmp_path,
            quiet=True,
            truth=truth,
        )
        outcome = await asyncio.wait_for(fly(mission, options), timeout=240.0)
    assert outcome.status == "completed", outcome
    (run,) = read_metrics(tmp_path)["runs"]
    # It ends by its own posterior: every estimate found, nothing can remain.
    assert run["stop_reason"] in ("all_found", "confident") and run["residual_p"] < 0.05
    assert run["true_abandoned"] == 0
    assert run["n_true"] == run["found"] == run["placed"] == 20
    assert run["steps_to_place_all"] is not None and run["time_to_place_all_s"] > 0
    assert run["n_hotspots"] == 20  # the listed estimates, as without a truth
