"""Benchmark the operator's map: its cost to the ground station, and the bytes it sends.

Flights of N stub vehicles, the same mission: without the map, then with `--map` and 0, 1
and B headless Chromium pages connected for the whole survey. Reports, for each, the
ground station's CPU seconds per minute (the process that flies and serves the map: the
browsers run beside it and their drawing is not its cost), the control-tick lateness
(p50/p99), the frame bytes per vehicle as the first page received them (the JSON text,
before the WebSocket's deflate) and each page's frame time (the time to apply one update,
measured in the page with the Performance API), at the map's 2 Hz.

`--code DIR` (repeatable) runs the same flights with another checkout's code (its
bee_gcs, stub and tests/map/browser.py), each in its own process, one after the other:
main's figures beside a branch's in one run.

    PYTHONPATH=. python tools/bench_map.py --vehicles 250 --pages 0 1 3 --survey-s 30 \
        --code /path/to/main --code .
"""

from __future__ import annotations

import argparse
import asyncio
import json
import logging
import os
import statistics
import subprocess
import sys
import threading
from pathlib import Path
from typing import Any

import numpy as np

# The code measured: this checkout, or the one `--code` names (set for the child process).
ROOT = Path(os.environ.get("BENCH_MAP_CODE", Path(__file__).resolve().parents[1])).resolve()
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tools"))

from bench_fly import run_one  # noqa: E402

from bee_gcs.map.settings import MapSettings  # noqa: E402
from sitl_stub.process import free_tcp_port  # noqa: E402
from tests.map.browser import js, open_browser, screenshot, wait_until  # noqa: E402

# Counts every frame's text as the page receives it, whatever the frame's form: injected
# before the page's own script (DevTools protocol, so the page's CSP does not apply).
_COUNT_FRAMES = """
(() => {
  const Native = window.WebSocket;
  window.benchBytesPerVehicle = [];
  class Counted extends Native {
    constructor(...args) {
      super(...args);
      this.addEventListener("message", (ev) => {
        const msg = JSON.parse(ev.data);
        if (msg.type !== "frame") return;
        const n = Array.isArray(msg.vehicles) ? msg.vehicles.length : msg.vehicles.sysid.length;
        if (n > 0) window.benchBytesPerVehicle.push(ev.data.length / n);
      });
    }
  }
  window.WebSocket = Counted;
})();
"""

log = logging.getLogger("bench_map")


def watch(url: str, n: int, stop: threading.Event, index: int) -> dict[str, list[float]]:
    """One browser on the page until `stop`: its frame times (ms) and bytes per vehicle,
    from the moment every vehicle showed."""
    with open_browser() as page:
        page.execute_cdp_cmd("Page.addScriptToEvaluateOnNewDocument", {"source": _COUNT_FRAMES})
        page.get(url)
        wait_until(
            lambda: js(page, f"return window.beeMap.vehicles.size >= {n}"),
            timeout_s=600,
            what=f"{n} vehicles on the page",
        )
        js(page, "window.beeMap.frameTimesMs.length = 0; window.benchBytesPerVehicle.length = 0")
        stop.wait()
        times: list[float] = js(page, "return window.beeMap.frameTimesMs")
        sizes: list[float] = js(page, "return window.benchBytesPerVehicle")
        if index == 0:
            screenshot(page, f"bench-{n}-vehicles")
        return {"frame_ms": times, "bytes_per_vehicle": sizes}


def percentile(values: list[float], q: float) -> float:
    return float(np.percentile(values, q)) if values else float("nan")


async def with_pages(n: int, pages: int, common: dict[str, Any]) -> dict[str, Any]:
    """One flight with the map and `pages` browsers on it for the whole survey."""
    settings = MapSettings(port=free_tcp_port(), rate_hz=2.0)
    seen: list[dict[str, list[float]]] = []

    async def during() -> None:
        stop = threading.Event()
        tasks = [
            asyncio.create_task(
                asyncio.to_thread(watch, settings.url(), n, stop, i), name=f"page[{i}]"
            )
            for i in range(pages)
        ]
        try:
            await asyncio.Event().wait()
        finally:
            stop.set()
            seen.extend(await asyncio.gather(*tasks))

    run = await run_one(n, **common, map_settings=settings, during=during)
    times = [t for page in seen for t in page["frame_ms"]]
    sizes = seen[0]["bytes_per_vehicle"] if seen else []
    return {
        **run,
        "pages": pages,
        "frames_counted": len(sizes),
        "bytes_per_vehicle_mean": round(statistics.fmean(sizes), 1) if sizes else None,
        "bytes_per_vehicle_max": round(max(sizes), 1) if sizes else None,
        "page_frame_ms_p50": round(statistics.median(times), 1) if times else None,
        "page_frame_ms_p99": round(percentile(times, 99), 1) if times else None,
    }


