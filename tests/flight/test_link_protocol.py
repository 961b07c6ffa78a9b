"""MAVLink versions and sysid conflicts in a real flight, with the stub's own faults.

The stub as a process: a MAVLink 1-only vehicle (`--mavlink1`, it drops every
MAVLink 2 frame), and a second vehicle claiming a used sysid (`--duplicate-sysid`:
its own socket on UDP, a second sequence stream on one TCP connection).
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import pytest

from bee_gcs.errors import MissionFailedError
from bee_gcs.flight import FlyOptions, fly
from bee_gcs.mission import LinkSettings
from sitl_stub.process import open_stub
from tests.flight.helpers import free_udp_port, small_mission
from tests.flight.test_fly import assert_all_down, fly_with_stub, home_of

pytestmark = pytest.mark.slow

_PASSPHRASE = "correct horse battery staple"


async def test_a_mavlink1_vehicle_flies_the_small_mission(tmp_path: Path) -> None:
    mission = small_mission(vehicles=2)
    outcome, truth = await fly_with_stub(mission, tmp_path, extra_args=("--mavlink1", "1"))
    assert outcome.status == "completed" and outcome.covered == outcome.n_hotspots
    assert_all_down(truth)
    one = truth[0]  # sysid 1
    assert one["mavlink1"] and one["rejected_v2"] == 0  # we never spoke MAVLink 2 to it


async def test_signing_refuses_a_mavlink1_vehicle_before_takeoff(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("BEE_TEST_KEY", _PASSPHRASE)
    mission = small_mission(vehicles=2)
    mission = replace(mission, link=LinkSettings(signing_key_env="BEE_TEST_KEY"))
    with pytest.raises(MissionFailedError) as refused:
        await fly_with_stub(
            mission, tmp_path, extra_args=("--signing-key", _PASSPHRASE, "--mavlink1", "2")
        )
    reason = str(refused.value)
    assert reason.startswith("connect: sysid 2 on udpin:127.0.0.1:")
    assert "speaks only MAVLink 1, and signing needs MAVLink 2" in reason


@pytest.mark.parametrize("tcp", [False, True], ids=["udp", "tcp"])
async def test_the_stubs_duplicate_sysid_is_refused_before_takeoff(
    tcp: bool, tmp_path: Path
) -> None:
    mission = small_mission(vehicles=2)
    port = free_udp_port()
    where = {"listen": "tcp:127.0.0.1:0"} if tcp else {"gcs": f"udpout:127.0.0.1:{port}"}
    async with open_stub(
        vehicles=2,
        speedup=10.0,
        fast_boot=True,
        home=home_of(mission),
        extra_args=("--duplicate-sysid", "1"),
        **where,  # type: ignore[arg-type]
    ) as stub:
        connect = (
            tuple(endpoint for _, endpoint in stub.vehicles)
            if tcp
            else (f"udpin:127.0.0.1:{port}",)
        )
        options = FlyOptions(connect=connect, speedup=10.0, out_dir=tmp_path, quiet=True)
        with pytest.raises(MissionFailedError) as refused:
            await fly(mission, options)
        truth = [await stub.query(s) for s in stub.sysids]
    reason = str(refused.value)
    assert "sysid 1 on " in reason and "claimed by two sources" in reason
    if tcp:
        assert "(a second sequence stream)" in reason
    assert not any(t["armed"] for t in truth)
