"""Vehicles launched closer than the separation spread apart and fly the survey.

A team lays its launch pads 2-3 m apart; the mission's `safety.min_separation_m` is
5 m. On the old main every such pair was held where it was by the separation
watchdog, the survey's deconflict held every move of it, nobody moved apart, and
the flight ended "the plan stopped advancing" with nothing covered. Now the pairs
climb straight up side by side, spread apart at the survey altitude before the
survey, and from the first moment a pair is the limit apart it stays so: measured
from the tlog by pymavlink, in 3D. The watchdog says truthfully that the pads stood
inside the limit (the closest distance, the crowded pairs) without calling it a
breach; a breach is a pair coming inside the limit after it was apart.
"""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from tests.flight.helpers import (
    closest_approach_m,
    closest_once_apart_m,
    phase_start_unix_s,
    read_metrics,
    small_mission,
)
from tests.flight.test_fly import fly_with_stub

pytestmark = [pytest.mark.slow, pytest.mark.timeout(480)]  # minutes on a loaded machine

_PADS_M = 2.0  # the stub's --spacing: its vehicles stand in a row this far apart


async def test_vehicles_launched_2_m_apart_spread_and_complete_the_survey(
    tmp_path: Path,
) -> None:
    mission = small_mission(vehicles=4)
    limit_m = mission.safety.min_separation_m
    assert limit_m > 2 * _PADS_M  # even every other pad is too close
    outcome, truth = await fly_with_stub(
        mission, tmp_path, speedup=5.0, extra_args=("--spacing", str(_PADS_M))
    )
    assert outcome.status == "completed" and outcome.covered == outcome.n_hotspots, outcome
    assert all(not v["armed"] and v["landed"] for v in truth)
    tlog = tmp_path / "flight.tlog"
    # Until the return: the way home to landing spots of their own is the return's own
    # (homeward.py); here the flight's account of it must only be true (below).
    once_apart = closest_once_apart_m(
        tlog, limit_m, until_unix_s=phase_start_unix_s(tmp_path, "return")
    )
    assert len(once_apart) == 6
    never = [pair for pair, d in once_apart.items() if math.isnan(d)]
    assert not never, f"pairs {never} were never {limit_m} m apart before the return"
    worst = min(once_apart, key=once_apart.__getitem__)
    assert once_apart[worst] >= limit_m, (
        f"vehicles {worst} came {once_apart[worst]:.2f} m apart after they were apart"
    )
    # The watchdog's own account: the pads stood inside the limit (5 of the 6 pairs: all
    # but the two ends, 6 m apart), the closest two airborne vehicles were as close as the
    # tlog says, and that is no breach. A breach on the way home must be told, none must not.
    (run,) = read_metrics(tmp_path)["runs"]
    overall, _ = closest_approach_m(tlog)
    assert run["min_separation_m"] == pytest.approx(overall, abs=0.5)
    assert overall < limit_m
    assert run["crowded_launch_pairs"] == 5
    assert f"5 pairs launched inside the {limit_m:g} m limit" in str(outcome)
    after = min(closest_once_apart_m(tlog, limit_m).values())
    if after > limit_m + 0.5:
        assert run["separation_breaches"] == 0 and "SEPARATION BROKEN" not in str(outcome)
    elif after < limit_m - 0.5:
        assert run["separation_breaches"] >= 1 and "SEPARATION BROKEN" in str(outcome)
