"""PX4's onboard log (ULog .ulg) as the facts replay needs, read by pyulog.

pyulog parses the file whole (it resynchronises past corrupt bytes and stops at a
truncated message, flagging `file_corruption`). Read here: the MAV_SYS_ID
parameter (who the vehicle is), vehicle_global_position (positions; the GPS's
while the estimator has none), vehicle_status (nav_state as the HEARTBEAT's
custom_mode, arming_state), battery_status (remaining) and home_position (the
altitude above home). The clock: vehicle_gps_position's (or sensor_gps's)
time_utc_usec against its boot timestamp gives Unix time for every record; a log
whose GPS never gave UTC (PX4 SITL's SIH GPS sends 0) is placed by the file's
modification time, which is when the logger wrote its last message.
"""

from __future__ import annotations

import contextlib
import io
import struct
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from bee_gcs.link.codec.dataflash import OnboardFact, OnboardStats
from bee_gcs.link.modes import custom_mode_of
from bee_gcs.link.ulog_blocks import UlogColumns, read_columns
from bee_gcs.model import Autopilot

_GPS_FIELDS = (
    "time_utc_usec", "fix_type", "latitude_deg", "longitude_deg", "altitude_msl_m",
    "lat", "lon", "alt",
)  # fmt: skip
_FIELDS = {  # topic: the fields read (and its timestamp)
    "vehicle_global_position": ("lat", "lon", "alt"),
    "vehicle_gps_position": _GPS_FIELDS,
    "sensor_gps": _GPS_FIELDS,
    "vehicle_status": ("nav_state", "arming_state"),
    "battery_status": ("remaining",),
    "home_position": ("alt",),
}
# vehicle_status.nav_state (PX4 vehicle_status.msg) as the mode names of link.modes.
_NAV_STATE_MODES = {
    0: "MANUAL", 1: "ALTCTL", 2: "POSCTL", 3: "AUTO.MISSION", 4: "AUTO.LOITER",
    5: "AUTO.RTL", 10: "ACRO", 14: "OFFBOARD", 15: "STABILIZED", 17: "AUTO.TAKEOFF",
    18: "AUTO.LAND", 20: "AUTO.PRECLAND",
}  # fmt: skip
_ARMING_STATE_ARMED = 2
_GPS_3D_FIX = 3
_BLOCK = 4096  # facts made at a time


_ULOG_HEADER_BYTES = 16
_MESSAGE_HEADER = struct.Struct("<HB")
_MESSAGE_TYPES = frozenset(b"BFIMPQADLCSOR")


class UlogError(Exception):
    """The file cannot be read as a ULog at all."""


def read_ulog(path: Path, stats: OnboardStats) -> Iterator[OnboardFact]:
    """The facts of a ULog in time order; damage counted in `stats`."""
    read = read_columns(path, _FIELDS)
    if read is None:
        read = _read_by_pyulog(path, stats)
    topics = read.topics
    stats.bytes_read = path.stat().st_size
    stats.records = sum(len(d["timestamp"]) for d in topics.values())
    offset_s = _utc_offset_s(topics)
    if offset_s is None:
        offset_s = path.stat().st_mtime - read.last_timestamp_us * 1e-6
    sysid = read.parameters.get("MAV_SYS_ID")
    first_t = min(
        (float(d["timestamp"][0]) for d in topics.values() if len(d["timestamp"])), default=0.0
    )
    said = OnboardFact(first_t * 1e-6 + offset_s, "sysid", (int(sysid or 1),))
    yield from _in_time_order([_listed([said]), *_streams(topics, offset_s)])


class _Stream(NamedTuple):
    """Facts of one kind in the log's order: their times, and the facts at some indices."""

    t: np.ndarray
    facts: Callable[[np.ndarray], list[OnboardFact]]


def _listed(facts: list[OnboardFact]) -> _Stream:
    t = np.array([f.t_unix_s for f in facts], dtype=np.float64)
    return _Stream(t, lambda at: [facts[k] for k in at.tolist()])


def _in_time_order(streams: list[_Stream]) -> Iterator[OnboardFact]:
    """The facts of every stream by time, ties in stream order (a stable sort of them all,
    as one list sorted by time would give), made a block at a time: only the times of all
    are held, not a fact object of each."""
    starts = np.cumsum([0] + [len(s.t) for s in streams])
    order = np.argsort(np.concatenate([s.t for s in streams]), kind="stable")
    for lo in range(0, len(order), _BLOCK):
        block = order[lo : lo + _BLOCK]
        which = np.searchsorted(starts, block, side="right") - 1
        out: list[OnboardFact | None] = [None] * len(block)
        for k, stream in enumerate(streams):
            (where,) = np.nonzero(which == k)
            if len(where):
                for at, fact in zip(
                    where.tolist(), stream.facts(block[where] - starts[k]), strict=True
                ):
                    out[at] = fact
        yield from (f for f in out if f is not None)


def _read_by_pyulog(path: Path, stats: OnboardStats) -> UlogColumns:
    """What link.ulog_blocks does not vouch for (damage above all): pyulog reads it whole."""
    from pyulog import ULog

    noise = io.StringIO()  # pyulog prints what it skipped: counted instead
    with (
        path.open("rb") as file,
        contextlib.redirect_stdout(noise),
        contextlib.redirect_stderr(noise),
    ):
        try:
            ulog = ULog(file, list(_FIELDS), disable_str_exceptions=True)
        except Exception as exc:  # pyulog raises a bare Exception for a bad header
            stats.bad_records += 1
            raise UlogError(str(exc) or type(exc).__name__) from exc
    _count_damage(path, stats, resynced=bool(ulog.file_corruption))
    topics = {d.name: d.data for d in ulog.data_list if d.multi_id == 0}
    return UlogColumns(topics, ulog.initial_parameters, ulog.last_timestamp)


