"""Run the stub as a separate process from a test: `async with open_stub(...) as stub:`.

The child is `python -m sitl_stub`; its stdout lines give the endpoints and the ready
signal, then carry JSON replies to the requests we write to its stdin (query, fault).
"""

from __future__ import annotations

import asyncio
import contextlib
import itertools
import json
import os
import random
import socket
import sys
from collections.abc import AsyncIterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

_ROOT = str(Path(__file__).resolve().parent.parent)  # so the child imports this sitl_stub
_LOWEST_PICKED = 20000  # free_udp_ports: above the well-known and most registered services


def free_udp_ports(n: int) -> list[int]:
    """`n` different loopback UDP ports, free now, for `gcs="udpout:..."` and a later bind.

    Taken below the kernel's ephemeral range: a port from it (bind to port 0) can be
    handed to the next socket that binds to port 0, such as the stub's own vehicle
    sockets, before the test binds it. Held open together while picked, so none repeats.
    """
    return _free_ports(n, socket.SOCK_DGRAM)


def free_udp_port() -> int:
    """One loopback UDP port free now (see `free_udp_ports`)."""
    (port,) = _free_ports(1, socket.SOCK_DGRAM)
    return port


def free_tcp_port() -> int:
    """One loopback TCP port free now, below the range outgoing connections take ports from."""
    (port,) = _free_ports(1, socket.SOCK_STREAM)
    return port


def _free_ports(n: int, kind: socket.SocketKind) -> list[int]:
    low = _ephemeral_low()
    rng = random.Random()  # not the run's seed: which free port it is changes nothing
    with contextlib.ExitStack() as stack:
        ports: list[int] = []
        while len(ports) < n:
            port = rng.randrange(_LOWEST_PICKED, low)
            s = stack.enter_context(socket.socket(socket.AF_INET, kind))
            try:
                s.bind(("127.0.0.1", port))
            except OSError:
                continue
            ports.append(port)
        return ports


def _ephemeral_low() -> int:
    """The first port the kernel hands out for port 0 (Linux: ip_local_port_range)."""
    try:
        text = Path("/proc/sys/net/ipv4/ip_local_port_range").read_text(encoding="ascii")
        low = int(text.split()[0])
    except (OSError, ValueError, IndexError):
        low = 32768  # Linux's default; other systems use 49152 and up
    return max(low, _LOWEST_PICKED + 1024)


class StubError(RuntimeError):
    """The stub process failed to start, died, or refused a control request."""


@dataclass
class Stub:
    """A running stub process."""

    vehicles: tuple[tuple[int, str], ...]
    process: asyncio.subprocess.Process
    _ids: itertools.count[int] = field(default_factory=itertools.count)
    _waiting: dict[int, asyncio.Future[Any]] = field(default_factory=dict)

    @property
    def sysids(self) -> tuple[int, ...]:
        return tuple(sysid for sysid, _ in self.vehicles)

    def endpoint(self, sysid: int) -> str:
        return dict(self.vehicles)[sysid]

    async def _request(self, request: dict[str, Any], timeout_s: float) -> Any:
        request_id = next(self._ids)
        future: asyncio.Future[Any] = asyncio.get_running_loop().create_future()
        self._waiting[request_id] = future
        stdin = self.process.stdin
        assert stdin is not None
        try:
            stdin.write((json.dumps({"id": request_id, **request}) + "\n").encode())
            await stdin.drain()
            async with asyncio.timeout(timeout_s):
                return await future
        finally:
            self._waiting.pop(request_id, None)

    async def query(self, sysid: int, *, timeout_s: float = 5.0) -> dict[str, Any]:
        """The vehicle's true state (mode, armed, lat_deg, lon_deg, alt_m, ...)."""
        result: dict[str, Any] = await self._request({"op": "query", "sysid": sysid}, timeout_s)
        return result

    async def fault(
        self, sysid: int, kind: str, *, timeout_s: float = 5.0, **kw: Any
    ) -> dict[str, Any]:
        """Inject a fault now (sysid 0: every vehicle); see sitl_stub.faults.Fault and
        docs/STUB.md. Returns `{"applied": kind, "sim_s": ...}`, and for `duplicate` the
        new vehicle's `endpoint`."""
        result: dict[str, Any] = await self._request(
            {"op": "fault", "sysid": sysid, "kind": kind, **kw}, timeout_s
        )
        return result

    async def stats(self, *, timeout_s: float = 5.0) -> dict[str, Any]:
        result: dict[str, Any] = await self._request({"op": "stats"}, timeout_s)
        return result

    async def read_replies(self) -> None:
        """Resolve request futures from the child's stdout until it closes."""
        stdout = self.process.stdout
        assert stdout is not None
        while line := await stdout.readline():
            try:
                reply = json.loads(line)
            except ValueError:
                continue
            future = self._waiting.get(reply.get("id"))
            if future is None or future.done():
                continue
            if reply.get("ok"):
                future.set_result(reply.get("result"))
            else:
                future.set_exception(StubError(str(reply.get("error"))))
        for future in self._waiting.values():
            if not future.done():
                future.set_exception(StubError("stub process exited"))


