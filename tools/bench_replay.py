"""Benchmark `bee-gcs replay` against pymavlink's own readers on one long generated log.

    python tools/bench_replay.py [--messages 1000000] [--out docs/BENCHMARKS_REPLAY.md]
        [--onboard-copies 50] [--only tlog|onboard] [--before TREE]

Generates a .tlog of a 5-vehicle lawnmower survey of missions/paper-20-hotspots.yaml
with pymavlink's encoders (an ArduCopter-like telemetry mix), then, in one run and on
the same file, measures messages per second of
  1. our replay into the metrics JSON (bee_gcs.replay.replay),
  2. pymavlink's mavlogdump.py (a subprocess, output to /dev/null),
  3. a plain mavutil `recv_match()` loop,
and, on long .ulg and .bin logs made from the real fixtures (tools/bench_onboard.py),
records per second and peak memory of our onboard reader against pyulog's and
pymavlink's DFReader (and mavlogdump.py), with `--before TREE` also the reader of
another checkout (the code before a change) in the same run; and writes the tables,
the machine and the exact command into the Markdown file (`--only` one half: the
other half of the file is kept).
"""

from __future__ import annotations

import argparse
import asyncio
import json
import math
import os
import platform
import struct
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mav2

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from bee_gcs.geo import cell_to_wgs84  # noqa: E402
from bee_gcs.mission_file import load_mission  # noqa: E402
from bee_gcs.replay import ReplayOptions, replay  # noqa: E402
from tools.bench_onboard import bench_mavlogdump, bench_onboard  # noqa: E402

MISSION = ROOT / "missions" / "paper-20-hotspots.yaml"
VEHICLES = 5
T0_UNIX_S = 1_760_000_000.0
# Messages per second per vehicle, roughly what ArduCopter streams to a GCS.
RATES_HZ = {
    "ATTITUDE": 10,
    "GLOBAL_POSITION_INT": 5,
    "GPS_RAW_INT": 5,
    "VFR_HUD": 5,
    "RAW_IMU": 5,
    "SERVO_OUTPUT_RAW": 5,
    "SYS_STATUS": 2,
    "HEARTBEAT": 1,
    "EXTENDED_SYS_STATE": 1,
    "BATTERY_STATUS": 1,
}
GUIDED = 4
ARMED = mav2.MAV_MODE_FLAG_SAFETY_ARMED | mav2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED


class _Capture:
    def __init__(self) -> None:
        self.frame = b""

    def write(self, data: bytes) -> None:
        self.frame = bytes(data)


