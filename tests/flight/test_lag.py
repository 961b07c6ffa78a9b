"""Telemetry behind the vehicles' own clock: the pure arithmetic, then a flight whose
stub stalls for longer than it can catch up (a speedup its machine cannot hold)."""

from __future__ import annotations

import logging
from dataclasses import replace
from pathlib import Path

import pytest

from bee_gcs.flight import lag
from bee_gcs.flight.watch import _step_lags, _warn_lag
from sitl_stub.process import Stub
from tests.flight.helpers import a_flight, read_metrics, small_mission
from tests.flight.test_fly import fly_with_stub, wait_surveying

_WRAP_S = 2**32 / 1000.0  # time_boot_ms wraps after 49.7 days


def samples(state: lag.LagState, pairs: list[tuple[float, float]]) -> lag.LagState:
    """Step through (arrival mission time, vehicle clock) pairs."""
    for arrived_s, clock_s in pairs:
        state = lag.step(state, arrived_s=arrived_s, vehicle_clock_s=clock_s)
    return state


def steady(
    start_s: float, clock0_s: float, n: int, *, delay_s: float = 0.0
) -> list[tuple[float, float]]:
    """n samples 0.2 s apart, each `delay_s` late on top of a fixed offset."""
    return [(start_s + 0.2 * i + delay_s, clock0_s + 0.2 * i) for i in range(n)]


def test_the_quickest_sample_is_the_baseline_and_jitter_is_no_lag() -> None:
    # Our clock 100 s ahead of the vehicle's, each sample up to 50 ms late.
    jittery = [(100.0 + 0.2 * i + 0.05 * (i % 2), 0.2 * i) for i in range(20)]
    state = samples(lag.initial(), jittery)
    assert state.baseline_s == pytest.approx(100.0)
    assert state.lag_s <= 0.05 + 1e-9 and state.max_s <= 0.05 + 1e-9


def test_a_host_that_falls_behind_shows_as_lag_that_stays() -> None:
    state = samples(lag.initial(), steady(10.0, 0.0, 10))
    # It stopped for 2.5 s of our clock and did not catch up: every later sample 2.5 s late.
    state = samples(state, steady(12.0 + 2.5, 2.0, 10))
    assert state.lag_s == pytest.approx(2.5) and state.max_s == pytest.approx(2.5)
    assert state.lag_s > lag.WARN_S


def test_one_late_packet_is_not_a_lag() -> None:
    state = samples(lag.initial(), steady(10.0, 0.0, 10))
    state = lag.step(state, arrived_s=14.0, vehicle_clock_s=2.0)  # 2 s late, once
    state = samples(state, steady(14.2, 4.2, 3))  # on time again (those between: lost)
    assert state.lag_s == 0.0 and state.max_s == 0.0


def test_our_own_stall_is_not_the_vehicles_lag() -> None:
    state = samples(lag.initial(), steady(10.0, 0.0, 10))
    # Three samples held up 2 s by our GCS stalling after 11.8 s (mission), then read.
    held = steady(12.0, 2.0, 3, delay_s=2.0)
    for arrived_s, clock_s in held:
        state = lag.step(
            state,
            arrived_s=arrived_s,
            vehicle_clock_s=clock_s,
            stalled_since=lambda t_s: 2.0 if t_s < 13.9 else 0.0,
        )
    assert state.lag_s == 0.0
    # The same delay with no stall of ours: the vehicle's or the link's.
    assert samples(samples(lag.initial(), steady(10.0, 0.0, 10)), held).lag_s == 2.0


