"""MAVProxy, driven through its stdin as an operator would type, flies the ArduPilot
dialect; the effect is checked from the stub's true state."""

from __future__ import annotations

import asyncio
import shutil
import sys
from pathlib import Path

import pytest

from sitl_stub.process import open_stub
from tests.stub.conftest import HOME, wait_state

pytestmark = pytest.mark.slow
# The test extra installs MAVProxy next to this interpreter; a missing one fails the test.
MAVPROXY = shutil.which("mavproxy.py") or str(Path(sys.executable).parent / "mavproxy.py")


async def test_mavproxy_sets_guided_arms_and_takes_off(tmp_path: Path) -> None:
    async with open_stub(listen="tcp:127.0.0.1:0", speedup=2.0, fast_boot=True, home=HOME) as stub:
        proc = await asyncio.create_subprocess_exec(
            sys.executable, MAVPROXY, f"--master={stub.endpoint(1)}",
            f"--state-basedir={tmp_path}", "--default-modules=mode,arm,cmdlong,param",
            stdin=asyncio.subprocess.PIPE, stdout=asyncio.subprocess.PIPE,
            stderr=asyncio.subprocess.STDOUT,
        )  # fmt: skip
        assert proc.stdin is not None and proc.stdout is not None
        seen: list[str] = []

        async def expect(fragment: str, timeout_s: float = 15.0) -> None:
            assert proc.stdout is not None
            async with asyncio.timeout(timeout_s):
                while not any(fragment in line for line in seen):
                    seen.append((await proc.stdout.readline()).decode(errors="replace"))

        async def type_line(line: str) -> None:
            assert proc.stdin is not None
            proc.stdin.write(line.encode() + b"\n")
            await proc.stdin.drain()

        try:
            await expect("Mode STABILIZE")
            await wait_state(stub, 1, lambda s: s["position_ok"])
            await type_line("mode guided")
            await expect("Mode GUIDED")
            await type_line("arm throttle")
            await expect("ARMED")
            await type_line("takeoff 10")
            await expect("NAV_TAKEOFF: ACCEPTED")
            state = await wait_state(stub, 1, lambda s: s["alt_m"] > 9.5, timeout_s=20)
            assert state["mode"] == "GUIDED" and state["armed"]
        finally:
            proc.stdin.close()
            if proc.returncode is None:
                proc.terminate()
            try:
                async with asyncio.timeout(10):
                    await proc.wait()
            except TimeoutError:
                proc.kill()
                await proc.wait()
