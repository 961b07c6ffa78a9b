"""The onboard-log half of tools/bench_replay.py: long .ulg and .bin logs, and their readers timed.

The long logs are the real fixtures (tests/fixtures/real/) with their data repeated:
the definitions once, then every data record `copies` times, each copy's clock
(ULog timestamps; DataFlash TimeUS and GPS GWk/GMS) moved on by the log's span, so
the topics, formats and record sizes are a real PX4's and a real ArduCopter's.
Each reader runs in a process of its own, which gives its peak memory (ru_maxrss,
above what the process held before reading) and keeps the readers apart.
"""

from __future__ import annotations

import json
import os
import shutil
import struct
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
REAL = ROOT / "tests" / "fixtures" / "real"
_ULOG_TIMESTAMPED = {ord("D"): 5, ord("L"): 4}  # message type: where its uint64 timestamp is
_DF_HEAD = b"\xa3\x95"
_DF_FMT = struct.Struct("<BB4s16s64s")
_DF_SIZES = {
    "a": 64, "b": 1, "B": 1, "h": 2, "H": 2, "i": 4, "I": 4, "f": 4, "d": 8, "n": 4, "N": 16,
    "Z": 64, "c": 2, "C": 2, "e": 4, "E": 4, "L": 4, "M": 1, "q": 8, "Q": 8,
}  # fmt: skip
_DF_ONCE = {"FMT", "FMTU", "UNIT", "MULT", "PARM"}
_WEEK_MS = 7 * 86400 * 1000


def long_ulog(path: Path, copies: int) -> None:
    data = (REAL / "px4-1.16-dev.ulg").read_bytes()
    at, messages = 16, []
    while at + 3 <= len(data):
        size, kind = struct.unpack_from("<HB", data, at)
        messages.append((at, 3 + size, kind))
        at += 3 + size
    first = next(i for i, m in enumerate(messages) if m[2] in b"AD")
    stamps = [struct.unpack_from("<Q", data, a + 5)[0] for a, _, k in messages if k == ord("D")]
    span = max(stamps) - min(stamps) + 1000
    with path.open("wb") as out:
        out.write(data[: messages[first][0]])
        for copy in range(copies):
            for a, n, kind in messages[first:]:
                record = bytearray(data[a : a + n])
                if kind in _ULOG_TIMESTAMPED:
                    at = _ULOG_TIMESTAMPED[kind]
                    t = struct.unpack_from("<Q", record, at)[0]
                    struct.pack_into("<Q", record, at, t + copy * span)
                elif copy:
                    continue  # subscriptions and parameter changes once
                out.write(record)


