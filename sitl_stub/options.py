"""The `sitl-stub` command line: its flags, their checks, and the FleetConfig they make.

Every bad argument is refused before anything starts, with one line that names the
flag (`UsageError`); the CLI prints it and exits 2.
"""

from __future__ import annotations

import argparse
import functools
import hashlib
import math
from collections.abc import Callable, Sequence
from pathlib import Path

from sitl_stub.autopilots import DIALECTS
from sitl_stub.camera import CameraParams, TruthError, load_truth
from sitl_stub.config import MAX_SYSID, FleetConfig, sysid_of
from sitl_stub.faults import Fault, parse_scheduled

DEFAULT_GCS = "udpout:127.0.0.1:14550"
LOG_LEVELS = ("DEBUG", "INFO", "WARNING", "ERROR")


class UsageError(ValueError):
    """A bad command-line argument; the message names the flag."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # type: ignore[override]
        raise UsageError(message)


def _number(
    text: str, *, low: float = 0.0, high: float = math.inf, low_open: bool = False
) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"wants a number, got {text!r}") from None
    if math.isnan(value) or value < low or (low_open and value == low) or value > high:
        lo = f"> {low:g}" if low_open else f">= {low:g}"
        hi = f" and <= {high:g}" if math.isfinite(high) else ""
        raise argparse.ArgumentTypeError(f"wants a number {lo}{hi}, got {text!r}")
    return value


def _integer(text: str, *, low: int, high: int) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"wants a whole number, got {text!r}") from None
    if not low <= value <= high:
        raise argparse.ArgumentTypeError(f"wants {low}..{high}, got {text!r}")
    return value


def _home(text: str) -> tuple[float, float, float]:
    parts = text.split(",")
    if len(parts) != 3:
        raise argparse.ArgumentTypeError(f"wants LAT,LON,ALT, got {text!r}")
    lat = _number(parts[0], low=-90.0, high=90.0)
    lon = _number(parts[1], low=-180.0, high=180.0)
    alt = _number(parts[2], low=-1000.0, high=10000.0)
    return lat, lon, alt


def _url(text: str, *, schemes: tuple[str, ...], lowest_port: int) -> str:
    form = f"{schemes[0]}:HOST:PORT"
    fields = text.split(":")
    if len(fields) != 3 or fields[0] not in schemes or not fields[1]:
        raise argparse.ArgumentTypeError(f"wants {form}, got {text!r}")
    if not fields[2].isdigit() or not lowest_port <= int(fields[2]) <= 65535:
        raise argparse.ArgumentTypeError(f"wants a port {lowest_port}..65535, got {text!r}")
    return text


def _param(text: str) -> tuple[str, float]:
    name, sep, value = text.partition("=")
    if not sep or not name.strip():
        raise argparse.ArgumentTypeError(f"wants NAME=VALUE, got {text!r}")
    return name.strip(), _number(value, low=-math.inf)


def _scheduled(kind: str) -> Callable[[str], Fault]:
    def parse(text: str) -> Fault:
        try:
            return parse_scheduled(kind, text)
        except ValueError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None

    return parse


def _signing_key(text: str) -> bytes:
    """64 hex digits are the key; anything else is a passphrase (its SHA-256)."""
    if not text:
        raise argparse.ArgumentTypeError("wants 64 hex digits or a passphrase, got ''")
    try:
        key = bytes.fromhex(text)
    except ValueError:
        key = b""
    return key if len(key) == 32 else hashlib.sha256(text.encode()).digest()


_PCT = functools.partial(_number, high=100.0)
_FAULT_FLAGS = (
    ("--silence", "silence", "SYSID:T:D", "vehicle goes silent at sim time T for D seconds"),
    ("--crash", "crash", "SYSID:T", "the motors stop at T"),
    ("--gps-glitch", "gps_glitch", "SYSID:T:D:OFFSET_M", "reported position jumps north"),
    ("--battery-drain", "battery_drain", "SYSID:T:FACTOR", "the battery drains faster"),
    (
        "--pilot",
        "pilot",
        "SYSID:T[:D[:MODE]]",
        "an RC pilot takes the vehicle at T (LOITER / POSCTL), hands back after D",
    ),
    (
        "--silence-on-return",
        "silence_on_return",
        "SYSID[:D]",
        "the vehicle falls silent (for D seconds) when it enters RTL",
    ),
    (
        "--mavlink1",
        "mavlink1",
        "SYSID[:T]",
        "from T the vehicle sends and accepts MAVLink 1 only (sysid 0: all)",
    ),
    (
        "--duplicate-sysid",
        "duplicate",
        "SYSID[:T]",
        "at T a second vehicle claiming SYSID appears on the same connection",
    ),
    (
        "--params-locked",
        "params_locked",
        "SYSID[:T]",
        "from T the vehicle refuses every PARAM_SET, echoing the value it keeps",
    ),
    (
        "--mission-drop",
        "mission_drop",
        "SYSID[:T]",
        "from T the first arrival of every plan item (MISSION_ITEM_INT) is lost",
    ),
    (
        "--mission-corrupt",
        "mission_corrupt",
        "SYSID[:T]",
        "from T a fence upload is accepted but stored with its second item 11 m north",
    ),
    ("--stall", "stall", "0:T:D", "at T the whole stub stops for D sim seconds (D/K wall)"),
)


def parser() -> argparse.ArgumentParser:
    p = _Parser(prog="sitl-stub", description="Run N simulated MAVLink vehicles.")
    p.add_argument("--vehicles", type=functools.partial(_integer, low=1, high=100_000), default=1)
    p.add_argument("--autopilot", choices=tuple(DIALECTS), default="ardupilot")
    p.add_argument(
        "--sysid-base", type=functools.partial(_integer, low=1, high=MAX_SYSID), default=1
    )
    p.add_argument(
        "--home",
        type=_home,
        default=(-35.363261, 149.165230, 584.0),
        help="LAT,LON,ALT_M of the fleet's home (ground level)",
    )
    p.add_argument("--spacing", type=_number, default=5.0, help="metres between vehicles")
    where = p.add_mutually_exclusive_group()
    where.add_argument(
        "--gcs",
        type=functools.partial(_url, schemes=("udpout", "udp"), lowest_port=1),
        default=None,
        help=f"udpout:HOST:PORT the vehicles send to (default {DEFAULT_GCS})",
    )
    where.add_argument(
        "--listen",
        type=functools.partial(_url, schemes=("tcp",), lowest_port=0),
        default=None,
        help="tcp:HOST:PORT; vehicle i listens on PORT+10*i (PORT 0: ephemeral)",
    )
    p.add_argument(
        "--speedup", type=functools.partial(_number, high=1000.0, low_open=True), default=1.0
    )
    p.add_argument("--seed", type=functools.partial(_integer, low=0, high=2**63 - 1), default=0)
    p.add_argument("--fast-boot", action="store_true", help="GPS and EKF ready within 1 s")
    p.add_argument(
        "--signing-key",
        type=_signing_key,
        default=None,
        help="MAVLink 2 signing secret: 64 hex digits, or a passphrase (SHA-256)",
    )
    p.add_argument("--wind-gust", type=_number, default=0.0, help="gust strength, m/s (1 sigma)")
    p.add_argument(
        "--param",
        type=_param,
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="start-up parameter value for every vehicle (repeatable)",
    )
    p.add_argument("--loss-pct", type=_PCT, default=0.0, help="packet loss both ways")
    p.add_argument("--loss-in-pct", type=_PCT, default=None)
    p.add_argument("--loss-out-pct", type=_PCT, default=None)
    p.add_argument("--latency-ms", type=_number, default=0.0)
    p.add_argument("--jitter-ms", type=_number, default=0.0)
    p.add_argument("--corrupt-pct", type=_PCT, default=0.0)
    for flag, kind, metavar, help_text in _FAULT_FLAGS:
        p.add_argument(
            flag,
            type=_scheduled(kind),
            action="append",
            default=[],
            metavar=metavar,
            dest=kind,
            help=help_text,
        )
    p.add_argument(
        "--truth",
        type=Path,
        default=None,
        metavar="FILE",
        help="GeoJSON Points with `weight`: true hotspots a downward camera detects",
    )
    p.add_argument(
        "--detect-radius-m",
        type=functools.partial(_number, high=10_000.0, low_open=True),
        default=10.0,
        help="camera footprint radius at altitude, metres (with --truth)",
    )
    p.add_argument(
        "--p-detect",
        type=functools.partial(_number, high=1.0),
        default=1.0,
        help="chance that one pass over a true hotspot detects it (with --truth)",
    )
    p.add_argument(
        "--payload",
        type=functools.partial(_integer, low=0, high=1000),
        default=None,
        metavar="N",
        help="every vehicle carries a gripper with N sensors (DO_GRIPPER / DO_SET_SERVO)",
    )
    p.add_argument(
        "--gripper-fail",
        type=functools.partial(_number, high=1.0),
        default=0.0,
        metavar="P",
        help="a release fails (FAILED, the sensor kept) with probability P (with --payload)",
    )
    p.add_argument(
        "--release-ack-loss",
        type=functools.partial(_number, high=1.0),
        default=0.0,
        metavar="P",
        help="a sensor falls but its release is never acknowledged, with probability P",
    )
    p.add_argument(
        "--endurance-s",
        type=functools.partial(_number, high=86_400.0, low_open=True),
        default=None,
        metavar="S",
        help="the battery hovers S seconds (more drain climbing and fast)",
    )
    p.add_argument(
        "--swap-s",
        type=_number,
        default=None,
        metavar="S",
        help="S seconds disarmed on the ground reload the battery and the payload",
    )
    p.add_argument(
        "--exit-on-stdin-eof",
        action="store_true",
        help="stop when stdin closes (the parent process went away)",
    )
    p.add_argument(
        "--onboard-log",
        type=Path,
        metavar="DIR",
        default=None,
        help="each vehicle writes its onboard log in DIR: sysidN.bin (DataFlash) or .ulg (PX4)",
    )
    p.add_argument("--log-level", type=str.upper, choices=LOG_LEVELS, default="INFO")
    return p  # fmt: skip


def parse(argv: Sequence[str] | None) -> tuple[argparse.Namespace, FleetConfig]:
    """The parsed flags and the fleet they describe; UsageError names a bad flag."""
    args = parser().parse_args(argv)
    return args, config_from_args(args)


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
    sysids = {sysid_of(args.sysid_base, i) for i in range(min(args.vehicles, MAX_SYSID))}
    for flag, kind, _, _ in _FAULT_FLAGS:
        for fault in getattr(args, kind):
            if fault.sysid != 0 and kind == "stall":
                raise UsageError(f"argument {flag}: stalls the whole stub: wants sysid 0")
            if fault.sysid != 0 and fault.sysid not in sysids:
                raise UsageError(f"argument {flag}: no vehicle has sysid {fault.sysid}")
            if fault.sysid == 0 and kind == "duplicate":
                raise UsageError(f"argument {flag}: wants the sysid to claim, not 0")
            modes = [m.name for m in DIALECTS[args.autopilot].modes]
            if kind == "pilot" and fault.mode and fault.mode not in modes:
                raise UsageError(f"argument {flag}: no mode {fault.mode!r} ({', '.join(modes)})")
            faults.append(fault)
    dialect = DIALECTS[args.autopilot]
    known = {spec.name for spec in dialect.params}
    for name, _ in args.param:
        if name not in known:
            raise UsageError(f"argument --param: {dialect.name} has no parameter {name!r}")
    listen = args.listen
    camera = None
    if args.truth is not None:
        try:
            hotspots = load_truth(args.truth)
        except TruthError as exc:
            raise UsageError(f"argument --truth: {exc}") from None
        camera = CameraParams(hotspots, args.detect_radius_m, args.p_detect)
    elif args.detect_radius_m != 10.0 or args.p_detect != 1.0:
        raise UsageError("argument --detect-radius-m/--p-detect: only with --truth FILE")
    if args.gripper_fail and args.payload is None:
        raise UsageError("argument --gripper-fail: only with --payload N")
    if args.release_ack_loss and args.payload is None:
        raise UsageError("argument --release-ack-loss: only with --payload N")
    return FleetConfig(
        vehicles=args.vehicles,
        autopilot=args.autopilot,
        sysid_base=args.sysid_base,
        home=args.home,
        spacing_m=args.spacing,
        gcs=None if listen else (args.gcs or DEFAULT_GCS),
        listen=listen,
        speedup=args.speedup,
        seed=args.seed,
        fast_boot=args.fast_boot,
        signing_key=args.signing_key,
        faults=tuple(faults),
        wind_gust_m_s=args.wind_gust,
        params=tuple(args.param),
        camera=camera,
        payload=args.payload,
        gripper_fail_p=args.gripper_fail,
        release_ack_loss_p=args.release_ack_loss,
        endurance_s=args.endurance_s,
        swap_s=args.swap_s,
        onboard_log=args.onboard_log,
    )