def measure(n: int, pages: list[int], survey_s: float) -> list[dict[str, Any]]:
    """Every flight of one code: no map, then the map with each number of pages."""
    common = {"per_network": 250, "survey_s": survey_s, "autopilot": "ardupilot", "speedup": 1.0}
    rows = [{**asyncio.run(run_one(n, **common)), "pages": None}]
    print(json.dumps(rows[-1]), file=sys.stderr, flush=True)
    for k in pages:
        rows.append(asyncio.run(with_pages(n, k, common)))
        print(json.dumps(rows[-1]), file=sys.stderr, flush=True)
    for row in rows:
        row["cpu_s_per_min"] = round(0.6 * row["cpu_pct"], 2)
        row["map_cpu_s_per_min"] = round(0.6 * (row["cpu_pct"] - rows[0]["cpu_pct"]), 2)
    return rows


def table(results: dict[str, list[dict[str, Any]]]) -> str:
    def cell(value: Any) -> str:
        return "-" if value is None else str(value)

    lines = [
        "| code | run | GCS CPU s/min | of which the map | tick lateness p50 / p99 ms | "
        "setpoints/s | frame bytes per vehicle, mean (max) | page frame ms p50 / p99 | status |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for code, rows in results.items():
        for r in rows:
            run = "no map" if r["pages"] is None else f"map, {r['pages']} pages"
            size = (
                "-"
                if r.get("bytes_per_vehicle_mean") is None
                else f"{r['bytes_per_vehicle_mean']} ({r['bytes_per_vehicle_max']})"
            )
            page_ms = (
                "-"
                if r.get("page_frame_ms_p50") is None
                else f"{r['page_frame_ms_p50']} / {r['page_frame_ms_p99']}"
            )
            lines.append(
                f"| {code} | {run} | {r['cpu_s_per_min']} | "
                f"{'-' if r['pages'] is None else r['map_cpu_s_per_min']} | "
                f"{r['tick_lateness_ms_p50']} / {r['tick_lateness_ms_p99']} | "
                f"{r['setpoint_rate_hz']} | {size} | {page_ms} | {cell(r['status'])} |"
            )
    lines += [
        "",
        "Targets: the map at most 3 CPU s/min (5 % of a core) with 3 pages, at most 60 bytes "
        "per vehicle per frame.",
    ]
    return "\n".join(lines)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--vehicles", type=int, default=250)
    p.add_argument("--pages", type=int, nargs="+", default=[0, 1, 3])
    p.add_argument("--survey-s", type=float, default=60.0, help="survey length, mission s")
    p.add_argument("--code", type=Path, action="append", help="a checkout to measure")
    p.add_argument("--one", action="store_true", help=argparse.SUPPRESS)
    p.add_argument("--md", type=Path, help="write the Markdown table here")
    args = p.parse_args()
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    if args.one:
        print(json.dumps(measure(args.vehicles, args.pages, args.survey_s)))
        return 0
    results: dict[str, list[dict[str, Any]]] = {}
    for code in args.code or [ROOT]:
        child = subprocess.run(
            [
                sys.executable,
                __file__,
                "--one",
                "--vehicles",
                str(args.vehicles),
                "--survey-s",
                str(args.survey_s),
                "--pages",
                *map(str, args.pages),
            ],
            env={
                **os.environ,
                "BENCH_MAP_CODE": str(code.resolve()),
                "PYTHONPATH": str(code.resolve()),
            },
            stdout=subprocess.PIPE,
            check=True,
            text=True,
        )
        label = subprocess.run(
            ["git", "-C", str(code), "log", "-1", "--format=%h"],
            stdout=subprocess.PIPE,
            text=True,
            check=False,
        ).stdout.strip() or str(code)
        results[label] = json.loads(child.stdout.strip().splitlines()[-1])
    text = table(results)
    print(text)
    if args.md is not None:
        args.md.write_text(text + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