def _lawnmower(t_s: float, lane: int, *, size: int, speed_cells_s: float) -> tuple[float, float]:
    """Vehicle `lane` sweeps its own band of the grid back and forth (cells)."""
    band = size / VEHICLES
    rows = np.arange(band * lane + 2, band * (lane + 1), 4.0)
    leg = size - 1.0
    per_row = leg + 4.0
    s = (t_s * speed_cells_s) % (per_row * len(rows))
    row = int(s // per_row)
    along = s - row * per_row
    x = min(along, leg)
    if row % 2:
        x = leg - x
    y = float(rows[row]) + max(0.0, along - leg)
    return x, min(y, size - 1.0)


def generate(path: Path, n_messages: int) -> int:
    """Write a 5-vehicle log of at least `n_messages` frames; returns the count written.

    Every frame is packed by pymavlink. Frames whose content does not change over the
    flight (all but GLOBAL_POSITION_INT) are packed once per vehicle and sequence
    number and reused: the log is the same, the generation several times faster.
    """
    mission = load_mission(MISSION)
    size = mission.grid.size_x
    speed_cells_s = mission.cruise_speed_mps / mission.grid.cell_m
    per_second = VEHICLES * sum(RATES_HZ.values())
    duration_s = math.ceil(n_messages / per_second)
    # One second of messages, in time order; vehicles 2 ms apart.
    events = sorted(
        (k / hz + 0.002 * lane + 0.0001 * j, lane, name)
        for j, (name, hz) in enumerate(RATES_HZ.items())
        for k in range(hz)
        for lane in range(VEHICLES)
    )
    gpi_hz = RATES_HZ["GLOBAL_POSITION_INT"]
    t_gpi = np.arange(duration_s * gpi_hz) / gpi_hz
    lat_lon = []
    for lane in range(VEHICLES):
        xy = np.array([_lawnmower(t, lane, size=size, speed_cells_s=speed_cells_s) for t in t_gpi])
        lat, lon = cell_to_wgs84(mission, xy)
        lat_lon.append((np.rint(lat * 1e7).astype(int), np.rint(lon * 1e7).astype(int)))
    mavs = []
    for sysid in range(1, VEHICLES + 1):
        out = _Capture()
        mavs.append((mav2.MAVLink(out, srcSystem=sysid, srcComponent=1), out))
    cache: dict[tuple[int, str, int], bytes] = {}
    alt_mm = int(mission.survey_altitude_m * 1000)
    pack = struct.Struct(">Q").pack
    written = 0
    with path.open("wb", buffering=1 << 20) as file:
        for second in range(duration_s):
            for offset_s, lane, name in events:
                t = second + offset_s
                mav, out = mavs[lane]
                if name == "GLOBAL_POSITION_INT":
                    k = second * gpi_hz + round((offset_s - 0.002 * lane) * gpi_hz - 0.0005)
                    lat, lon = lat_lon[lane][0][k], lat_lon[lane][1][k]
                    mav.send(
                        mav2.MAVLink_global_position_int_message(
                            int(t * 1000),
                            int(lat),
                            int(lon),
                            alt_mm + 60000,
                            alt_mm,
                            800,
                            0,
                            0,
                            9000,
                        )
                    )
                    frame = out.frame
                else:
                    key = (lane, name, mav.seq)
                    frame = cache.get(key, b"")
                    if frame:
                        mav.seq = (mav.seq + 1) % 256
                    else:
                        mav.send(_message(name))
                        frame = cache[key] = out.frame
                file.write(pack(int((T0_UNIX_S + t) * 1e6)) + frame)
                written += 1
    return written


def _message(name: str) -> Any:
    """One message of a constant-content type, as ArduCopter might send it mid-survey."""
    if name == "HEARTBEAT":
        return mav2.MAVLink_heartbeat_message(
            mav2.MAV_TYPE_QUADROTOR, mav2.MAV_AUTOPILOT_ARDUPILOTMEGA, ARMED, GUIDED, 4, 3
        )
    if name == "GPS_RAW_INT":
        return mav2.MAVLink_gps_raw_int_message(
            123456789, 3, -34653000, -622159000, 90000, 80, 120, 800, 9000, 12
        )
    if name == "ATTITUDE":
        return mav2.MAVLink_attitude_message(123456, 0.01, -0.02, 1.57, 0.0, 0.0, 0.001)
    if name == "VFR_HUD":
        return mav2.MAVLink_vfr_hud_message(8.0, 8.0, 90, 45, 30.0, 0.0)
    if name == "RAW_IMU":
        return mav2.MAVLink_raw_imu_message(123456789, 1, 2, -1000, 0, 0, 1, 200, 30, -400)
    if name == "SERVO_OUTPUT_RAW":
        return mav2.MAVLink_servo_output_raw_message(
            123456789, 0, 1500, 1510, 1490, 1505, 0, 0, 0, 0
        )
    if name == "SYS_STATUS":
        return mav2.MAVLink_sys_status_message(1, 1, 1, 300, 12000, 800, 0, 0, 0, 0, 0, 0, 80)
    if name == "EXTENDED_SYS_STATE":
        return mav2.MAVLink_extended_sys_state_message(0, 2)
    if name == "BATTERY_STATUS":
        return mav2.MAVLink_battery_status_message(0, 0, 0, 2500, [4000] * 10, 800, -1, -1, 80)
    raise ValueError(name)


def bench_replay(
    path: Path, *, cover_radius: float | None = None, truth: bool = False
) -> tuple[float, dict[str, Any]]:
    """Seconds to replay into the metrics JSON, and the run; optionally another cover radius,
    and `truth`: against the listed hotspots as the truth (`--truth`: found and placed too)."""
    mission = load_mission(MISSION)
    if cover_radius is not None:
        mission = replace(mission, cover_radius=cover_radius)
    with tempfile.TemporaryDirectory() as folder:
        out = Path(folder) / "metrics.json"
        truth_path = _write_listed_truth(Path(folder) / "truth.geojson", mission) if truth else None
        start = time.perf_counter()
        asyncio.run(replay(path, mission, ReplayOptions(json_path=out, truth=truth_path)))
        elapsed = time.perf_counter() - start
        run = json.loads(out.read_text())["runs"][0]
    return elapsed, run


def _write_listed_truth(path: Path, mission: Any) -> Path:
    xy = np.array([[h.x, h.y] for h in mission.hotspots], dtype=np.float64)
    lat, lon = cell_to_wgs84(mission, xy)
    features = [
        {
            "type": "Feature",
            "geometry": {"type": "Point", "coordinates": [float(lon[k]), float(lat[k])]},
            "properties": {"weight": h.weight, "estimate": k},
        }
        for k, h in enumerate(mission.hotspots)
    ]
    path.write_text(json.dumps({"type": "FeatureCollection", "features": features}))
    return path


def bench_mavutil(path: Path) -> tuple[float, int]:
    start = time.perf_counter()
    conn = mavutil.mavlink_connection(str(path))
    count = 0
    while conn.recv_match() is not None:
        count += 1
    conn.close()
    return time.perf_counter() - start, count


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--messages", type=int, default=1_000_000)
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "BENCHMARKS_REPLAY.md")
    parser.add_argument("--log", type=Path, help="keep the generated log here")
    parser.add_argument("--onboard-copies", type=int, default=50)
    parser.add_argument("--only", choices=("tlog", "onboard"))
    parser.add_argument("--before", type=Path, help="also time the onboard reader of this tree")
    args = parser.parse_args()
    command = "python tools/bench_replay.py " + " ".join(sys.argv[1:])
    t_start = time.perf_counter()
    old = args.out.read_text(encoding="utf-8") if args.out.exists() else ""
    kept_tlog, _, kept_onboard = old.partition(_ONBOARD_HEADING)
    tlog = kept_tlog.rstrip("\n").splitlines() if args.only == "onboard" else _bench_tlog(args)
    onboard = (
        (_ONBOARD_HEADING + kept_onboard).rstrip("\n").splitlines()
        if args.only == "tlog"
        else _onboard_section(args, command, t_start)
    )
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text("\n".join([*tlog, "", *onboard, ""]), encoding="utf-8")
    print(f"wrote {args.out}")
    return 0


