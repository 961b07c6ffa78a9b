"""fly's sorties (issue 20) against the stub's grippers and batteries: drops released and
acknowledged, failed releases re-planned, a battery that sends a vehicle home early, a
swap that waits for the operator, as many sorties as the job needs."""

from __future__ import annotations

import json
import logging
from collections import Counter
from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest

from bee_gcs.mission import Battery, Mission, Payload
from bee_gcs.replay.run import ReplayOptions, replay
from sitl_stub.process import Stub
from tests.flight.helpers import ROOT, mission_for_tests, read_metrics, small_mission, until
from tests.flight.test_fly import assert_all_down, fly_with_stub
from tests.mqtt.broker import Broker, listening

pytestmark = pytest.mark.slow

PAPER_SORTIES = ROOT / "missions" / "paper-sorties.yaml"


def read_metrics_file(path: Path) -> dict[str, Any]:
    doc: dict[str, Any] = json.loads(path.read_text())
    return doc


def stub_args(mission: Mission, *extra: str) -> tuple[str, ...]:
    """What `fly --sitl` gives the stub for this mission's payload and battery."""
    payload, battery = mission.vehicles.payload, mission.vehicles.battery
    assert payload is not None and battery is not None
    return (
        "--payload", str(payload.sensors),
        "--endurance-s", str(battery.endurance_s),
        "--swap-s", str(battery.swap_s),
        *extra,
    )  # fmt: skip


def with_sorties(
    mission: Mission, *, sensors: int, endurance_s: float, **battery: float
) -> Mission:
    vehicles = replace(
        mission.vehicles,
        payload=Payload(sensors=sensors),
        battery=Battery(endurance_s=endurance_s, **battery),  # type: ignore[arg-type]
    )
    safety = replace(mission.safety, reserve_battery_pct=5.0)
    return replace(mission, vehicles=vehicles, safety=safety)


@pytest.mark.timeout(480)  # five vehicles, two sorties each: minutes on a loaded machine
async def test_paper_sorties_places_every_sensor_in_two_sorties_each(tmp_path: Path) -> None:
    mission = mission_for_tests(PAPER_SORTIES)
    # 1.5 s of mission time is 150 ms of wall time at 10x: on a loaded 2-core machine a
    # release's ACK can take longer than that four times over (seen: a release given up).
    mission = replace(mission, timeouts=replace(mission.timeouts, command_s=4.0))
    # Launch points 15 m apart, beyond the survey's planning separation (the 5 m limit plus
    # the 5 m tracking allowance): on pads inside it the first moves out of the row can
    # cross, each is held for another, and the row hovers over its pads while its batteries
    # drain (an open hole of issue 18: pads between the limit and the planning separation).
    extra = stub_args(mission, "--spacing", "15")
    outcome, truth = await fly_with_stub(mission, tmp_path, extra_args=extra)
    assert outcome.status == "completed"
    assert_all_down(truth)
    (run,) = read_metrics(tmp_path)["runs"]
    drops = run["drops"]
    assert run["sensors_placed"] == len(drops) == 20
    assert run["failed_releases"] == 0
    # Every release acknowledged is a sensor the stub let fall: 20 of 20.
    assert sum(v["payload"]["released"] for v in truth) == 20
    assert sorted(d["hotspot"] for d in drops) == list(range(20))  # none twice
    tolerance = mission.vehicles.payload.drop_tolerance_m  # type: ignore[union-attr]
    assert all(d["error_m"] <= tolerance for d in drops), drops
    sorties = Counter(v for v, _ in {(d["vehicle"], d["sortie"]) for d in drops})
    assert sorted(sorties) == [0, 1, 2, 3, 4] and min(sorties.values()) >= 2, sorties
    assert run["mission_time_to_place_all_s"] == max(d["time_s"] for d in drops)
    placements = (tmp_path / "placements.geojson").read_text()
    assert f"{drops[0]['lon']:.6f}"[:-1] in placements  # the drop points, not the hotspots
    # replay reads the releases from the tlog (the GCS's DO_GRIPPER and their ACKs): the
    # same drops, at the same points, in the same sorties; the times are the log's stamps.
    await replay(tmp_path / "flight.tlog", mission, ReplayOptions(json_path=tmp_path / "r.json"))
    (replayed,) = read_metrics_file(tmp_path / "r.json")["runs"]

    def where(d: dict[str, float]) -> tuple[float, ...]:
        return (d["vehicle"], d["sortie"], d["hotspot"], d["lat"], d["lon"])

    assert sorted(map(where, replayed["drops"])) == sorted(map(where, drops))
    assert replayed["sensors_placed"] == 20 and replayed["sorties"] == run["sorties"]
    times = zip(sorted(drops, key=where), sorted(replayed["drops"], key=where), strict=True)
    assert all(abs(a["time_s"] - b["time_s"]) < 0.5 for a, b in times)