def stub_args(
    *,
    vehicles: int,
    autopilot: str,
    gcs: str | None,
    listen: str | None,
    speedup: float,
    fast_boot: bool,
    home: tuple[float, float, float] | None,
    spacing_m: float,
    seed: int,
    sysid_base: int,
    extra_args: Sequence[str],
) -> list[str]:
    args = ["--vehicles", str(vehicles), "--autopilot", autopilot, "--speedup", str(speedup)]
    args += ["--spacing", str(spacing_m), "--seed", str(seed), "--sysid-base", str(sysid_base)]
    if listen is not None:
        args += ["--listen", listen]
    elif gcs is not None:
        args += ["--gcs", gcs]
    if home is not None:
        args.append("--home=" + ",".join(str(x) for x in home))
    if fast_boot:
        args.append("--fast-boot")
    return args + list(extra_args)


@contextlib.asynccontextmanager
async def open_stub(
    *,
    vehicles: int = 1,
    autopilot: str = "ardupilot",
    gcs: str | None = None,
    listen: str | None = None,
    speedup: float = 1.0,
    fast_boot: bool = False,
    home: tuple[float, float, float] | None = None,
    spacing_m: float = 5.0,
    seed: int = 0,
    sysid_base: int = 1,
    extra_args: Sequence[str] = (),
    ready_timeout_s: float = 20.0,
    stop_timeout_s: float = 5.0,
    stderr: IO[bytes] | None = None,
    new_session: bool = False,
) -> AsyncIterator[Stub]:
    """Start `python -m sitl_stub` and yield it once every vehicle is up.

    `stderr`: where the child's log goes (default: ours); `new_session`: out of our
    process group, so a Ctrl-C meant for the parent does not reach the stub.
    """
    if gcs is None and listen is None:
        raise ValueError("give gcs='udpout:HOST:PORT' or listen='tcp:HOST:PORT'")
    args = stub_args(
        vehicles=vehicles,
        autopilot=autopilot,
        gcs=gcs,
        listen=listen,
        speedup=speedup,
        fast_boot=fast_boot,
        home=home,
        spacing_m=spacing_m,
        seed=seed,
        sysid_base=sysid_base,
        extra_args=extra_args,
    )
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (_ROOT, env.get("PYTHONPATH")) if p)
    process = await asyncio.create_subprocess_exec(
        sys.executable, "-m", "sitl_stub", *args, "--exit-on-stdin-eof",
        stdin=asyncio.subprocess.PIPE, stdout=asyncio.subprocess.PIPE, stderr=stderr, env=env,
        start_new_session=new_session,
    )  # fmt: skip
    reader: asyncio.Task[None] | None = None
    try:
        found: list[tuple[int, str]] = []
        assert process.stdout is not None
        async with asyncio.timeout(ready_timeout_s):
            while True:
                line = (await process.stdout.readline()).decode()
                if not line:
                    raise StubError(f"stub exited before ready (code {await process.wait()})")
                if line.startswith("VEHICLE "):
                    fields = dict(kv.split("=", 1) for kv in line.split()[1:])
                    found.append((int(fields["sysid"]), fields["endpoint"]))
                elif line.startswith("READY"):
                    break
        stub = Stub(vehicles=tuple(found), process=process)
        reader = asyncio.create_task(stub.read_replies(), name="sitl_stub.replies")
        yield stub
    finally:
        if reader is not None:
            reader.cancel()
        await _stop(process, stop_timeout_s)


async def _stop(process: asyncio.subprocess.Process, timeout_s: float) -> None:
    if process.returncode is None:
        with contextlib.suppress(ProcessLookupError):
            process.terminate()
        try:
            async with asyncio.timeout(timeout_s):
                await process.wait()
        except TimeoutError:
            with contextlib.suppress(ProcessLookupError):
                process.kill()
            await process.wait()
    if process.stdin is not None:
        process.stdin.close()
