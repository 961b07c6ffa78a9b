"""`sitl-stub`: run N simulated MAVLink vehicles until SIGINT/SIGTERM.

stdout carries one `VEHICLE sysid=N endpoint=E` line per vehicle, then a `READY` line,
then JSON replies to the JSON requests read from stdin (the control channel that
`sitl_stub.process` drives). Logging goes to stderr.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import logging
import os
import signal
import stat
import sys
from collections.abc import Sequence

from sitl_stub.config import FleetConfig
from sitl_stub.faults import KINDS, Fault
from sitl_stub.fleet import VERBOSE_VEHICLES, Fleet
from sitl_stub.onboard_log import OnboardLogs
from sitl_stub.options import UsageError, parse

log = logging.getLogger(__name__)


def _reply(obj: dict[str, object]) -> None:
    sys.stdout.write(json.dumps(obj) + "\n")
    sys.stdout.flush()


async def _control(fleet: Fleet, request: dict[str, object]) -> object:
    op = request.get("op")
    if op == "query":
        return fleet.query(int(str(request["sysid"])))
    if op == "fault":
        fields = {k: v for k, v in request.items() if k not in ("op", "id")}
        if fields.get("kind") not in KINDS:
            raise ValueError(f"unknown fault kind {fields.get('kind')!r}")
        fault = Fault(**fields)  # type: ignore[arg-type]
        if fault.kind == "duplicate":
            endpoint = await fleet.spawn_duplicate(fault.sysid)
            return {"applied": fault.kind, "sim_s": fleet.sim_s, "endpoint": endpoint}
        fleet.inject(fault)
        return {"applied": fault.kind, "sim_s": fleet.sim_s}
    if op == "stats":
        return fleet.stats()
    raise ValueError(f"unknown op {op!r}")


async def _serve_control(fleet: Fleet, stop: asyncio.Event, exit_on_eof: bool) -> None:
    loop = asyncio.get_running_loop()
    reader = asyncio.StreamReader(limit=1 << 20)
    mode = os.fstat(sys.stdin.fileno()).st_mode
    if not (stat.S_ISFIFO(mode) or stat.S_ISSOCK(mode) or sys.stdin.isatty()):
        log.info("stdin is not a pipe: no control channel")
        return  # /dev/null or a file: epoll cannot watch it
    await loop.connect_read_pipe(lambda: asyncio.StreamReaderProtocol(reader), sys.stdin)
    while line := await reader.readline():
        if not line.strip():
            continue
        request_id: object = None
        try:
            request = json.loads(line)
            request_id = request.get("id")
            _reply({"id": request_id, "ok": True, "result": await _control(fleet, request)})
        except (ValueError, KeyError, TypeError) as exc:
            _reply({"id": request_id, "ok": False, "error": f"{type(exc).__name__}: {exc}"})
    if exit_on_eof:
        stop.set()


async def _main(args: argparse.Namespace, config: FleetConfig) -> int:
    try:
        fleet = Fleet(config)
    except (KeyError, ValueError) as exc:
        print(f"sitl-stub: {exc}", file=sys.stderr)
        return 2
    try:
        onboard = OnboardLogs(config.onboard_log, list(fleet.vehicles), config.autopilot)
    except OSError as exc:
        print(f"sitl-stub: argument --onboard-log: {exc.strerror or exc}", file=sys.stderr)
        return 2
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, stop.set)
    where = "--listen" if config.listen else "--gcs"
    try:
        endpoints = await fleet.open()
    except OSError as exc:
        print(f"sitl-stub: argument {where}: {exc.strerror or exc}", file=sys.stderr)
        return 2
    log.info(
        "started: %d %s vehicles, %s %s, speedup %g, seed %d",
        len(endpoints), config.autopilot, where, config.listen or config.gcs,
        config.speedup, config.seed,
    )  # fmt: skip
    try:
        for k, (sysid, endpoint) in enumerate(endpoints):
            # Each one at INFO for a small fleet; a thousand lines help nobody.
            log.log(logging.INFO if k < VERBOSE_VEHICLES else logging.DEBUG,
                    "vehicle %d at %s", sysid, endpoint)  # fmt: skip
            print(f"VEHICLE sysid={sysid} endpoint={endpoint}", flush=True)
        print(
            f"READY vehicles={len(endpoints)} autopilot={args.autopilot} speedup={args.speedup}",
            flush=True,
        )
        async with asyncio.TaskGroup() as tg:
            sim = tg.create_task(fleet.run(), name="fleet.run")
            control = tg.create_task(
                _serve_control(fleet, stop, args.exit_on_stdin_eof), name="fleet.control"
            )
            await stop.wait()
            sim.cancel()
            control.cancel()
    finally:
        fleet.close()
        onboard.close()
        log.info("stopped at %.1f s of sim time", fleet.sim_s)
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    try:
        args, config = parse(argv)
    except UsageError as exc:
        print(f"sitl-stub: {exc} (try --help)", file=sys.stderr)
        return 2
    logging.basicConfig(
        level=args.log_level,
        stream=sys.stderr,
        format="%(asctime)s %(levelname)s %(name)s: %(message)s",
    )
    with contextlib.suppress(KeyboardInterrupt):
        return asyncio.run(_main(args, config))
    return 130
