"""Preflight's parameter audit and the cruise speed, in real flights against the stub.

The stub starts at the real autopilots' defaults (ArduCopter FS_GCS_ENABLE 0, PX4
NAV_DLL_ACT 0): whatever makes a vehicle safe without us is preflight's doing.
"""

from __future__ import annotations

import asyncio
import math
from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest

from bee_gcs.errors import MissionFailedError
from bee_gcs.flight import FlyOptions, fly
from bee_gcs.mission import Mission
from sitl_stub.process import Stub, free_udp_port, open_stub
from tests.flight.helpers import read_metrics, small_mission
from tests.flight.test_fly import assert_all_down, fly_with_stub, home_of, wait_surveying

pytestmark = pytest.mark.slow


def _with_safety(mission: Mission, **changes: Any) -> Mission:
    return replace(mission, safety=replace(mission.safety, **changes))


async def test_a_vehicle_whose_parameters_cannot_be_set_is_not_armed(tmp_path: Path) -> None:
    mission = small_mission(vehicles=3)
    outcome, truth = await fly_with_stub(mission, tmp_path, extra_args=("--params-locked", "2"))
    assert outcome.status == "completed" and outcome.covered == outcome.n_hotspots
    v2 = next(v for v in outcome.vehicles if v.sysid == 2)
    assert v2.role == "refused" and v2.flight_time_s == 0.0, v2
    (line,) = v2.failsafes
    assert (
        "not armed: FS_GCS_ENABLE is 0 and could not be set to 1 "
        "(set FS_GCS_ENABLE: refused: still 0 (wanted 1))" in line
    ), line
    assert truth[1]["params"]["FS_GCS_ENABLE"] == 0.0 and not truth[1]["in_air"]
    others = [v for v in outcome.vehicles if v.sysid != 2]
    assert all(v.role == "down" and v.flight_time_s > 0 for v in others), others
    assert all(t["params"]["FS_GCS_ENABLE"] == 1.0 for t in (truth[0], truth[2]))


async def test_an_ardupilot_4_7_is_audited_under_the_names_it_has(tmp_path: Path) -> None:
    # The real ArduCopter SITL (master, 4.7-dev) has MAV_GCS_SYSID where 4.6 has
    # SYSID_MYGCS, and answers nothing for the old name: preflight refused it.
    mission = small_mission(vehicles=2)
    mission = replace(mission, link=replace(mission.link, gcs_sysid=200))
    outcome, truth = await fly_with_stub(mission, tmp_path, autopilot="ardupilot-4.7")
    assert outcome.status == "completed" and outcome.covered == outcome.n_hotspots
    assert_all_down(truth)
    (run,) = read_metrics(tmp_path)["runs"]
    for v, t in zip(run["vehicles"], truth, strict=True):
        changed = {c["name"]: c for c in v["params_changed"]}
        assert changed["MAV_GCS_SYSID"]["old"] == 255.0, changed
        assert changed["MAV_GCS_SYSID"]["new"] == 200.0, changed
        assert t["params"]["MAV_GCS_SYSID"] == 200.0 and "SYSID_MYGCS" not in t["params"]


@pytest.mark.parametrize("autopilot", ["ardupilot", "px4"])
async def test_check_refuses_every_vehicle_at_the_defaults_with_its_line(
    autopilot: str, tmp_path: Path
) -> None:
    mission = _with_safety(small_mission(vehicles=2), vehicle_params="check")
    port = free_udp_port()
    async with open_stub(
        vehicles=2,
        autopilot=autopilot,
        gcs=f"udpout:127.0.0.1:{port}",
        speedup=10.0,
        fast_boot=True,
        home=home_of(mission),
    ) as stub:
        options = FlyOptions(
            connect=(f"udpin:127.0.0.1:{port}",), speedup=10.0, out_dir=tmp_path, quiet=True
        )
        with pytest.raises(MissionFailedError, match="preflight: no vehicle left to fly"):
            await fly(mission, options)
        truth = [await stub.query(s) for s in stub.sysids]
    assert not any(t["armed"] for t in truth)
    (run,) = read_metrics(tmp_path)["runs"]
    wanted = (
        "FS_GCS_ENABLE is 0, needs 1 (RTL), 3 (SmartRTL or RTL), 6 (DO_LAND_START or RTL)"
        if autopilot == "ardupilot"
        else "NAV_DLL_ACT is 0, needs 2 (Return)"
    )
    for v in run["vehicles"]:
        assert v["role"] == "refused" and v["params_changed"] == [], v
        (line,) = v["failsafes"]
        assert "not armed: " in line and wanted in line, line
    # check changes nothing on the vehicle.
    defaults = (
        {"FS_GCS_ENABLE": 0.0, "BATT_FS_LOW_ACT": 0.0, "RTL_ALT": 1500.0}
        if autopilot == "ardupilot"
        else {"NAV_DLL_ACT": 0.0, "COM_OBL_RC_ACT": 0.0, "COM_DL_LOSS_T": 10.0}
    )
    for t in truth:
        assert {name: t["params"][name] for name in defaults} == defaults


async def test_cruise_speed_is_acknowledged_flown_and_the_parameters_restored(
    tmp_path: Path,
) -> None:
    mission = _with_safety(small_mission(vehicles=2, cruise_speed_mps=4.0), restore_params=True)
    speeds: list[float] = []

    async def watch(stub: Stub) -> None:
        await wait_surveying(stub, 1)
        for _ in range(40):
            t = await stub.query(1)
            if not t["in_air"] or t["mode"] != "GUIDED":
                break
            assert t["changed_speed_m_s"] == 4.0 and t["speed_limit_m_s"] == 4.0, t
            speeds.append(math.hypot(*t["vel_ned_m_s"][:2]))
            await asyncio.sleep(0.1)

    outcome, truth = await fly_with_stub(mission, tmp_path, during=watch)
    assert outcome.status == "completed"
    assert_all_down(truth)
    assert len(speeds) > 10 and max(speeds) <= 4.0 + 0.3, speeds
    (run,) = read_metrics(tmp_path)["runs"]
    for v, t in zip(run["vehicles"], truth, strict=True):
        changed = {c["name"]: c for c in v["params_changed"]}
        assert changed["FS_GCS_ENABLE"] == {"name": "FS_GCS_ENABLE", "old": 0.0, "new": 1.0,
                                            "restored": True}  # fmt: skip
        assert all(c["restored"] for c in changed.values()), changed
        assert t["params"]["FS_GCS_ENABLE"] == 0.0 and t["params"]["RTL_ALT"] == 1500.0
