"""Every shipped mission, flown on the stub, keeps every pair of vehicles apart in the air.

Issue 18: the separation rule held for commanded points, not for the paths between
them; search-uncertain's vehicles 3 and 4 passed 0.2 m apart just after the survey
began. The distance is measured independently, from the tlog by pymavlink, in 3D,
over every moment both vehicles are airborne in take-off and survey. The return (the
whole swarm in RTL at one altitude to neighbouring launch points) is not deconflicted
yet (issue 21): there the flight's own measure and its closing line must tell the truth.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import pytest

from bee_gcs.flight import FlyOptions, fly
from bee_gcs.mission_file import load_mission
from bee_gcs.search_state import is_uncertain
from bee_gcs.truth import draw_truth, truth_rng
from tests.flight.helpers import ROOT, closest_approach_m, read_metrics

pytestmark = pytest.mark.slow

SHIPPED = sorted((ROOT / "missions").glob("*.yaml"))
# The pairs meet where the vehicles fan out from their launch row and where they come
# home: a minute of survey holds both, and keeps each flight to about 30 s at 10x.
_SURVEY_S = 60.0


@pytest.mark.parametrize(
    ("path", "speedup"),
    [pytest.param(p, 5.0, id=p.stem) for p in SHIPPED]
    + [pytest.param(ROOT / "missions" / "search-uncertain.yaml", 10.0, id="search-uncertain-10x")],
)
async def test_a_shipped_mission_keeps_every_pair_apart(
    path: Path, speedup: float, tmp_path: Path
) -> None:
    mission = load_mission(path)
    mission = replace(mission, limits=replace(mission.limits, max_flight_time_s=_SURVEY_S))
    limit_m = mission.safety.min_separation_m
    # A search needs something to detect with: the stub's cameras, given the truth.
    truth = draw_truth(mission, truth_rng(mission.seed)) if is_uncertain(mission) else None
    options = FlyOptions(sitl=True, speedup=speedup, out_dir=tmp_path, quiet=True, truth=truth)
    outcome = await fly(mission, options)
    tlog = tmp_path / "flight.tlog"
    closest, pair = closest_approach_m(tlog, until_home=True)
    assert closest >= limit_m, f"vehicles {pair} came {closest:.2f} m apart (limit {limit_m} m)"
    # Over every airborne phase, the return and landing too, our own measure agrees with
    # the independent one (the watchdog samples each telemetry tick), and a flight that
    # broke the limit says so in metrics.json and in its closing line.
    overall, _ = closest_approach_m(tlog)
    (run,) = read_metrics(tmp_path)["runs"]
    assert run["min_separation_m"] == pytest.approx(overall, abs=0.5)
    if overall < limit_m - 0.5:
        assert run["separation_breaches"] >= 1 and "SEPARATION BROKEN" in str(outcome)
    elif overall > limit_m + 0.5:
        assert run["separation_breaches"] == 0 and "SEPARATION BROKEN" not in str(outcome)
