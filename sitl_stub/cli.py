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

from sitl_stub.faults import KINDS, Fault, parse_scheduled
from sitl_stub.fleet import Fleet, FleetConfig

log = logging.getLogger(__name__)


def _home(text: str) -> tuple[float, float, float]:
    parts = [float(p) for p in text.split(",")]
    if len(parts) != 3:
        raise argparse.ArgumentTypeError("expected LAT,LON,ALT")
    return parts[0], parts[1], parts[2]


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="sitl-stub", description=__doc__.splitlines()[0])
    p.add_argument("--vehicles", type=int, default=1)
    p.add_argument("--autopilot", choices=("ardupilot", "px4"), default="ardupilot")
    p.add_argument("--sysid-base", type=int, default=1)
    p.add_argument(
        "--home",
        type=_home,
        default=(-35.363261, 149.165230, 584.0),
        help="LAT,LON,ALT_M of the fleet's home (ground level)",
    )
    p.add_argument("--spacing", type=float, default=5.0, help="metres between vehicles")
    where = p.add_mutually_exclusive_group()
    where.add_argument(
        "--gcs",
        default=None,
        help="udpout:HOST:PORT the vehicles send to (default udpout:127.0.0.1:14550)",
    )
    where.add_argument(
        "--listen",
        default=None,
        help="tcp:HOST:PORT; vehicle i listens on PORT+10*i (PORT 0: ephemeral)",
    )
    p.add_argument("--speedup", type=float, default=1.0)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--fast-boot", action="store_true", help="GPS and EKF ready within 1 s")
    p.add_argument(
        "--signing-key",
        default=None,
        help="MAVLink 2 signing secret: 64 hex digits, or a passphrase (SHA-256)",
    )
    p.add_argument("--wind-gust", type=float, default=0.0, help="gust strength, m/s (1 sigma)")
    p.add_argument(
        "--param",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="start-up parameter value for every vehicle (repeatable)",
    )
    p.add_argument("--loss-pct", type=float, default=0.0, help="packet loss both ways")
    p.add_argument("--loss-in-pct", type=float, default=None)
    p.add_argument("--loss-out-pct", type=float, default=None)
    p.add_argument("--latency-ms", type=float, default=0.0)
    p.add_argument("--jitter-ms", type=float, default=0.0)
    p.add_argument("--corrupt-pct", type=float, default=0.0)
    p.add_argument(
        "--silence",
        action="append",
        default=[],
        metavar="SYSID:T:D",
        help="vehicle goes silent at sim time T for D seconds",
    )
    p.add_argument("--crash", action="append", default=[], metavar="SYSID:T")
    p.add_argument("--gps-glitch", action="append", default=[], metavar="SYSID:T:D:OFFSET_M")
    p.add_argument("--battery-drain", action="append", default=[], metavar="SYSID:T:FACTOR")
    p.add_argument(
        "--exit-on-stdin-eof",
        action="store_true",
        help="stop when stdin closes (the parent process went away)",
    )
    p.add_argument("--log-level", default="WARNING")
    return p  # fmt: skip


def _param(text: str) -> tuple[str, float]:
    name, sep, value = text.partition("=")
    if not sep:
        raise ValueError(f"--param wants NAME=VALUE, got {text!r}")
    return name.strip(), float(value)


def _signing_key(text: str | None) -> bytes | None:
    if text is None:
        return None
    import hashlib

    try:
        key = bytes.fromhex(text)
        if len(key) == 32:
            return key
    except ValueError:
        pass
    return hashlib.sha256(text.encode()).digest()


def config_from_args(args: argparse.Namespace) -> FleetConfig:
    faults: list[Fault] = []
    loss_in = args.loss_pct if args.loss_in_pct is None else args.loss_in_pct
    loss_out = args.loss_pct if args.loss_out_pct is None else args.loss_out_pct
    if loss_in or loss_out:
        faults.append(Fault("loss", in_pct=loss_in, out_pct=loss_out))
    if args.latency_ms or args.jitter_ms:
        faults.append(Fault("latency", latency_ms=args.latency_ms, jitter_ms=args.jitter_ms))
    if args.corrupt_pct:
        faults.append(Fault("corrupt", pct=args.corrupt_pct))
    for kind, texts in (
        ("silence", args.silence),
        ("crash", args.crash),
        ("gps_glitch", args.gps_glitch),
        ("battery_drain", args.battery_drain),
    ):
        faults.extend(parse_scheduled(kind, t) for t in texts)
    gcs = args.gcs if args.gcs or args.listen else "udpout:127.0.0.1:14550"
    return FleetConfig(
        vehicles=args.vehicles,
        autopilot=args.autopilot,
        sysid_base=args.sysid_base,
        home=args.home,
        spacing_m=args.spacing,
        gcs=None if args.listen else gcs,
        listen=args.listen,
        speedup=args.speedup,
        seed=args.seed,
        fast_boot=args.fast_boot,
        signing_key=_signing_key(args.signing_key),
        faults=tuple(faults),
        wind_gust_m_s=args.wind_gust,
        params=tuple(_param(text) for text in args.param),
    )


def _reply(obj: dict[str, object]) -> None:
    sys.stdout.write(json.dumps(obj) + "\n")
    sys.stdout.flush()


def _control(fleet: Fleet, request: dict[str, object]) -> object:
    op = request.get("op")
    if op == "query":
        return fleet.query(int(str(request["sysid"])))
    if op == "fault":
        fields = {k: v for k, v in request.items() if k not in ("op", "id")}
        if fields.get("kind") not in KINDS:
            raise ValueError(f"unknown fault kind {fields.get('kind')!r}")
        fault = Fault(**fields)  # type: ignore[arg-type]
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
            _reply({"id": request_id, "ok": True, "result": _control(fleet, request)})
        except (ValueError, KeyError, TypeError) as exc:
            _reply({"id": request_id, "ok": False, "error": f"{type(exc).__name__}: {exc}"})
    if exit_on_eof:
        stop.set()


async def _main(args: argparse.Namespace) -> int:
    if not 1 <= args.sysid_base <= 255 or args.vehicles < 1:
        print("sitl-stub: --sysid-base must be 1..255 and --vehicles at least 1", file=sys.stderr)
        return 2
    try:
        fleet = Fleet(config_from_args(args))
    except (KeyError, ValueError) as exc:
        print(f"sitl-stub: {exc}", file=sys.stderr)
        return 2
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, stop.set)
    try:
        endpoints = await fleet.open()
    except (OSError, ValueError) as exc:
        print(f"sitl-stub: {exc}", file=sys.stderr)
        return 2
    try:
        for sysid, endpoint in endpoints:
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
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    logging.basicConfig(
        level=args.log_level.upper(),
        stream=sys.stderr,
        format="%(asctime)s %(levelname)s %(name)s: %(message)s",
    )
    with contextlib.suppress(KeyboardInterrupt):
        return asyncio.run(_main(args))
    return 130