_ONBOARD_HEADING = "## Onboard logs"


def _machine(t_start: float) -> str:
    return (
        f"Machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores "
        f"(shared; load average {os.getloadavg()[0]:.1f} at the end), "
        f"Python {platform.python_version()}, {time.strftime('%Y-%m-%d')}; "
        f"the whole run took {time.perf_counter() - t_start:.0f} s."
    )


def _onboard_section(args: argparse.Namespace, command: str, t_start: float) -> list[str]:
    with tempfile.TemporaryDirectory() as folder:
        lines = bench_onboard(Path(folder), args.onboard_copies, args.before)
    return [*lines[:2], f"Command: `{command.strip()}`.", "", _machine(t_start), "", *lines[2:]]


def _bench_tlog(args: argparse.Namespace) -> list[str]:
    command = "python tools/bench_replay.py " + " ".join(sys.argv[1:])
    t_start = time.perf_counter()
    with tempfile.TemporaryDirectory() as folder:
        path = args.log or Path(folder) / "bench.tlog"
        start = time.perf_counter()
        n = generate(path, args.messages)
        gen_s = time.perf_counter() - start
        size_mb = path.stat().st_size / 1e6
        print(f"generated {n} messages ({size_mb:.1f} MB) in {gen_s:.1f} s", flush=True)
        ours_s, run = bench_replay(path)
        print(f"replay: {ours_s:.2f} s", flush=True)
        # The survey above covers every hotspot early, after which replay (like fly) stops
        # accounting: the worst case accounts every tick to the end of the log.
        worst_s, worst = bench_replay(path, cover_radius=0.01)
        print(f"replay, accounting to the end: {worst_s:.2f} s", flush=True)
        # With --truth the search state (posterior, passes) and found/placed are accounted too.
        truth_s, truth_run = bench_replay(path, cover_radius=0.01, truth=True)
        print(f"replay --truth, accounting to the end: {truth_s:.2f} s", flush=True)
        dump_s = bench_mavlogdump(path)
        print(f"mavlogdump.py: {dump_s:.2f} s", flush=True)
        loop_s, loop_n = bench_mavutil(path)
        print(f"mavutil recv_match loop: {loop_s:.2f} s ({loop_n} messages)", flush=True)
    rows = [
        ("bee-gcs replay into metrics", ours_s),
        ("bee-gcs replay, accounting every tick (cover_radius 0.01)", worst_s),
        ("bee-gcs replay --truth, accounting every tick (cover_radius 0.01)", truth_s),
        ("mavlogdump.py > /dev/null", dump_s),
        ("mavutil recv_match() loop", loop_s),
    ]
    lines: list[str] = [
        "# Replay benchmark",
        "",
        f"Command: `{command.strip()}` (from the repository root, project venv).",
        "",
        f"Log: {n} messages, {VEHICLES} vehicles, {size_mb:.1f} MB, generated by the tool "
        "with pymavlink's encoders (a lawnmower survey of missions/paper-20-hotspots.yaml, "
        f"per vehicle {sum(RATES_HZ.values())} messages/s: "
        + ", ".join(f"{k} {v} Hz" for k, v in RATES_HZ.items())
        + ").",
        "",
        _machine(t_start),
        "",
        "| reader | seconds | messages/s | vs mavlogdump |",
        "|---|---:|---:|---:|",
    ]
    for name, seconds in rows:
        lines.append(f"| {name} | {seconds:.2f} | {n / seconds:,.0f} | {dump_s / seconds:.1f}x |")
    all_s = run["time_to_cover_all_s"]
    done = "not all" if all_s is None else f"all by {all_s:.0f} s"
    lines += [
        "",
        f"Replay result: covered {run['covered']}/{run['n_hotspots']} ({done}), "
        f"{run['source']['records']} records, "
        f"{run['source']['bad_records']} bad, duration {run['duration_s']:.0f} s of mission "
        "time. Like fly, replay stops accounting once every hotspot is covered (fly's survey "
        "ends there) and then only reads the log; the second row is the worst case, a cover "
        f"radius so small that {worst['n_hotspots'] - worst['covered']} hotspots stay "
        "uncovered and coverage and tracks are accounted at every tick "
        f"({1 / load_mission(MISSION).rates.telemetry_hz:g} s) to the end. The third row "
        "replays that worst case against a truth (the listed hotspots, `--truth`): the "
        "search state (posterior, passes over every cell) and found/placed are accounted "
        f"at every tick too (found {truth_run['found']}/{truth_run['n_true']}).",
        "",
        f"Targets, on the worst case: >= 3x mavlogdump ({dump_s / worst_s:.1f}x: "
        f"{'met' if dump_s / worst_s >= 3 else 'NOT met'}), faster than the mavutil loop "
        f"({loop_s / worst_s:.1f}x: {'met' if loop_s > worst_s else 'NOT met'}).",
        "",
    ]
    return lines


if __name__ == "__main__":
    sys.exit(main())
