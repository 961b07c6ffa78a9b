"""The GCS as the operator runs it: `python -m bee_gcs fly` as a subprocess, signals, kills."""

from __future__ import annotations

import asyncio
import json
import os
import signal
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from bee_gcs.flight import FlyOptions, fly
from bee_gcs.geo import wgs84_to_cell
from bee_gcs.link.router import Router, RouterParams
from bee_gcs.link.transport import open_transport
from bee_gcs.mission import LinkSettings
from bee_gcs.mission_file import load_mission
from bee_gcs.model import MissionClock
from sitl_stub.process import Stub, free_udp_port, open_stub
from tests.flight.helpers import ROOT, read_metrics, small_mission, until
from tests.flight.test_fly import home_of, wait_surveying

pytestmark = pytest.mark.slow

SMALL = ROOT / "missions" / "small-sitl.yaml"


async def start_gcs(*args: str) -> asyncio.subprocess.Process:
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return await asyncio.create_subprocess_exec(
        sys.executable, "-m", "bee_gcs", "fly", *args,
        stdin=asyncio.subprocess.DEVNULL, stdout=asyncio.subprocess.PIPE,
        stderr=asyncio.subprocess.PIPE, env=env,
    )  # fmt: skip


async def wait_for_line(proc: asyncio.subprocess.Process, text: str) -> list[str]:
    """Read the GCS's log (stderr) until a line contains `text`."""
    assert proc.stderr is not None
    lines = []
    async with asyncio.timeout(60):
        while line := (await proc.stderr.readline()).decode():
            lines.append(line)
            if text in line:
                return lines
    raise AssertionError(f"{text!r} never logged:\n{''.join(lines)}")


@pytest.mark.parametrize("signals", [1, 2])
async def test_sigint_brings_everyone_down_and_exits_130(signals: int, tmp_path: Path) -> None:
    # 5x: at 10x a loaded machine's stall can pass for a lost link, and a lost vehicle is
    # (rightly) not waited for, which is not what this test is about.
    gcs = await start_gcs(str(SMALL), "--sitl", "--speedup", "5", "--out", str(tmp_path), "--quiet")
    await wait_for_line(gcs, "phase survey")
    gcs.send_signal(signal.SIGINT)
    if signals == 2:
        await wait_for_line(gcs, "every vehicle comes home")
        gcs.send_signal(signal.SIGINT)
    async with asyncio.timeout(60):
        _, err = await gcs.communicate()
    assert gcs.returncode == 130, err.decode()
    (run,) = read_metrics(tmp_path)["runs"]
    assert run["status"] == "aborted"
    if signals == 1:  # waited for everyone: all down
        assert all(v["landed_state"] == "on_ground" and not v["armed"] for v in run["vehicles"]), (
            run["vehicles"]
        )
        stub_log = (tmp_path / "sitl.log").read_text()
        for step in ("starting", "ready", "stopping", "stopped"):
            assert f"SITL stub {step}" in stub_log, stub_log
    else:  # exited at once, with RTL sent to every vehicle
        assert "RTL sent" in run["reason"]


@pytest.mark.parametrize("autopilot", ["ardupilot", "px4"])
@pytest.mark.timeout(480)  # its own deadlines pass the suite's 120 s default
async def test_gcs_killed_vehicles_fail_safe_home(autopilot: str, tmp_path: Path) -> None:
    """kill -9 mid-survey, the stub at the autopilots' own defaults (ArduCopter
    FS_GCS_ENABLE 0, PX4 NAV_DLL_ACT 0, which would leave them hovering): every vehicle
    comes home and lands by itself, because preflight set its failsafes."""
    mission = load_mission(SMALL)
    port = free_udp_port()
    async with open_stub(
        vehicles=mission.vehicles.count, autopilot=autopilot, gcs=f"udpout:127.0.0.1:{port}",
        speedup=5.0, fast_boot=True, home=home_of(mission),
    ) as stub:  # fmt: skip
        gcs = await start_gcs(
            str(SMALL), "--connect", f"udpin:127.0.0.1:{port}", "--speedup", "5",
            "--out", str(tmp_path), "--quiet",
        )  # fmt: skip
        await wait_surveying(stub, 1)
        gcs.kill()
        await gcs.wait()
        killed_s = (await stub.query(1))["sim_time_s"]
        homeward = {"RTL", "AUTO.RTL"}
        turned = await until(
            lambda: asyncio.gather(*(stub.query(s) for s in stub.sysids)),
            lambda truths: all(t["mode"] in homeward for t in truths),
            every_s=0.1,
        )
        # Within FS_GCS_TIMEOUT / COM_DL_LOSS_T (safety.gcs_loss_s, 5 s) and a few seconds.
        assert max(t["sim_time_s"] for t in turned) - killed_s < mission.safety.gcs_loss_s + 3.0
        assert all(t["failsafe"] in ("gcs", "offboard_lost") for t in turned), turned
        truth = await until(
            lambda: asyncio.gather(*(stub.query(s) for s in stub.sysids)),
            lambda truths: all(t["landed"] and not t["armed"] for t in truths),
            timeout_s=120.0,
            every_s=0.2,
        )
    assert all(t["mode"] in ("RTL", "LAND", "AUTO.RTL", "AUTO.LAND") for t in truth), truth
    # They came home: back at their launch points.
    assert all(abs(t["north_m"]) < 3.0 for t in truth), truth


