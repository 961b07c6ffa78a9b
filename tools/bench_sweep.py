"""Runs/s of `bee-gcs sweep` on the LevyWeight study: 1 and 2 local workers, an external scheduler.

One run of this script makes all three figures: a LocalCluster of 1 worker,
one of 2, and a `dask scheduler` with a `dask worker --nworkers 2` that this
script starts on 127.0.0.1 (and stops) for `--scheduler`. Each sweep starts in
an empty folder. Prints a Markdown table for docs/BENCHMARKS.md.
"""

from __future__ import annotations

import argparse
import datetime as dt
import os
import re
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
_RAN = re.compile(r"ran (\d+) runs in ([\d.]+) s")
_READY_S = 60.0


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
        return port


def sweep(study: Path, out: Path, *extra: str) -> tuple[int, float, float]:
    """(runs, seconds from the first submission to the last row, seconds end to end)."""
    command = [str(BIN / "bee-gcs"), "sweep", str(study), "--out", str(out), *extra]
    started = time.perf_counter()
    done = subprocess.run(command, check=True, capture_output=True, text=True)
    wall = time.perf_counter() - started
    match = _RAN.search(done.stdout)
    if match is None:
        raise RuntimeError(f"no 'ran N runs' line in: {done.stdout!r}")
    return int(match.group(1)), float(match.group(2)), wall


def _wait_for_workers(address: str, count: int) -> None:
    from distributed import Client

    with Client(address, timeout=_READY_S) as client:
        client.wait_for_workers(count, timeout=_READY_S)


def external(study: Path, out: Path, workers: int) -> tuple[int, float, float]:
    """The sweep through a scheduler and workers started here on 127.0.0.1, then stopped."""
    address = f"tcp://127.0.0.1:{_free_port()}"
    port = address.rsplit(":", 1)[1]
    dask = str(BIN / "dask")
    commands = [
        [dask, "scheduler", "--host", "127.0.0.1", "--port", port, "--no-dashboard"],
        [dask, "worker", address, "--host", "127.0.0.1", "--nworkers", str(workers)],
    ]
    commands[1] += ["--nthreads", "1", "--no-dashboard"]
    started: list[subprocess.Popen[bytes]] = []
    try:
        for command in commands:
            quiet = subprocess.DEVNULL
            started.append(subprocess.Popen(command, stdout=quiet, stderr=quiet))
        _wait_for_workers(address, workers)
        return sweep(study, out, "--scheduler", address)
    finally:
        for process in reversed(started):
            process.terminate()
            try:
                process.wait(timeout=30)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--study", type=Path, default=ROOT / "studies" / "levy-weight.yaml")
    args = parser.parse_args(argv)
    rows = []
    with tempfile.TemporaryDirectory(prefix="bench-sweep-") as scratch:
        base = Path(scratch)
        for label, result in (
            ("LocalCluster, 1 worker", lambda: sweep(args.study, base / "w1", "--workers", "1")),
            ("LocalCluster, 2 workers", lambda: sweep(args.study, base / "w2", "--workers", "2")),
            (
                "external `dask scheduler` + 2 `dask worker`",
                lambda: external(args.study, base / "ext", 2),
            ),
        ):
            runs, sweep_s, wall_s = result()
            rows.append(
                f"| {label} | {runs} | {runs / sweep_s:.1f} | {sweep_s:.1f} | {wall_s:.1f} |"
            )
    load = ", ".join(f"{x:.1f}" for x in os.getloadavg())
    print(f"`python tools/bench_sweep.py --study {args.study.relative_to(ROOT)}`")
    print(f"({dt.datetime.now(dt.UTC):%Y-%m-%d %H:%M} UTC; load average at the end {load})")
    print()
    print("| where | runs | runs/s | sweep s | end to end s |")
    print("|---|---|---|---|---|")
    print("\n".join(rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
