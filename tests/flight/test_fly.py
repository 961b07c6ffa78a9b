"""End-to-end flights: `fly` against the SITL stub as a real subprocess over real sockets."""

from __future__ import annotations

import asyncio
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from bee_gcs.errors import MissionFailedError
from bee_gcs.flight import FlightOutcome, FlyOptions, fly
from bee_gcs.geo import cell_to_wgs84
from bee_gcs.mission import Mission
from sitl_stub.process import Stub, free_udp_port, open_stub
from tests.flight.helpers import (
    mission_for_tests,
    read_metrics,
    small_mission,
    tlog_types,
    until,
)

pytestmark = pytest.mark.slow


def home_of(mission: Mission) -> tuple[float, float, float]:
    lat, lon = cell_to_wgs84(mission, np.asarray(mission.start, dtype=np.float64))
    return float(lat), float(lon), mission.origin.alt_m


async def fly_with_stub(
    mission: Mission,
    out_dir: Path,
    *,
    autopilot: str = "ardupilot",
    speedup: float = 10.0,
    extra_args: tuple[str, ...] = (),
    during: Any = None,
    after: Any = None,
    tcp: bool = False,
) -> tuple[FlightOutcome, list[dict[str, Any]]]:
    """Fly `mission` against a stub subprocess; `during(stub)` runs alongside the flight,
    `after(stub)` once it is over (the stub still running)."""
    port = free_udp_port()
    where: dict[str, str] = (
        {"listen": "tcp:127.0.0.1:0"} if tcp else {"gcs": f"udpout:127.0.0.1:{port}"}
    )
    async with open_stub(
        vehicles=mission.vehicles.count,
        autopilot=autopilot,
        speedup=speedup,
        fast_boot=True,
        home=home_of(mission),
        extra_args=extra_args,
        **where,
    ) as stub:
        connect = (
            tuple(endpoint for _, endpoint in stub.vehicles)
            if tcp
            else (f"udpin:127.0.0.1:{port}",)
        )
        options = FlyOptions(connect=connect, speedup=speedup, out_dir=out_dir, quiet=True)
        async with asyncio.TaskGroup() as tg:
            flight = tg.create_task(fly(mission, options), name="test.fly")
            if during is not None:
                tg.create_task(during(stub), name="test.during")
        if after is not None:
            await after(stub)
        truth = [await stub.query(sysid) for sysid in stub.sysids]
    return flight.result(), truth


async def wait_surveying(stub: Stub, sysid: int) -> None:
    """Until the vehicle is at survey altitude and has moved off its launch point (truth)."""
    await until(lambda: stub.query(sysid), lambda t: t["alt_m"] > 29.0 and abs(t["north_m"]) > 20.0)


def assert_all_down(truth: list[dict[str, Any]]) -> None:
    for v in truth:
        assert not v["armed"] and v["landed"], v


