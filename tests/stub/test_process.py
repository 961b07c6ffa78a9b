"""The stub as a process: endpoints, the ready line, the control channel, clean exit."""

from __future__ import annotations

import asyncio
import signal
import socket
import sys
from pathlib import Path

import pytest

from sitl_stub.process import StubError, free_udp_port, free_udp_ports, open_stub
from tests.stub.conftest import HOME, open_tcp_gcs, open_udp_gcs


async def test_open_stub_yields_one_udp_endpoint_per_vehicle_and_they_heartbeat() -> None:
    async with open_udp_gcs() as gcs, open_stub(
        vehicles=3, autopilot="px4", gcs=f"udpout:127.0.0.1:{gcs.port}", speedup=5.0,
        fast_boot=True, home=HOME, sysid_base=7,
    ) as stub:  # fmt: skip
        assert [sysid for sysid, _ in stub.vehicles] == [7, 8, 9]
        assert len({ep for _, ep in stub.vehicles}) == 3
        await gcs.wait_for(lambda: all(gcs.latest[s].get("HEARTBEAT") for s in (7, 8, 9)))
        # Each vehicle speaks from the source address the stub announced.
        assert {f"{k[0]}:{k[1]}" for k in gcs._where.values()} == {ep for _, ep in stub.vehicles}


def test_picked_ports_cannot_be_handed_out_to_a_socket_bound_to_port_0() -> None:
    # A test picks a port, starts the stub (whose vehicle sockets bind to port 0), then
    # binds the port: a pick from the ephemeral range could be taken in between.
    low = int(Path("/proc/sys/net/ipv4/ip_local_port_range").read_text().split()[0])
    ports = free_udp_ports(50)
    assert len(set(ports)) == 50 and all(p < low for p in ports)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", ports[0]))  # and each one is free to bind


async def test_tcp_listen_gives_each_vehicle_its_own_port() -> None:
    async with open_stub(vehicles=2, listen="tcp:127.0.0.1:0", fast_boot=True, home=HOME) as stub:
        endpoints = [ep for _, ep in stub.vehicles]
        assert all(ep.startswith("tcp:127.0.0.1:") for ep in endpoints)
        async with open_tcp_gcs(endpoints) as gcs:
            await gcs.wait_for(
                lambda: gcs.latest[1].get("HEARTBEAT") and gcs.latest[2].get("HEARTBEAT")
            )


async def test_vehicles_spawn_in_a_row_spacing_apart_around_home() -> None:
    async with open_stub(
        vehicles=3, gcs=f"udpout:127.0.0.1:{free_udp_port()}", home=HOME, spacing_m=10.0
    ) as stub:
        states = [await stub.query(s) for s in stub.sysids]
    easts = [s["east_m"] for s in states]
    assert easts == pytest.approx([-10.0, 0.0, 10.0])
    assert all(s["alt_m"] == 0.0 and not s["armed"] for s in states)
    assert states[1]["lat_deg"] == pytest.approx(HOME[0])
    assert states[1]["lon_deg"] == pytest.approx(HOME[1])


async def test_unknown_fault_is_refused_with_a_reason() -> None:
    async with open_stub(gcs=f"udpout:127.0.0.1:{free_udp_port()}", home=HOME) as stub:
        with pytest.raises(StubError, match="unknown fault"):
            await stub.fault(1, "meteor")


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
async def test_cli_exits_cleanly_on_signal(sig: signal.Signals) -> None:
    proc = await asyncio.create_subprocess_exec(
        sys.executable, "-m", "sitl_stub", "--vehicles", "2",
        "--gcs", f"udpout:127.0.0.1:{free_udp_port()}",
        stdout=asyncio.subprocess.PIPE, stdin=asyncio.subprocess.DEVNULL,
    )  # fmt: skip
    assert proc.stdout is not None
    lines = [(await proc.stdout.readline()).decode() for _ in range(3)]
    assert lines[0].startswith("VEHICLE sysid=1 endpoint=127.0.0.1:")
    assert lines[2].startswith("READY vehicles=2")
    proc.send_signal(sig)
    async with asyncio.timeout(10):
        assert await proc.wait() == 0


async def test_more_vehicles_than_sysids_wrap_round_and_still_run() -> None:
    async with open_stub(
        vehicles=260, gcs=f"udpout:127.0.0.1:{free_udp_port()}", home=HOME, sysid_base=250
    ) as stub:
        sysids = [sysid for sysid, _ in stub.vehicles]
        assert sysids[:7] == [250, 251, 252, 253, 254, 255, 1]
        assert len({ep for _, ep in stub.vehicles}) == 260
        assert (await stub.stats())["vehicles"] == 260
