"""Benchmark the SITL stub: vehicles kept in real time on one core, and the highest
speedup sustained for 5 vehicles, with CPU and memory per vehicle.

    python tools/bench_stub.py [--out docs/BENCHMARKS_STUB.md] [--quick]

Each trial starts `python -m sitl_stub` (PX4 dialect: it streams its default telemetry
without being asked; one single-threaded process, so one core at most), sending to a
UDP socket that nobody reads (the kernel drops what overflows, so the GCS side costs
nothing). A trial keeps up
when the sim clock advanced at least 97 % as fast as asked and never fell behind.
"""

from __future__ import annotations

import argparse
import asyncio
import os
import platform
import socket
import sys
import time
from dataclasses import dataclass
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from sitl_stub.process import open_stub

CLK_TCK = os.sysconf("SC_CLK_TCK")
KEEPS_UP = 0.97


@dataclass(frozen=True)
class Trial:
    vehicles: int
    speedup: float
    achieved: float
    lag_events: int
    cpu_pct: float
    rss_mib: float

    @property
    def keeps_up(self) -> bool:
        return self.achieved >= KEEPS_UP * self.speedup and self.lag_events == 0


def _cpu_s(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / CLK_TCK


def _rss_mib(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    return float("nan")


async def trial(vehicles: int, speedup: float, seconds: float, cpu: int) -> Trial:
    sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sink.bind(("127.0.0.1", 0))
    port = sink.getsockname()[1]
    try:
        async with open_stub(
            vehicles=vehicles, autopilot="px4", gcs=f"udpout:127.0.0.1:{port}",
            speedup=speedup, spacing_m=2.0, fast_boot=True, ready_timeout_s=120.0,
        ) as stub:  # fmt: skip
            pid = stub.process.pid
            if cpu >= 0:
                os.sched_setaffinity(pid, {cpu})
            await asyncio.sleep(min(2.0, seconds / 4))  # settle
            s0, c0, t0 = await stub.stats(), _cpu_s(pid), time.monotonic()
            await asyncio.sleep(seconds)
            s1, c1, t1 = await stub.stats(), _cpu_s(pid), time.monotonic()
            rss = _rss_mib(pid)
    finally:
        sink.close()
    return Trial(
        vehicles=vehicles,
        speedup=speedup,
        achieved=(s1["sim_s"] - s0["sim_s"]) / (s1["wall_s"] - s0["wall_s"]),
        lag_events=s1["lag_events"] - s0["lag_events"],
        cpu_pct=100.0 * (c1 - c0) / (t1 - t0),
        rss_mib=rss,
    )


def _row(t: Trial) -> str:
    return (
        f"| {t.vehicles} | {t.speedup:g} | {t.achieved:.2f} | {t.lag_events} | "
        f"{t.cpu_pct:.0f} % | {t.rss_mib:.1f} | {'yes' if t.keeps_up else 'no'} |"
    )


async def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("docs/BENCHMARKS_STUB.md"))
    parser.add_argument("--quick", action="store_true", help="shorter trials")
    parser.add_argument(
        "--cpu", type=int, default=-1, help="pin the stub to this core (default: the OS picks)"
    )
    args = parser.parse_args()
    seconds = 4.0 if args.quick else 8.0
    load_start = os.getloadavg()[0]

    trials: list[Trial] = []

    def run(t: Trial) -> Trial:
        print(_row(t), flush=True)
        trials.append(t)
        return t

    base = run(await trial(1, 1.0, seconds, args.cpu))
    realtime: list[Trial] = []
    for n in (100, 250, 500, 750, 1000, 1500):
        t = run(await trial(n, 1.0, seconds, args.cpu))
        realtime.append(t)
        if not t.keeps_up:
            break
    speedups: list[Trial] = []
    for k in (20.0, 50.0, 70.0, 100.0, 150.0, 200.0, 400.0):
        t = run(await trial(5, k, seconds, args.cpu))
        speedups.append(t)
        if not t.keeps_up:
            break
    ten_at_20 = run(await trial(10, 20.0, seconds, args.cpu))

    best_rt = max((t for t in realtime if t.keeps_up), key=lambda t: t.vehicles, default=None)
    best_k = max((t for t in speedups if t.keeps_up), key=lambda t: t.speedup, default=None)
    lines = [
        "# SITL stub benchmark",
        "",
        f"Command: `python tools/bench_stub.py{' --quick' if args.quick else ''}`"
        f" ({seconds:g} s per trial; the stub is one single-threaded process"
        f"{f' pinned to core {args.cpu}' if args.cpu >= 0 else ''}).",
        f"Machine: {platform.machine()}, {os.cpu_count()} cores, Python"
        f" {platform.python_version()}; 1-minute load average {load_start:.1f} at the start"
        f" and {os.getloadavg()[0]:.1f} at the end (the machine is shared, so a trial that"
        " does not keep up may have been starved of CPU, not short of it).",
        "",
        "PX4 dialect with its default telemetry set (about 25 messages per second of sim"
        " time per vehicle, position estimate ready: `--fast-boot`), vehicles on the"
        " ground, dynamics at 50 Hz of sim time. Above 255 vehicles the sysids repeat"
        " (MAVLink has no more), which costs the stub nothing.",
        "",
        "| vehicles | speedup asked | achieved | lag events | CPU (one core) | RSS MiB"
        " | keeps up |",
        "|---|---|---|---|---|---|---|",
        *(_row(t) for t in trials),
        "",
    ]
    if best_rt is not None:
        per_vehicle_mib = (best_rt.rss_mib - base.rss_mib) / max(best_rt.vehicles - 1, 1)
        lines += [
            f"- Real time on one core: **{best_rt.vehicles} vehicles** (target >= 500),"
            f" {best_rt.cpu_pct / best_rt.vehicles:.2f} % of a core and"
            f" {per_vehicle_mib * 1024:.0f} KiB per vehicle"
            f" (process baseline {base.rss_mib:.0f} MiB).",
        ]
    if best_k is not None:
        lines += [
            f"- Highest sustained speedup for 5 vehicles: **{best_k.speedup:g}x** (target >= 50x),"
            f" {best_k.cpu_pct:.0f} % of a core.",
        ]
    lines += [
        f"- 10 vehicles at 20x: achieved {ten_at_20.achieved:.1f}x,"
        f" {ten_at_20.cpu_pct:.0f} % of a core.",
        "",
    ]
    args.out.write_text("\n".join(lines))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    asyncio.run(main())