@pytest.mark.parametrize("autopilot", ["ardupilot", "px4"])
async def test_paper_mission_completes(autopilot: str, tmp_path: Path) -> None:
    mission = mission_for_tests(vehicles=5)
    # 10x, not more: at 20x a 3 s link_lost_s is 150 ms of wall time and PX4's 1 s offboard
    # timeout 50 ms, less than a loaded 2-core CI machine may take to schedule either process.
    # PX4's own 1 s COM_OF_LOSS_T is 100 ms of wall time at 10x: a loaded machine stalls
    # five vehicles' setpoint stream that long (we see it and put them back, test_authority),
    # so here the stub waits 3 s before leaving OFFBOARD.
    extra = ("--param", "COM_OF_LOSS_T=3") if autopilot == "px4" else ()
    outcome, truth = await fly_with_stub(mission, tmp_path, autopilot=autopilot, extra_args=extra)
    assert outcome.status == "completed" and outcome.covered == outcome.n_hotspots == 20
    assert_all_down(truth)
    doc = read_metrics(tmp_path)
    (run,) = doc["runs"]
    assert run["covered"] == 20 and run["status"] == "completed"
    assert run["time_to_cover_all_s"] is not None and doc["summary"]["completed"] == 1
    # Survey time counts from the first survey setpoint, in nominal steps as in simulate;
    # mission time from the connect, take-off included.
    survey_s, period_s = run["survey_time_to_cover_all_s"], mission.step_period_s
    assert (
        (run["steps_to_cover_all"] - 1) * period_s
        <= survey_s
        < run["steps_to_cover_all"] * period_s
    )
    assert run["mission_time_to_cover_all_s"] == run["time_to_cover_all_s"] > survey_s
    # Plans, not periods: a plan is due once a period, or sooner when every vehicle is there.
    early, plans = run["early_planning_steps"], run["planning_steps"]
    assert early <= plans <= early + run["steps_to_cover_all"] + 1, (early, plans)
    # The summary fly prints gives both times, in replay's words.
    mission_s = run["mission_time_to_cover_all_s"]
    assert (
        f"covered 20/20 hotspots, all in {survey_s:.1f} s of survey ({mission_s:.1f} s of mission)"
        in str(outcome)
    )
    assert [v["landed_state"] for v in run["vehicles"]] == ["on_ground"] * 5
    assert all(v["flight_time_s"] > 0 and not v["failsafes"] for v in run["vehicles"])
    assert run["min_separation_m"] >= mission.safety.min_separation_m * 0.9
    types = tlog_types(tmp_path / "flight.tlog")
    assert {"HEARTBEAT", "GLOBAL_POSITION_INT", "COMMAND_LONG", "COMMAND_ACK"} <= types
    assert "SET_POSITION_TARGET_GLOBAL_INT" in types
    assert (tmp_path / "heatmap.png").stat().st_size > 0
    assert (tmp_path / "placements.geojson").exists()


async def test_silent_vehicle_leaves_the_plan_and_the_others_finish(tmp_path: Path) -> None:
    mission = small_mission(vehicles=3)

    async def silence(stub: Stub) -> None:
        await wait_surveying(stub, 2)
        await stub.fault(2, "silence")

    outcome, _ = await fly_with_stub(mission, tmp_path, during=silence)
    assert outcome.covered == outcome.n_hotspots
    lost = next(v for v in outcome.vehicles if v.sysid == 2)
    assert any("link lost" in f for f in lost.failsafes) and lost.landed == "unknown"
    others = [v for v in outcome.vehicles if v.sysid != 2]
    assert all(v.landed == "on_ground" and not v.armed for v in others)
    (run,) = read_metrics(tmp_path)["runs"]
    assert "link lost" in " ".join(run["vehicles"][1]["failsafes"])


async def test_silent_vehicle_rejoins_when_back(tmp_path: Path) -> None:
    # Its own GCS-loss failsafe (which preflight turns on) waits 20 s, not 5, so that the
    # silence can be well past link_lost_s (3) even when the loaded GCS's own stalls, which
    # are not counted as the vehicle's silence, take seconds of it at 10x.
    mission = small_mission(vehicles=2)
    mission = replace(mission, safety=replace(mission.safety, gcs_loss_s=20))

    async def blip(stub: Stub) -> None:
        await wait_surveying(stub, 1)
        # Sim seconds: > link_lost_s (3), < FS_GCS_TIMEOUT (20): back before its own failsafe.
        await stub.fault(1, "silence", duration_s=9.0)

    outcome, truth = await fly_with_stub(
        mission, tmp_path, during=blip, extra_args=("--param", "FS_GCS_TIMEOUT=20")
    )
    assert outcome.status == "completed"
    (v1,) = [v for v in outcome.vehicles if v.sysid == 1]
    assert any("link lost" in f for f in v1.failsafes), v1.failsafes
    assert any("link back, still in GUIDED: plan" in f for f in v1.failsafes), v1.failsafes
    assert v1.role == "down"
    assert_all_down(truth)


