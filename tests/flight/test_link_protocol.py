"""MAVLink versions and sysid conflicts in a real flight, with the stub's own faults.

The stub as a process: a MAVLink 1-only vehicle (`--mavlink1`, it drops every
MAVLink 2 frame), and a second vehicle claiming a used sysid (`--duplicate-sysid`:
its own socket on UDP, a second sequence stream on one TCP connection).
"""

from __future__ import annotations

import re
from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest

from bee_gcs.errors import MissionFailedError
from bee_gcs.flight import FlyOptions, fly
from bee_gcs.mission import LinkSettings, Mission
from sitl_stub.process import Stub, free_udp_port, open_stub
from tests.flight.helpers import small_mission
from tests.flight.test_fly import assert_all_down, fly_with_stub, home_of, wait_surveying

pytestmark = pytest.mark.slow

_PASSPHRASE = "correct horse battery staple"


async def test_a_mavlink1_vehicle_flies_the_small_mission(tmp_path: Path) -> None:
    mission = small_mission(vehicles=2)
    outcome, truth = await fly_with_stub(mission, tmp_path, extra_args=("--mavlink1", "1"))
    assert outcome.status == "completed" and outcome.covered == outcome.n_hotspots
    assert_all_down(truth)
    one = truth[0]  # sysid 1
    assert one["mavlink1"] and one["rejected_v2"] == 0  # we never spoke MAVLink 2 to it


async def test_with_signing_a_mavlink1_vehicle_is_never_heard_and_connect_says_why(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Its unsigned frames decide nothing (anyone could send them): dropped and counted."""
    monkeypatch.setenv("BEE_TEST_KEY", _PASSPHRASE)
    mission = small_mission(vehicles=2)
    mission = replace(mission, link=LinkSettings(signing_key_env="BEE_TEST_KEY"))
    mission = replace(mission, timeouts=replace(mission.timeouts, connect_s=20.0))
    reason, truth = await _refused(
        mission, tmp_path, "--signing-key", _PASSPHRASE, "--mavlink1", "2"
    )
    assert reason.startswith("connect: timed out after 20 s: heard 1 of 2 vehicles"), reason
    assert re.search(
        r"unsigned or badly signed frames from udpin:127\.0\.0\.1:\d+ 127\.0\.0\.1:\d+ "
        r"claiming sysid 2 dropped \(MAVLink 1 only\? signing needs MAVLink 2\)",
        reason,
    ), reason
    assert not any(t["armed"] for t in truth)


async def test_the_stubs_duplicate_sysid_is_refused_before_takeoff(tmp_path: Path) -> None:
    """On UDP the second vehicle talks from its own socket: another address."""
    mission = small_mission(vehicles=2)
    reason, truth = await _refused(mission, tmp_path, "--duplicate-sysid", "1")
    assert re.match(r"(connect|preflight|takeoff): sysid 1 on udpin:127\.0\.0\.1:", reason)
    assert "claimed by two sources" in reason
    assert not any(t["armed"] for t in truth)


async def test_a_second_sequence_stream_on_one_tcp_link_is_quarantined(tmp_path: Path) -> None:
    """On TCP the stub interleaves the second vehicle's frames on the first one's stream."""
    mission = small_mission(vehicles=3)

    async def duplicate(stub: Stub) -> None:
        await wait_surveying(stub, 1)
        await stub.fault(1, "duplicate")

    outcome, _ = await fly_with_stub(mission, tmp_path, tcp=True, during=duplicate)
    assert outcome.covered == outcome.n_hotspots  # the others covered its share
    one = next(v for v in outcome.vehicles if v.sysid == 1)
    assert any(
        "quarantined: sysid 1 on tcp:127.0.0.1:" in f and "(a second sequence stream)" in f
        for f in one.failsafes
    ), one.failsafes
    others = [v for v in outcome.vehicles if v.sysid != 1]
    assert sorted(v.sysid for v in others) == [2, 3]  # one TCP link each: ids are sysids
    assert all(v.landed == "on_ground" and not v.armed for v in others)


async def _refused(
    mission: Mission, out_dir: Path, *stub_args: str
) -> tuple[str, list[dict[str, Any]]]:
    """Fly against a UDP stub started with `stub_args`: the refusal, and the vehicles' truth."""
    port = free_udp_port()
    async with open_stub(
        vehicles=mission.vehicles.count,
        gcs=f"udpout:127.0.0.1:{port}",
        speedup=10.0,
        fast_boot=True,
        home=home_of(mission),
        extra_args=stub_args,
    ) as stub:
        options = FlyOptions(
            connect=(f"udpin:127.0.0.1:{port}",), speedup=10.0, out_dir=out_dir, quiet=True
        )
        with pytest.raises(MissionFailedError) as refused:
            await fly(mission, options)
        truth = [await stub.query(s) for s in stub.sysids]
    return str(refused.value), truth