def test_a_clock_that_goes_backwards_starts_a_new_baseline() -> None:
    behind = samples(lag.initial(), [*steady(10.0, 0.0, 10), *steady(15.0, 2.0, 5)])
    assert behind.lag_s == pytest.approx(3.0)
    # A reboot: its clock starts again near 0, with another offset to ours.
    rebooted = samples(behind, steady(20.0, 0.5, 10))
    assert rebooted.baseline_s == pytest.approx(19.5) and rebooted.lag_s == 0.0
    assert rebooted.max_s == pytest.approx(3.0)  # what was seen stays seen
    # The 32-bit wrap after 49.7 days: the same.
    near_wrap = samples(lag.initial(), steady(10.0, _WRAP_S - 1.0, 5))
    wrapped = samples(near_wrap, steady(11.0, 0.0, 10))
    assert wrapped.lag_s == 0.0 and wrapped.baseline_s == pytest.approx(11.0)
    # ...and lag is measured afresh from there.
    assert samples(wrapped, steady(17.0, 3.0, 5)).lag_s == pytest.approx(3.0)


def test_a_clock_that_does_not_move_is_no_new_sample() -> None:
    state = samples(lag.initial(), steady(10.0, 5.0, 5))
    stuck = samples(state, [(11.0 + i, 5.8) for i in range(10)])  # the last one, again
    assert stuck == state


@pytest.mark.parametrize(
    ("speedup", "why"),
    [
        (4.0, "at --speedup 4 the vehicles' host cannot keep up (or the link delays it)"),
        (1.0, "the link is delaying it (a radio buffering?), so the plan uses positions that old"),
    ],
)
def test_the_warning_names_the_vehicles_behind_and_why(
    speedup: float, why: str, tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    f = a_flight(tmp_path, vehicles=3, speedup=speedup)
    for t_s, clock_s in [*steady(10.0, 0.0, 10), *steady(14.0, 2.0, 3)]:
        for m in f.members:  # vehicle 1 keeps up, 2 and 3 fall behind by 2 s
            late_s = 0.0 if m.sysid == 1 else t_s - 10.0 - clock_s
            state = replace(m.link.state, position_t_s=10.0 + clock_s + late_s)
            m.link._state = replace(state, vehicle_clock_s=clock_s)
        behind = _step_lags(f)
    assert [m.sysid for m in behind] == [2, 3]
    with caplog.at_level(logging.WARNING, logger="bee_gcs.flight.watch"):
        _warn_lag(f, behind)
    (message,) = [r.getMessage() for r in caplog.records]
    assert message.startswith("2 of 3 vehicles (2, 3): telemetry up to 2.0 s (mission) behind")
    assert why in message and f.lag_warnings == 1
    assert _step_lags(f) == []  # warned about: not again until it is a second further behind


@pytest.mark.slow
@pytest.mark.timeout(240)
async def test_a_stub_stalled_past_its_backlog_is_warned_about_and_nobody_is_lost(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    """At 5x the stub catches up 1.25 s of sim time at most; a 2.5 s stall it does not:
    its clock stays 2.5 s behind ours. Shorter than link_lost_s (3 s), so nobody is lost
    (and every vehicle silent at once at a speedup gets a grace anyway)."""
    mission = small_mission(vehicles=2)
    stall_s = 2.5

    async def stall(stub: Stub) -> None:
        await wait_surveying(stub, 1)
        await stub.fault(0, "stall", duration_s=stall_s)

    with caplog.at_level(logging.WARNING, logger="bee_gcs.flight.watch"):
        outcome, truth = await fly_with_stub(mission, tmp_path, speedup=5.0, during=stall)
    assert outcome.status == "completed" and outcome.covered == outcome.n_hotspots
    assert all(v.role == "down" and v.landed == "on_ground" for v in outcome.vehicles)
    assert not any("link lost" in f for v in outcome.vehicles for f in v.failsafes)
    assert all(not t["armed"] for t in truth), truth
    warnings = [
        r.getMessage() for r in caplog.records if "behind their own clock" in r.getMessage()
    ]
    assert warnings and "at --speedup 5 the vehicles' host cannot keep up" in warnings[0], warnings
    (run,) = read_metrics(tmp_path)["runs"]
    assert run["gcs"]["telemetry_lag_max_s"] >= 0.8 * stall_s, run["gcs"]
    assert run["gcs"]["telemetry_lag_warnings"] >= 1, run["gcs"]
    assert all(v["telemetry_lag_max_s"] >= 0.8 * stall_s for v in run["vehicles"]), run