async def test_low_battery_goes_home_and_the_others_finish(tmp_path: Path) -> None:
    mission = small_mission(vehicles=3)
    mission = replace(
        mission, safety=replace(mission.safety, min_battery_pct=90.0, reserve_battery_pct=85.0)
    )

    async def drain(stub: Stub) -> None:
        await wait_surveying(stub, 3)
        await stub.fault(3, "battery_drain", factor=15.0)

    outcome, truth = await fly_with_stub(mission, tmp_path, during=drain)
    assert outcome.covered == outcome.n_hotspots
    (v3,) = [v for v in outcome.vehicles if v.sysid == 3]
    assert any("battery" in f for f in v3.failsafes), v3.failsafes
    assert all(not v.failsafes for v in outcome.vehicles if v.sysid != 3)
    assert_all_down(truth)


async def test_packet_loss_and_latency(tmp_path: Path) -> None:
    mission = small_mission(vehicles=3)
    # 4x: with 10 % loss each way a command may need all its retries, and at 10x each
    # 1.5 s answer window is 150 ms of wall time, which a loaded machine can stall past.
    outcome, truth = await fly_with_stub(
        mission, tmp_path, speedup=4.0, extra_args=("--loss-pct", "10", "--latency-ms", "100")
    )
    assert outcome.status == "completed" and outcome.covered == outcome.n_hotspots
    assert_all_down(truth)
    assert all(v.link_quality_pct < 99.0 for v in outcome.vehicles)  # the loss was seen


async def test_one_tcp_connection_per_vehicle(tmp_path: Path) -> None:
    mission = small_mission(vehicles=3)
    outcome, truth = await fly_with_stub(mission, tmp_path, tcp=True)
    assert outcome.status == "completed" and outcome.covered == outcome.n_hotspots
    assert_all_down(truth)


async def test_connect_timeout_names_the_missing(tmp_path: Path) -> None:
    mission = small_mission(vehicles=3)
    mission = replace(mission, timeouts=replace(mission.timeouts, connect_s=5.0))
    port = free_udp_port()
    async with open_stub(vehicles=2, gcs=f"udpout:127.0.0.1:{port}", speedup=10.0, fast_boot=True):
        options = FlyOptions(
            connect=(f"udpin:127.0.0.1:{port}",), speedup=10.0, out_dir=tmp_path, quiet=True
        )
        with pytest.raises(MissionFailedError, match=r"connect: timed out .* heard 2 of 3"):
            await fly(mission, options)
    (run,) = read_metrics(tmp_path)["runs"]
    assert run["status"] == "failed" and run["phase"] == "connect"
    assert (tmp_path / "flight.tlog").stat().st_size > 200  # two were heard: kept


async def test_a_flight_that_heard_nobody_keeps_no_tlog(tmp_path: Path) -> None:
    mission = small_mission(vehicles=1)
    mission = replace(mission, timeouts=replace(mission.timeouts, connect_s=2.0))
    options = FlyOptions(
        connect=(f"udpin:127.0.0.1:{free_udp_port()}",), speedup=10.0, out_dir=tmp_path, quiet=True
    )
    with pytest.raises(MissionFailedError, match=r"connect: timed out .* heard 0 of 1"):
        await fly(mission, options)
    assert not (tmp_path / "flight.tlog").exists()
    (run,) = read_metrics(tmp_path)["runs"]  # the failure is still on record
    assert run["status"] == "failed" and run["phase"] == "connect"


async def test_bad_algorithm_is_rejected_before_connecting(tmp_path: Path) -> None:
    from bee_gcs.errors import ParamsError
    from bee_gcs.mission import Algorithm

    mission = replace(small_mission(), algorithm=Algorithm(name="no-such-planner"))
    options = FlyOptions(connect=("udpin:127.0.0.1:0",), out_dir=tmp_path / "out", quiet=True)
    with pytest.raises(ParamsError, match=r"algorithm\.name"):
        await fly(mission, options)
    assert not (tmp_path / "out").exists()
