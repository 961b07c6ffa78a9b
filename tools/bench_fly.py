"""Benchmark `fly` against N stub vehicles on loopback: can one GCS core keep up?

For each N: setpoint rate achieved per vehicle, control-tick lateness p50/p99,
telemetry age p99, GCS CPU % (this process: the stubs are others) and the
time from start to all airborne. Prints a Markdown table (and writes it with --md).
Vehicles come in networks of at most `--per-network` (one stub process and one
`--connect` UDP port each, sysids 1.. on every network, as with several radios).

    PYTHONPATH=. python tools/bench_fly.py --vehicles 250 500 1000 --per-network 250
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import logging
import math
import os
import sys
import tempfile
import time
from collections.abc import Awaitable, Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bee_gcs.errors import BeeGcsError  # noqa: E402
from bee_gcs.flight import FlyOptions, fly  # noqa: E402
from bee_gcs.geo import cell_to_wgs84  # noqa: E402
from bee_gcs.map.settings import MapSettings  # noqa: E402
from bee_gcs.mission import Grid, Mission  # noqa: E402
from bee_gcs.mission_file import load_mission  # noqa: E402
from sitl_stub.process import free_udp_ports, open_stub  # noqa: E402

log = logging.getLogger("bench_fly")

_SPACING_M = 6.0
_ALL_CPUS = os.sched_getaffinity(0)
_STATUS_CHARS = 200


def bench_mission(n: int, survey_s: float, *, networks: int = 1) -> Mission:
    """The paper mission with n vehicles, the grid widened so their launch lines fit."""
    m = load_mission(ROOT / "missions" / "paper-20-hotspots.yaml")
    line_cells = math.ceil(_SPACING_M * math.ceil(n / networks) / m.grid.cell_m)
    size_x = max(m.grid.size_x, line_cells + 20)
    return replace(
        m,
        grid=Grid(size_x, m.grid.size_y, m.grid.cell_m),
        start=(size_x / 2.0, 0.0),
        vehicles=replace(m.vehicles, count=n),
        limits=replace(m.limits, max_flight_time_s=survey_s),
        timeouts=replace(m.timeouts, connect_s=120.0, preflight_s=300.0, takeoff_s=300.0),
        safety=replace(m.safety, min_separation_m=_SPACING_M - 1.0),
    )


async def run_one(
    n: int,
    *,
    per_network: int,
    survey_s: float,
    autopilot: str,
    speedup: float,
    map_settings: MapSettings | None = None,
    during: Callable[[], Awaitable[None]] | None = None,
    one_core: bool = False,
) -> dict[str, Any]:
    """One flight; `map_settings` serves the map, `during()` runs beside it (tools/bench_map.py)."""
    mission = bench_mission(n, survey_s, networks=math.ceil(n / per_network))
    lat, lon = cell_to_wgs84(mission, np.asarray(mission.start, dtype=np.float64))
    sizes = [min(per_network, n - k) for k in range(0, n, per_network)]
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        ports = free_udp_ports(len(sizes))
        async with contextlib.AsyncExitStack() as stack:
            stubs = []
            for k, (size, port) in enumerate(zip(sizes, ports, strict=True)):
                # Each network's launch line one spacing north of the last: none overlap.
                north_deg = k * _SPACING_M / 111_320.0
                home = (float(lat) + north_deg, float(lon), mission.origin.alt_m)
                stub = open_stub(
                    vehicles=size,
                    autopilot=autopilot,
                    gcs=f"udpout:127.0.0.1:{port}",
                    speedup=speedup,
                    fast_boot=True,
                    home=home,
                    spacing_m=_SPACING_M,
                    seed=k,
                    ready_timeout_s=240.0,
                )
                stubs.append(await stack.enter_async_context(stub))
            if one_core:
                # The GCS (its loop and its planner thread) on one core; the stubs, started
                # before this, keep the whole machine.
                os.sched_setaffinity(0, {min(_ALL_CPUS)})
            connect = tuple(f"udpin:127.0.0.1:{port}" for port in ports)
            options = FlyOptions(
                connect=connect, speedup=speedup, out_dir=out, quiet=True, map=map_settings
            )
            cpu0, wall0 = time.process_time(), time.monotonic()
            status = "completed"
            try:
                async with asyncio.TaskGroup() as tg:
                    if during is not None:
                        beside = tg.create_task(during(), name="bench.during")
                    await fly(mission, options)
                    if during is not None:
                        beside.cancel()
            except* BeeGcsError as group:
                exc = group.exceptions[0]
                status = f"{type(exc).__name__}: {exc}"
                if len(status) > _STATUS_CHARS:  # every vehicle's reason: the first few
                    status = status[:_STATUS_CHARS] + " ..."
            cpu_s, wall_s = time.process_time() - cpu0, time.monotonic() - wall0
            if one_core:
                os.sched_setaffinity(0, _ALL_CPUS)
            stub_speeds = [float((await s.stats()).get("speedup_achieved", 0.0)) for s in stubs]
        run = json.loads((out / "metrics.json").read_text())["runs"][0]
    gcs = run["gcs"]
    return {
        "vehicles": n,
        "networks": len(sizes),
        "status": status,
        "setpoint_rate_hz": gcs["setpoint_rate_hz"],
        "tick_lateness_ms_p50": gcs["tick_lateness_ms_p50"],
        "tick_lateness_ms_p99": gcs["tick_lateness_ms_p99"],
        "telemetry_age_s_p99": gcs["telemetry_age_s_p99"],
        "cpu_pct": round(100.0 * cpu_s / wall_s, 1),
        "time_to_airborne_s": gcs["time_to_airborne_s"],
        "covered": f"{run['covered']}/{run['n_hotspots']}",
        "failsafes": sum(len(v["failsafes"]) for v in run["vehicles"]),
        "stub_speedup_achieved": round(min(stub_speeds), 2),
    }


COLUMNS = (
    ("vehicles", "N"),
    ("networks", "networks"),
    ("setpoint_rate_hz", "setpoints/s per vehicle"),
    ("tick_lateness_ms_p50", "tick lateness p50 ms"),
    ("tick_lateness_ms_p99", "tick lateness p99 ms"),
    ("telemetry_age_s_p99", "telemetry age p99 s"),
    ("cpu_pct", "GCS CPU %"),
    ("time_to_airborne_s", "start to all airborne s"),
    ("covered", "covered"),
    ("failsafes", "failsafes"),
    ("stub_speedup_achieved", "stub speed"),
    ("status", "status"),
)


def markdown(rows: list[dict[str, Any]], command: str) -> str:
    head = "| " + " | ".join(title for _, title in COLUMNS) + " |"
    rule = "|" + "---|" * len(COLUMNS)
    body = ["| " + " | ".join(str(r[key]) for key, _ in COLUMNS) + " |" for r in rows]
    return "\n".join(
        [
            "# `fly` benchmark: one GCS process against N stub vehicles on loopback",
            "",
            f"Command: `{command}`",
            "",
            head,
            rule,
            *body,
            "",
            "Setpoint rate is per vehicle in mission time during the survey (target: the",
            "mission's `rates.setpoint_hz`, 10). Tick lateness is wall time of the setpoint loop",
            "(one tick sends every vehicle's setpoint). Telemetry age is mission seconds since",
            "each vehicle's last GLOBAL_POSITION_INT, sampled every survey tick. CPU % is this",
            "process only (the stubs are others). 'stub speed' is the simulation speed the",
            "slowest stub achieved (1.0 = kept up with real time).",
            "",
        ]
    )


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--vehicles", type=int, nargs="+", default=[250, 500, 1000])
    p.add_argument("--per-network", type=int, default=250, help="vehicles per stub and port")
    p.add_argument("--survey-s", type=float, default=30.0, help="survey length, mission s")
    p.add_argument("--autopilot", choices=("ardupilot", "px4"), default="ardupilot")
    p.add_argument("--speedup", type=float, default=1.0)
    p.add_argument("--md", type=Path, help="write the Markdown table here")
    p.add_argument("--one-core", action="store_true", help="pin the GCS process to one CPU")
    args = p.parse_args()
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    rows = []
    for n in args.vehicles:
        row = asyncio.run(
            run_one(
                n,
                per_network=args.per_network,
                survey_s=args.survey_s,
                autopilot=args.autopilot,
                speedup=args.speedup,
                one_core=args.one_core,
            )
        )
        print(json.dumps(row), flush=True)
        rows.append(row)
    text = markdown(rows, "PYTHONPATH=. python tools/bench_fly.py " + " ".join(sys.argv[1:]))
    print(text)
    if args.md is not None:
        args.md.write_text(text, encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
