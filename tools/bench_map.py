"""Benchmark the operator's map: does serving it to browsers slow the control loop?

Two flights of N stub vehicles in one run, the same mission: without the map,
then with `--map` and B headless Chromium pages connected for the whole
survey. Reports the ground station's control-tick lateness (p50/p99) and CPU
beside each other, and each page's frame time (the time to apply one update,
measured in the page with the Performance API), at the map's 2 Hz.

    PYTHONPATH=. python tools/bench_map.py --vehicles 250 --browsers 3 --survey-s 60
"""

from __future__ import annotations

import argparse
import asyncio
import json
import logging
import statistics
import sys
import threading
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tools"))

from bench_fly import run_one  # noqa: E402

from bee_gcs.map.settings import MapSettings  # noqa: E402
from sitl_stub.process import free_tcp_port  # noqa: E402
from tests.map.browser import js, open_browser, screenshot, wait_until  # noqa: E402

log = logging.getLogger("bench_map")


def watch(url: str, n: int, stop: threading.Event, index: int) -> list[float]:
    """One browser on the page until `stop`; its frame times (ms) once every vehicle showed."""
    with open_browser() as page:
        page.get(url)
        wait_until(
            lambda: js(page, f"return window.beeMap.vehicles.size >= {n}"),
            timeout_s=600,
            what=f"{n} vehicles on the page",
        )
        js(page, "window.beeMap.frameTimesMs.length = 0")
        stop.wait()
        times: list[float] = js(page, "return window.beeMap.frameTimesMs")
        if index == 0:
            screenshot(page, f"bench-{n}-vehicles")
        return times


def percentile(values: list[float], q: float) -> float:
    return float(np.percentile(values, q)) if values else float("nan")


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--vehicles", type=int, default=250)
    p.add_argument("--browsers", type=int, default=3)
    p.add_argument("--survey-s", type=float, default=60.0, help="survey length, mission s")
    p.add_argument("--md", type=Path, help="write the Markdown table here")
    args = p.parse_args()
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    common = {
        "per_network": 250,
        "survey_s": args.survey_s,
        "autopilot": "ardupilot",
        "speedup": 1.0,
    }
    without = asyncio.run(run_one(args.vehicles, **common))
    print(json.dumps(without), flush=True)

    port = free_tcp_port()
    settings = MapSettings(port=port, rate_hz=2.0)
    frame_times: list[list[float]] = []

    async def during() -> None:
        stop = threading.Event()
        pages = [
            asyncio.create_task(
                asyncio.to_thread(watch, settings.url(), args.vehicles, stop, i), name=f"page[{i}]"
            )
            for i in range(args.browsers)
        ]
        try:
            await asyncio.Event().wait()
        finally:
            stop.set()
            frame_times.extend(await asyncio.gather(*pages))

    with_map = asyncio.run(run_one(args.vehicles, **common, map_settings=settings, during=during))
    print(json.dumps(with_map), flush=True)
    all_times = [t for page in frame_times for t in page]
    rows: list[dict[str, Any]] = [
        {"run": "no map", **without},
        {"run": f"map, {args.browsers} browsers", **with_map},
    ]
    ratio = with_map["tick_lateness_ms_p99"] / max(without["tick_lateness_ms_p99"], 1e-9)
    lines = [
        "| run | tick lateness p50 ms | tick lateness p99 ms | GCS CPU % | setpoints/s | status |",
        "|---|---|---|---|---|---|",
        *(
            f"| {r['run']} | {r['tick_lateness_ms_p50']} | {r['tick_lateness_ms_p99']} | "
            f"{r['cpu_pct']} | {r['setpoint_rate_hz']} | {r['status']} |"
            for r in rows
        ),
        "",
        f"p99 lateness with the map / without: x{ratio:.2f} (target: within x1.10).",
        f"Page frame time over {len(all_times)} updates in {args.browsers} pages: median "
        f"{statistics.median(all_times) if all_times else float('nan'):.1f} ms, p99 "
        f"{percentile(all_times, 99):.1f} ms, max {max(all_times, default=float('nan')):.1f} ms "
        "(target: under 50 ms).",
    ]
    text = "\n".join(lines)
    print(text)
    if args.md is not None:
        args.md.write_text(text + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