def _count_damage(path: Path, stats: OnboardStats, *, resynced: bool) -> None:
    """A message of an unknown type (bytes overwritten) and a last message cut short
    (a truncated file) are each one bad record, all bytes from there on bad: pyulog stops
    at either, silently, unless the log has the sync messages it resynchronises on."""
    data = path.read_bytes()
    at, end = _ULOG_HEADER_BYTES, len(data)
    while at + _MESSAGE_HEADER.size <= end:
        size, kind = _MESSAGE_HEADER.unpack_from(data, at)
        if kind not in _MESSAGE_TYPES or at + _MESSAGE_HEADER.size + size > end:
            break
        at += _MESSAGE_HEADER.size + size
    if at < end:
        stats.bad_records += 1
        stats.bad_bytes += end - at
    elif resynced:
        stats.bad_records += 1


def _gps_degrees(gps: Mapping[str, Any]) -> tuple[Any, Any, Any]:
    """Latitude, longitude (degrees) and altitude (m AMSL): PX4 1.14 on logs them so
    (latitude_deg, longitude_deg, altitude_msl_m), older PX4 as 1e-7 degrees and mm."""
    if "latitude_deg" in gps:
        return gps["latitude_deg"], gps["longitude_deg"], gps["altitude_msl_m"]
    return gps["lat"] * 1e-7, gps["lon"] * 1e-7, gps["alt"] * 1e-3


def _utc_offset_s(topics: Mapping[str, Any]) -> float | None:
    for name in ("vehicle_gps_position", "sensor_gps"):
        gps = topics.get(name)
        if gps is None:
            continue
        for t, utc in zip(gps["timestamp"], gps["time_utc_usec"], strict=True):
            if utc > 0:
                return (float(utc) - float(t)) * 1e-6
    return None


def _streams(topics: Mapping[str, Any], offset_s: float) -> list[_Stream]:
    home = topics.get("home_position")
    home_alt = float(home["alt"][0]) if home is not None and len(home["alt"]) else None
    streams = []
    status = topics.get("vehicle_status")
    if status is not None:
        streams.append(_listed(list(_status_facts(status, offset_s))))
    pos = topics.get("vehicle_global_position")
    if pos is not None:
        if home_alt is None and len(pos["alt"]):
            home_alt = float(pos["alt"][0])
        streams.append(_positions(pos, offset_s, home_alt or 0.0))
    else:
        gps = topics.get("vehicle_gps_position")
        if gps is not None:
            streams.append(_listed(list(_gps_facts(gps, offset_s, home_alt))))
    battery = topics.get("battery_status")
    if battery is not None:
        kept = battery["remaining"] >= 0
        t = battery["timestamp"][kept].astype(np.float64) * 1e-6 + offset_s
        pct = battery["remaining"][kept].astype(np.float64) * 100.0
        streams.append(
            _Stream(
                t,
                lambda at: [
                    OnboardFact(t_s, "battery", (p,))
                    for t_s, p in zip(t[at].tolist(), pct[at].tolist(), strict=True)
                ],
            )
        )
    return streams


def _positions(pos: Mapping[str, Any], offset_s: float, home_alt: float) -> _Stream:
    """Whole columns at once, each value the same float the per-record sums gave."""
    t = pos["timestamp"].astype(np.float64) * 1e-6 + offset_s
    lat, lon = pos["lat"].astype(np.float64), pos["lon"].astype(np.float64)
    rel = pos["alt"].astype(np.float64) - home_alt

    def facts(at: np.ndarray) -> list[OnboardFact]:
        return [
            OnboardFact(t_s, "position", (la, lo, r, None))
            for t_s, la, lo, r in zip(
                t[at].tolist(), lat[at].tolist(), lon[at].tolist(), rel[at].tolist(), strict=True
            )
        ]

    return _Stream(t, facts)


def _status_facts(status: Mapping[str, Any], offset_s: float) -> Iterator[OnboardFact]:
    mode, armed = -1, None
    for t, nav, arming in zip(
        status["timestamp"], status["nav_state"], status["arming_state"], strict=True
    ):
        t_s = float(t) * 1e-6 + offset_s
        name = _NAV_STATE_MODES.get(int(nav))
        if name is not None and int(nav) != mode:
            mode = int(nav)
            yield OnboardFact(t_s, "mode", (custom_mode_of(Autopilot.PX4, name),))
        now_armed = int(arming) == _ARMING_STATE_ARMED
        if now_armed != armed:
            armed = now_armed
            yield OnboardFact(t_s, "armed", (now_armed,))


def _gps_facts(
    gps: Mapping[str, Any], offset_s: float, home_alt: float | None
) -> Iterator[OnboardFact]:
    """Positions from the GPS while the estimator logs none (their own float32 sums)."""
    base = None
    for t, lat, lon, amsl, fix in zip(
        gps["timestamp"], *_gps_degrees(gps), gps["fix_type"], strict=True
    ):
        if fix < _GPS_3D_FIX:
            continue
        base = amsl if base is None else base
        ref = home_alt if home_alt is not None else base
        yield OnboardFact(float(t) * 1e-6 + offset_s, "position", (lat, lon, amsl - ref, None))