async def test_signing_ignores_unsigned_commands(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("BEE_TEST_KEY", "correct horse battery staple")
    mission = small_mission(vehicles=2)
    mission = replace(mission, link=LinkSettings(signing_key_env="BEE_TEST_KEY"))
    port = free_udp_port()
    async with open_stub(
        vehicles=2, gcs=f"udpout:127.0.0.1:{port}", speedup=10.0, fast_boot=True,
        home=home_of(mission), extra_args=("--signing-key", "correct horse battery staple"),
    ) as stub:  # fmt: skip

        async def intrude(stub: Stub) -> None:
            await wait_surveying(stub, 1)
            out = _Capture()
            rogue = mavlink.MAVLink(out, srcSystem=200, srcComponent=1)
            loop = asyncio.get_running_loop()
            transport, _ = await loop.create_datagram_endpoint(
                asyncio.DatagramProtocol, local_addr=("127.0.0.1", 0)
            )
            host, vport = stub.endpoint(1).rsplit(":", 1)
            land = mavlink.MAVLink_command_long_message(1, 1, 176, 0, 1, 9, 0, 0, 0, 0, 0)
            spoof = mavlink.MAVLink_heartbeat_message(2, 3, 0, 9, 4, 3)
            for _ in range(5):
                rogue.send(land)
                transport.sendto(out.frame, (host, int(vport)))  # to the vehicle
                spoof_out = _Capture()
                mavlink.MAVLink(spoof_out, srcSystem=1, srcComponent=1).send(spoof)
                transport.sendto(spoof_out.frame, ("127.0.0.1", port))  # to the GCS as sysid 1
                await asyncio.sleep(0.05)
            transport.close()

        options = FlyOptions(
            connect=(f"udpin:127.0.0.1:{port}",), speedup=10.0, out_dir=tmp_path, quiet=True
        )
        async with asyncio.TaskGroup() as tg:
            flight = tg.create_task(fly(mission, options), name="test.fly")
            tg.create_task(intrude(stub), name="test.intrude")
        truth = await stub.query(1)
    outcome = flight.result()
    assert outcome.status == "completed" and outcome.covered == outcome.n_hotspots
    assert truth["rejected_unsigned"] >= 5
    (v1,) = [v for v in outcome.vehicles if v.sysid == 1]
    assert not v1.failsafes  # never landed by the intruder, never confused by the spoof
    # The spoofed frames were dropped and counted by their source, which is not the
    # vehicle's: a stranger cannot even dent a vehicle's link quality.
    run = json.loads((tmp_path / "metrics.json").read_text())["runs"][0]
    rejected = run["signing_rejected"]  # {"URL ADDRESS": frames}
    spoofs = {src: n for src, n in rejected.items() if not src.endswith(" " + stub.endpoint(1))}
    assert sum(spoofs.values()) >= 5, rejected


class _Capture:
    frame = b""

    def write(self, b: bytes) -> None:
        self.frame = bytes(b)


async def test_vehicles_with_their_own_local_origins_are_placed_in_the_grid() -> None:
    mission = small_mission(vehicles=3)
    port = free_udp_port()
    async with open_stub(
        vehicles=3, gcs=f"udpout:127.0.0.1:{port}", speedup=10.0, fast_boot=True,
        home=home_of(mission), spacing_m=40.0,
    ) as stub, open_transport(f"udpin:127.0.0.1:{port}") as transport:  # fmt: skip
        router = Router(RouterParams(max_vehicles=3), [transport], clock=MissionClock(speedup=10.0))
        task = asyncio.create_task(router.run(), name="test.router")
        async with asyncio.timeout(30):
            while len(router.vehicles) < 3:
                router.new_vehicle.clear()
                await router.new_vehicle.wait()
            for link in router.vehicles.values():
                await link.request_interval("GLOBAL_POSITION_INT", 5.0)
                await link.wait_for(lambda s: s.lat_deg is not None, timeout_s=30.0)
        truth = {s: await stub.query(s) for s in stub.sysids}
        task.cancel()
        with pytest.raises(asyncio.CancelledError):
            await task
    for sysid, link in router.vehicles.items():
        s = link.state
        assert s.lat_deg is not None and s.lon_deg is not None
        xy = wgs84_to_cell(mission, s.lat_deg, s.lon_deg)
        t = truth[sysid]
        # Every vehicle is at the origin of its own local frame...
        assert np.allclose(t["local_ned_m"], 0.0, atol=0.5)
        # ...yet each lands in its own grid cell, 40 m (4 cells) from its neighbour.
        expected = np.asarray(mission.start) + np.array([t["east_m"], t["north_m"]]) / 10.0
        assert np.allclose(xy, expected, atol=0.1), (sysid, xy, expected)
    xs = sorted(
        float(wgs84_to_cell(mission, v.state.lat_deg, v.state.lon_deg)[0])  # type: ignore[arg-type]
        for v in router.vehicles.values()
    )
    assert np.allclose(np.diff(xs), 4.0, atol=0.1)


async def test_a_serial_device_that_is_not_there_is_bad_input(tmp_path: Path) -> None:
    out = tmp_path / "out"
    gcs = await start_gcs(
        str(SMALL), "--connect", "serial:/dev/nonexistent:57600", "--out", str(out), "--quiet"
    )
    async with asyncio.timeout(60):
        _, err = await gcs.communicate()
    lines = err.decode().strip().splitlines()
    assert gcs.returncode == 2, err.decode()
    assert len(lines) == 1 and "no such serial device /dev/nonexistent" in lines[0], lines
    assert not out.exists()