@pytest.mark.timeout(360)
async def test_a_denied_release_is_tried_once_more_and_its_hotspot_re_planned(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    # The vehicles believe they carry 2 sensors, PX4's grippers hold 1: two vehicles, two
    # hotspots each in one sortie, so each second release is DENIED twice; that sortie
    # ends, and a later one places the hotspot.
    mission = with_sorties(small_mission(vehicles=2), sensors=2, endurance_s=900, swap_s=10)
    extra = (
        "--payload",
        "1",
        "--endurance-s",
        "900",
        "--swap-s",
        "10",
        "--param",
        "COM_OF_LOSS_T=3",
    )
    with caplog.at_level(logging.WARNING):
        outcome, truth = await fly_with_stub(mission, tmp_path, autopilot="px4", extra_args=extra)
    assert outcome.status == "completed" and outcome.covered == 4
    assert_all_down(truth)
    (run,) = read_metrics(tmp_path)["runs"]
    assert run["failed_releases"] >= 1 and run["sensors_placed"] == 4
    assert sorted(d["hotspot"] for d in run["drops"]) == list(range(4))
    assert sum(v["payload"]["denied"] for v in truth) == 2 * run["failed_releases"]
    lines = [r.getMessage() for r in caplog.records]
    assert any("release DENIED (try 1 of 2)" in line for line in lines), lines
    assert any("(DENIED then DENIED)): sensor kept, re-planned" in line for line in lines), lines


@pytest.mark.timeout(360)
async def test_a_failing_gripper_keeps_its_sensor_and_the_job_is_still_done(
    tmp_path: Path,
) -> None:
    mission = with_sorties(small_mission(vehicles=3), sensors=2, endurance_s=900, swap_s=10)
    outcome, truth = await fly_with_stub(
        mission, tmp_path, extra_args=stub_args(mission, "--gripper-fail", "0.3", "--seed", "4")
    )
    assert outcome.status == "completed"
    assert_all_down(truth)
    (run,) = read_metrics(tmp_path)["runs"]
    failed = sum(v["payload"]["failed"] for v in truth)
    assert failed >= 1 and run["sensors_placed"] == 4
    assert sum(v["payload"]["released"] for v in truth) == 4


@pytest.mark.timeout(360)
async def test_an_unanswered_release_counts_its_sensor_as_gone_and_re_plans_its_hotspot(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    # One vehicle, three sensors, four hotspots. Seed 10: the stub lets the first sensor
    # fall but loses every ACK of that release (and of its retransmissions), so the GCS
    # cannot know it fell. Counted as gone, the sortie ends with the gripper empty.
    # Counted as kept (main before this), the vehicle went on to a fourth release from
    # an empty gripper, which ArduPilot ACCEPTs: a hotspot counted as placed, no sensor.
    mission = small_mission(vehicles=1)
    mission = with_sorties(mission, sensors=3, endurance_s=900, swap_s=10)
    extra = stub_args(mission, "--release-ack-loss", "0.5", "--seed", "10")
    with caplog.at_level(logging.WARNING):
        outcome, truth = await fly_with_stub(mission, tmp_path, extra_args=extra)
    assert outcome.status == "completed"
    assert_all_down(truth)
    (run,) = read_metrics(tmp_path)["runs"]
    (payload,) = (v["payload"] for v in truth)
    lost = payload["acks_lost"]
    assert lost >= 1 and run["unanswered_releases"] == lost
    assert run["sensors_placed"] == 4 and sorted(d["hotspot"] for d in run["drops"]) == [0, 1, 2, 3]
    # Every sensor that fell is a placement or an unanswered release; none was asked of
    # an empty gripper, so every hotspot counted as placed has its sensor.
    assert payload["released"] == 4 + lost
    assert payload["empty_releases"] == 0
    lines = [r.getMessage() for r in caplog.records]
    assert any("unanswered" in line and "counted as gone (2 left)" in line for line in lines), lines


@pytest.mark.timeout(360)
async def test_the_battery_watch_sends_a_vehicle_home_early(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    mission = with_sorties(small_mission(vehicles=3), sensors=2, endurance_s=900, swap_s=10)
    # Vehicle 2's battery drains 20 times faster from the start: its reported charge runs
    # short of the way home plus the reserve long before its sensors are placed.
    extra = stub_args(mission, "--battery-drain", "2:0:20")
    with caplog.at_level(logging.WARNING, logger="bee_gcs.flight.context"):
        outcome, truth = await fly_with_stub(mission, tmp_path, extra_args=extra)
    assert outcome.status == "completed"
    assert_all_down(truth)
    lines = [r.getMessage() for r in caplog.records if "home early" in r.getMessage()]
    assert lines and lines[0].startswith("vehicle 2: battery "), lines
    assert " s reserve): home early" in lines[0]


@pytest.mark.timeout(360)
async def test_confirm_swap_waits_for_the_operators_reloaded(
    broker: Broker, tmp_path: Path
) -> None:
    # One vehicle, two sensors, four hotspots: after its first sortie it waits on the
    # ground, swapped, until the operator says `reloaded` over MQTT; then it flies again.
    mission = with_sorties(small_mission(vehicles=1), sensors=2, endurance_s=900, swap_s=5)
    battery = replace(mission.vehicles.battery, confirm_swap=True)  # type: ignore[arg-type]
    mission = replace(mission, vehicles=replace(mission.vehicles, battery=battery))
    mission = replace(mission, mqtt=replace(mission.mqtt, url=broker.url(prefix="bee")))
    base = f"bee/{mission.name}"
    waited: list[float] = []

    async def operator(stub: Stub) -> None:
        async with listening(broker, f"{base}/#") as ears:
            await ears.wait_for(
                f"{base}/events",
                lambda doc: "waiting for the operator's `reloaded`" in doc.get("message", ""),
                timeout_s=120.0,
            )
            start_s = (await stub.query(1))["sim_time_s"]
            # Well past swap_s (and the stub's own reload): still on the ground, disarmed.
            await until(
                lambda: stub.query(1), lambda t: t["sim_time_s"] - start_s >= 20.0, timeout_s=60.0
            )
            truth = await stub.query(1)
            assert not truth["armed"] and truth["landed"]
            waited.append(truth["sim_time_s"] - start_s)
            payload = json.dumps({"id": "crew-1", "command": "reloaded", "sysid": 1})
            await ears.client.publish(f"{base}/cmd", payload, qos=1)
            ack = await ears.wait_for(
                f"{base}/cmd/ack", lambda doc: doc["id"] == "crew-1", timeout_s=60.0
            )
            assert ack.doc["accepted"], ack.doc

    outcome, truth = await fly_with_stub(
        mission, tmp_path, extra_args=stub_args(mission), during=operator
    )
    assert waited and outcome.status == "completed"
    assert_all_down(truth)
    (run,) = read_metrics(tmp_path)["runs"]
    assert run["sensors_placed"] == 4
    assert {d["sortie"] for d in run["drops"]} == {1, 2}