def long_dataflash(path: Path, copies: int) -> None:
    data = (REAL / "arducopter-4.7-dev.bin").read_bytes()
    formats: dict[int, tuple[int, str, dict[str, int]]] = {128: (89, "FMT", {})}
    at, records = 0, []
    while at + 3 <= len(data) and data[at : at + 2] == _DF_HEAD:
        mtype = data[at + 2]
        if mtype == 128:
            t, length, name, fmt, columns = _DF_FMT.unpack_from(data, at + 3)
            offsets, off = {}, 3
            for c, col in zip(
                fmt.rstrip(b"\0").decode(), columns.rstrip(b"\0").decode().split(","), strict=True
            ):
                offsets[col] = off
                off += _DF_SIZES[c]
            formats[t] = (length, name.rstrip(b"\0").decode(), offsets)
        records.append((at, mtype))
        at += formats[mtype][0]
    stamps = [
        struct.unpack_from("<Q", data, a + formats[t][2]["TimeUS"])[0]
        for a, t in records
        if "TimeUS" in formats[t][2] and formats[t][1] not in _DF_ONCE
    ]
    span_us = max(stamps) - min(stamps) + 100_000
    with path.open("wb") as out:
        for copy in range(copies):
            for a, mtype in records:
                length, name, offsets = formats[mtype]
                if copy and (mtype == 128 or name in _DF_ONCE):
                    continue
                record = bytearray(data[a : a + length])
                if copy and "TimeUS" in offsets:
                    t = struct.unpack_from("<Q", record, offsets["TimeUS"])[0]
                    struct.pack_into("<Q", record, offsets["TimeUS"], t + copy * span_us)
                if copy and name == "GPS":
                    gms = struct.unpack_from("<I", record, offsets["GMS"])[0]
                    week = struct.unpack_from("<H", record, offsets["GWk"])[0]
                    ms = week * _WEEK_MS + gms + copy * span_us // 1000
                    struct.pack_into("<I", record, offsets["GMS"], ms % _WEEK_MS)
                    struct.pack_into("<H", record, offsets["GWk"], ms // _WEEK_MS)
                out.write(record)


# Each reader as a script: prints {"seconds", "records"}; run by _measured.
_OURS = """
from pathlib import Path
from bee_gcs.link.onboard import OnboardReader
reader = OnboardReader(Path(PATH))
for _ in reader:
    pass
records = reader.records
"""
_PYULOG = """
from pyulog import ULog
ulog = ULog(PATH, TOPICS)
records = sum(len(d.data["timestamp"]) for d in ulog.data_list)
"""
_DFREADER = """
from pymavlink import DFReader
log = DFReader.DFReader_binary(PATH, zero_time_base=False)
records = 0
while log.recv_match(type=TYPES) is not None:
    records += 1
"""
_ULOG_TOPICS = [
    "vehicle_global_position", "vehicle_gps_position", "sensor_gps", "vehicle_status",
    "battery_status", "home_position",
]  # fmt: skip
_DF_TYPES = ["PARM", "GPS", "POS", "MODE", "EV", "ARM", "BAT"]
_HARNESS = """
import json, sys, time, tracemalloc
PATH, TOPICS, TYPES = sys.argv[1], {topics!r}, {types!r}
{imports}
if sys.argv[2] == "memory":
    tracemalloc.start()
start = time.perf_counter()
{body}
seconds = time.perf_counter() - start
peak = tracemalloc.get_traced_memory()[1] if tracemalloc.is_tracing() else 0
print(json.dumps({{"seconds": seconds, "records": records, "peak_mb": peak / 1e6}}))
"""


def _measured(body: str, path: Path, tree: Path = ROOT) -> dict[str, float]:
    """The median of 3 runs' seconds and their records; the peak of the memory allocated
    while reading (tracemalloc, numpy's arrays included) in a fourth, untimed run."""
    imports = "\n".join(line for line in body.splitlines() if line.startswith(("from", "import")))
    rest = "\n".join(line for line in body.splitlines() if not line.startswith(("from", "import")))
    script = _HARNESS.format(topics=_ULOG_TOPICS, types=_DF_TYPES, imports=imports, body=rest)
    env = {**os.environ, "PYTHONPATH": str(tree)}
    runs = []
    for what in ("time", "time", "time", "memory"):
        done = subprocess.run(
            [sys.executable, "-c", script, str(path), what],
            env=env, cwd=tree, check=True, capture_output=True, text=True,
        )  # fmt: skip
        runs.append(json.loads(done.stdout.strip().splitlines()[-1]))
    timed = sorted(runs[:3], key=lambda r: r["seconds"])
    return {**timed[1], "peak_mb": runs[3]["peak_mb"]}


def bench_mavlogdump(path: Path) -> float:
    """Seconds mavlogdump.py takes to print every record of `path` (to /dev/null)."""
    tool = shutil.which("mavlogdump.py") or str(Path(sys.executable).parent / "mavlogdump.py")
    start = time.perf_counter()
    with open(os.devnull, "wb") as null:
        subprocess.run([sys.executable, tool, str(path)], stdout=null, check=True)
    return time.perf_counter() - start


def bench_onboard(folder: Path, copies: int, before: Path | None) -> list[str]:
    """The Markdown lines of the onboard section: each format's long log, read by each reader."""
    rows: list[tuple[str, str, dict[str, float]]] = []
    sizes = {}
    for suffix, make, baseline in (
        (".ulg", long_ulog, _PYULOG),
        (".bin", long_dataflash, _DFREADER),
    ):
        path = folder / f"long{suffix}"
        make(path, copies)
        sizes[suffix] = path.stat().st_size / 1e6
        ours = _measured(_OURS, path)
        rows.append((suffix, "bee-gcs `OnboardReader` (this tree)", ours))
        if before is not None:
            rows.append(
                (
                    suffix,
                    f"bee-gcs `OnboardReader` at {_commit(before)}",
                    _measured(_OURS, path, before),
                )
            )
        name = (
            "pyulog `ULog(path, topics)`"
            if suffix == ".ulg"
            else "DFReader `recv_match(type)` loop"
        )
        rows.append((suffix, name, _measured(baseline, path)))
        if suffix == ".bin":
            rows.append(
                (
                    suffix,
                    "mavlogdump.py > /dev/null (a process)",
                    {
                        "seconds": bench_mavlogdump(path),
                        "records": ours["records"],
                        "peak_mb": float("nan"),
                    },
                )
            )
        print(f"{suffix}: {rows[-1]}", flush=True)
    lines = [
        "## Onboard logs (.bin, .ulg)",
        "",
        f"Logs: the real fixtures' data repeated {copies} times (tools/bench_onboard.py): "
        f".ulg {sizes['.ulg']:.1f} MB (PX4 v1.16-dev, 8 topics), "
        f".bin {sizes['.bin']:.1f} MB (ArduCopter 4.7-dev, trimmed). Records: those of the "
        "topics / types replay reads, the same count for every reader of a file (ours "
        "turns each into the MAVLink frame a tlog would hold, the others only parse). Each "
        "reader in its own process, median of 3; peak memory: the most allocated at once "
        "while reading (tracemalloc, in a 4th run), the file's bytes included if it keeps them.",
        "",
        "| file | reader | seconds | records/s | peak MB | vs baseline |",
        "|---|---|---:|---:|---:|---:|",
    ]
    for suffix in (".ulg", ".bin"):
        mine = [r for r in rows if r[0] == suffix]
        base = mine[-2] if suffix == ".bin" else mine[-1]
        for _, name, m in mine:
            records = mine[0][2]["records"]
            peak = f"{m['peak_mb']:.1f}" if m["peak_mb"] == m["peak_mb"] else "n/a"
            lines.append(
                f"| {suffix} | {name} | {m['seconds']:.3f} | {records / m['seconds']:,.0f} | "
                f"{peak} | {base[2]['seconds'] / m['seconds']:.2f}x |"
            )
    seconds = {(r[0], r[1]): r[2]["seconds"] for r in rows}
    ours = seconds[(".ulg", rows[0][1])]
    ulg = seconds[(".ulg", "pyulog `ULog(path, topics)`")] / ours
    ours = seconds[(".bin", rows[0][1])]
    dump = seconds[(".bin", "mavlogdump.py > /dev/null (a process)")] / ours
    loop = seconds[(".bin", "DFReader `recv_match(type)` loop")] / ours
    lines += [
        "",
        f"Targets (issue 23), ours >= the format's own reader: .ulg vs pyulog {ulg:.2f}x "
        f"({_met(ulg)}); .bin vs mavlogdump.py {dump:.2f}x ({_met(dump)}), vs the DFReader "
        f"loop ours runs on {loop:.2f}x ({_met(loop)}).",
    ]
    return lines


def _met(ratio: float) -> str:
    return "met" if ratio >= 1.0 else "**missed**"


def _commit(tree: Path) -> str:
    done = subprocess.run(
        ["git", "-C", str(tree), "rev-parse", "--short", "HEAD"],
        capture_output=True, text=True, check=False,
    )  # fmt: skip
    return done.stdout.strip() or str(tree)
