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
import importlib.util
import json
import logging
import os
import statistics
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

# The code measured: this checkout, or the one `--code` names (set for the child process).
ROOT = Path(os.environ.get("BENCH_MAP_CODE", Path(__file__).resolve().parents[1])).resolve()
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tools"))

from bench_fly import run_one  # noqa: E402

from bee_gcs.map.server import open_map_server  # noqa: E402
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


def watch(
    url: str, n: int, stop: threading.Event, index: int, ready: threading.Event | None = None
) -> dict[str, list[float]]:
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
        if ready is not None:
            ready.set()
        stop.wait()
        times: list[float] = js(page, "return window.beeMap.frameTimesMs")
        sizes: list[float] = js(page, "return window.benchBytesPerVehicle")
        if index == 0:
            screenshot(page, f"bench-{n}-vehicles")
        return {"frame_ms": times, "bytes_per_vehicle": sizes}


def percentile(values: list[float], q: float) -> float:
    return float(np.percentile(values, q)) if values else float("nan")


def load_survey(n: int) -> Any:
    """The synthetic survey of this checkout's tests/map/survey.py, on the measured code."""
    here = Path(__file__).resolve().parents[1]
    spec = importlib.util.spec_from_file_location("bench_survey", here / "tests/map/survey.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.SurveySource(n, root=here)


async def serve_only(n: int, pages: int, window_s: float) -> dict[str, Any]:
    """The map server alone, on this process's loop, serving a synthetic survey of n vehicles
    at 2 Hz to `pages` browsers: its CPU over `window_s` once every page shows every vehicle."""
    settings = MapSettings(port=free_tcp_port(), rate_hz=2.0)
    async with open_map_server(settings, load_survey(n)) as server:
        pump = asyncio.create_task(server.run(), name="bench.map")
        stop = threading.Event()
        ready = [threading.Event() for _ in range(pages)]
        tasks = [
            asyncio.create_task(
                asyncio.to_thread(watch, server.url(), n, stop, i, ready[i]), name=f"page[{i}]"
            )
            for i in range(pages)
        ]
        try:
            async with asyncio.timeout(600):
                for page_ready in ready:
                    await asyncio.to_thread(page_ready.wait, 600)
            cpu0, wall0 = time.process_time(), time.monotonic()
            await asyncio.sleep(window_s)
            cpu_s, wall_s = time.process_time() - cpu0, time.monotonic() - wall0
        finally:
            stop.set()
            seen = await asyncio.gather(*tasks)
            pump.cancel()
            await asyncio.gather(pump, return_exceptions=True)
    return {"pages": pages, "cpu_s_per_min": round(60.0 * cpu_s / wall_s, 2), **sizes_of(seen)}


def sizes_of(seen: list[dict[str, list[float]]]) -> dict[str, Any]:
    times = [t for page in seen for t in page["frame_ms"]]
    sizes = seen[0]["bytes_per_vehicle"] if seen else []
    return {
        "frames_counted": len(sizes),
        "bytes_per_vehicle_mean": round(statistics.fmean(sizes), 1) if sizes else None,
        "bytes_per_vehicle_max": round(max(sizes), 1) if sizes else None,
        "page_frame_ms_p50": round(statistics.median(times), 1) if times else None,
        "page_frame_ms_p99": round(percentile(times, 99), 1) if times else None,
    }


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
    return {**run, "pages": pages, **sizes_of(seen)}


def measure_server(n: int, pages: list[int], window_s: float) -> list[dict[str, Any]]:
    """The map server alone with each number of pages: its own CPU, nothing flying."""
    rows = []
    for k in pages:
        rows.append(asyncio.run(serve_only(n, k, window_s)))
        print(json.dumps(rows[-1]), file=sys.stderr, flush=True)
    return rows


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


def page_cells(r: dict[str, Any]) -> tuple[str, str]:
    """The bytes a vehicle, mean (max), and the page's frame time p50 / p99, or "-"."""
    if r.get("bytes_per_vehicle_mean") is None:
        return "-", "-"
    return (
        f"{r['bytes_per_vehicle_mean']} ({r['bytes_per_vehicle_max']})",
        f"{r['page_frame_ms_p50']} / {r['page_frame_ms_p99']}",
    )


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
            size, page_ms = page_cells(r)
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


def server_table(results: dict[str, list[dict[str, Any]]]) -> str:
    lines = [
        "| code | pages | map server CPU s/min | % of a core | frame bytes per vehicle, mean (max)"
        " | frames counted | page frame ms p50 / p99 |",
        "|---|---|---|---|---|---|---|",
    ]
    for code, rows in results.items():
        for r in rows:
            size, page_ms = page_cells(r)
            lines.append(
                f"| {code} | {r['pages']} | {r['cpu_s_per_min']} | "
                f"{round(r['cpu_s_per_min'] / 0.6, 1)} | {size} | {r['frames_counted']} | "
                f"{page_ms} |"
            )
    lines += ["", "Targets: at most 3 CPU s/min (5 % of a core) with 3 pages, at most 60 bytes."]
    return "\n".join(lines)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--vehicles", type=int, default=250)
    p.add_argument("--pages", type=int, nargs="+", default=[0, 1, 3])
    p.add_argument("--survey-s", type=float, default=60.0, help="survey length, mission s")
    p.add_argument("--code", type=Path, action="append", help="a checkout to measure")
    p.add_argument(
        "--server-only",
        type=float,
        metavar="SECONDS",
        help="no flight: the map server alone serving a synthetic survey, CPU over SECONDS",
    )
    p.add_argument("--one", action="store_true", help=argparse.SUPPRESS)
    p.add_argument("--md", type=Path, help="write the Markdown table here")
    args = p.parse_args()
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    if args.one and args.server_only:
        print(json.dumps(measure_server(args.vehicles, args.pages, args.server_only)))
        return 0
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
                *([] if args.server_only is None else ["--server-only", str(args.server_only)]),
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
    text = (table if args.server_only is None else server_table)(results)
    print(text)
    if args.md is not None:
        args.md.write_text(text + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
