"""`sitl-stub` refuses every bad argument with one line naming the flag (exit 2), and
logs its lifecycle at INFO on stderr."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from sitl_stub.process import open_stub
from tests.stub.conftest import HOME, open_udp_gcs, wait_state

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize(
    ("args", "flag"),
    [
        (["--listen", "udp:1.2.3.4"], "--listen"),
        (["--listen", "tcp:127.0.0.1:http"], "--listen"),
        (["--gcs", "udpout:127.0.0.1"], "--gcs"),
        (["--gcs", "udpout:127.0.0.1:70000"], "--gcs"),
        (["--gcs", "tcp:127.0.0.1:5760"], "--gcs"),
        (["--vehicles", "0"], "--vehicles"),
        (["--vehicles", "two"], "--vehicles"),
        (["--sysid-base", "256"], "--sysid-base"),
        (["--autopilot", "inav"], "--autopilot"),
        (["--home", "1,2"], "--home"),
        (["--home=95,0,0"], "--home"),
        (["--speedup", "0"], "--speedup"),
        (["--speedup", "nan"], "--speedup"),
        (["--spacing", "-1"], "--spacing"),
        (["--seed", "-3"], "--seed"),
        (["--loss-pct", "120"], "--loss-pct"),
        (["--latency-ms", "-5"], "--latency-ms"),
        (["--param", "FS_GCS_TIMEOUT"], "--param"),
        (["--param", "FS_GCS_TIMEOUT=soon"], "--param"),
        (["--param", "NO_SUCH_PARAM=1"], "--param"),
        (["--signing-key", ""], "--signing-key"),
        (["--silence", "1:2"], "--silence"),
        (["--crash", "x:1"], "--crash"),
        (["--crash", "7:1"], "--crash"),
        (["--gps-glitch", "1:2:3"], "--gps-glitch"),
        (["--battery-drain", "1:0:-2"], "--battery-drain"),
        (["--pilot", "1"], "--pilot"),
        (["--pilot", "1:0:5:WARP"], "--pilot"),
        (["--silence-on-return", "1:2:3"], "--silence-on-return"),
        (["--mavlink1", "300"], "--mavlink1"),
        (["--duplicate-sysid", "0"], "--duplicate-sysid"),
        (["--stall", "1:2:3"], "--stall"),
        (["--stall", "0:2"], "--stall"),
        (["--log-level", "chatty"], "--log-level"),
        (["--gcs", "udpout:127.0.0.1:14550", "--listen", "tcp:127.0.0.1:0"], "--listen"),
        (["--vehicels", "2"], "--vehicels"),
    ],
)
def test_bad_argument_gets_one_line_naming_the_flag_and_exit_2(args: list[str], flag: str) -> None:
    done = subprocess.run(
        [sys.executable, "-m", "sitl_stub", *args],
        cwd=ROOT, capture_output=True, text=True, timeout=30, check=False,
    )  # fmt: skip
    assert done.returncode == 2, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1, done.stderr
    assert lines[0].startswith("sitl-stub: ") and flag in lines[0], lines[0]
    assert done.stdout == ""


def test_address_in_use_names_the_flag() -> None:
    import socket

    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        done = subprocess.run(
            [sys.executable, "-m", "sitl_stub", "--listen", f"tcp:127.0.0.1:{port}"],
            cwd=ROOT, capture_output=True, text=True, timeout=30, check=False,
        )  # fmt: skip
    assert done.returncode == 2
    assert done.stderr.strip().splitlines() == [done.stderr.strip()]
    assert "--listen" in done.stderr and "Traceback" not in done.stderr


async def test_lifecycle_is_logged_at_info(tmp_path: Path) -> None:
    log_path = tmp_path / "sitl.log"
    with log_path.open("wb") as log_file:
        async with open_udp_gcs() as gcs, open_stub(
            vehicles=2, gcs=f"udpout:127.0.0.1:{gcs.port}", speedup=5.0, fast_boot=True,
            home=HOME, stderr=log_file,
        ) as stub:  # fmt: skip
            await wait_state(stub, 2, lambda s: s["position_ok"])
            await stub.fault(1, "pilot")
            await wait_state(stub, 1, lambda s: s["rc_present"])
    text = log_path.read_text()
    for fragment in (
        "started: 2 ardupilot vehicles",
        "vehicle 1 at 127.0.0.1:",
        "vehicle 2 ready",
        "fault pilot on 1",
        "pilot switches",
        "stopped at",
    ):
        assert fragment in text, text
