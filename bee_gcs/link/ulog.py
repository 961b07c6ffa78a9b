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
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from bee_gcs.link.codec.dataflash import OnboardFact, OnboardStats
from bee_gcs.link.modes import custom_mode_of
from bee_gcs.model import Autopilot

_TOPICS = [
    "vehicle_global_position",
    "vehicle_gps_position",
    "sensor_gps",
    "vehicle_status",
    "battery_status",
    "home_position",
]
# vehicle_status.nav_state (PX4 vehicle_status.msg) as the mode names of link.modes.
_NAV_STATE_MODES = {
    0: "MANUAL", 1: "ALTCTL", 2: "POSCTL", 3: "AUTO.MISSION", 4: "AUTO.LOITER",
    5: "AUTO.RTL", 10: "ACRO", 14: "OFFBOARD", 15: "STABILIZED", 17: "AUTO.TAKEOFF",
    18: "AUTO.LAND", 20: "AUTO.PRECLAND",
}  # fmt: skip
_ARMING_STATE_ARMED = 2
_GPS_3D_FIX = 3


_ULOG_HEADER_BYTES = 16
_MESSAGE_HEADER = struct.Struct("<HB")
_MESSAGE_TYPES = frozenset(b"BFIMPQADLCSOR")


class UlogError(Exception):
    """The file cannot be read as a ULog at all."""


def read_ulog(path: Path, stats: OnboardStats) -> Iterator[OnboardFact]:
    """The facts of a ULog in time order; damage counted in `stats`."""
    from pyulog import ULog

    noise = io.StringIO()  # pyulog prints what it skipped: counted instead
    with (
        path.open("rb") as file,
        contextlib.redirect_stdout(noise),
        contextlib.redirect_stderr(noise),
    ):
        try:
            ulog = ULog(file, _TOPICS, disable_str_exceptions=True)
        except Exception as exc:  # pyulog raises a bare Exception for a bad header
            stats.bad_records += 1
            raise UlogError(str(exc) or type(exc).__name__) from exc
    stats.bytes_read = path.stat().st_size
    _count_damage(path, stats, resynced=bool(ulog.file_corruption))
    topics = {d.name: d.data for d in ulog.data_list if d.multi_id == 0}
    stats.records = sum(len(d["timestamp"]) for d in topics.values())
    offset_s = _utc_offset_s(topics)
    if offset_s is None:
        offset_s = path.stat().st_mtime - ulog.last_timestamp * 1e-6
    sysid = ulog.initial_parameters.get("MAV_SYS_ID")
    facts: list[OnboardFact] = []
    first_t = min(
        (float(d["timestamp"][0]) for d in topics.values() if len(d["timestamp"])), default=0.0
    )
    facts.append(OnboardFact(first_t * 1e-6 + offset_s, "sysid", (int(sysid or 1),)))
    facts.extend(_facts(topics, offset_s))
    facts.sort(key=lambda f: f.t_unix_s)
    yield from facts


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


def _gps_degrees(gps: dict[str, Any]) -> tuple[Any, Any, Any]:
    """Latitude, longitude (degrees) and altitude (m AMSL): PX4 1.14 on logs them so
    (latitude_deg, longitude_deg, altitude_msl_m), older PX4 as 1e-7 degrees and mm."""
    if "latitude_deg" in gps:
        return gps["latitude_deg"], gps["longitude_deg"], gps["altitude_msl_m"]
    return gps["lat"] * 1e-7, gps["lon"] * 1e-7, gps["alt"] * 1e-3


def _utc_offset_s(topics: dict[str, Any]) -> float | None:
    for name in ("vehicle_gps_position", "sensor_gps"):
        gps = topics.get(name)
        if gps is None:
            continue
        for t, utc in zip(gps["timestamp"], gps["time_utc_usec"], strict=True):
            if utc > 0:
                return (float(utc) - float(t)) * 1e-6
    return None


def _facts(topics: dict[str, Any], offset_s: float) -> Iterator[OnboardFact]:
    home = topics.get("home_position")
    home_alt = float(home["alt"][0]) if home is not None and len(home["alt"]) else None
    status = topics.get("vehicle_status")
    if status is not None:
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
    pos = topics.get("vehicle_global_position")
    if pos is not None:
        if home_alt is None and len(pos["alt"]):
            home_alt = float(pos["alt"][0])
        for t, lat, lon, alt in zip(
            pos["timestamp"], pos["lat"], pos["lon"], pos["alt"], strict=True
        ):
            rel = float(alt) - (home_alt or 0.0)
            yield OnboardFact(
                float(t) * 1e-6 + offset_s, "position", (float(lat), float(lon), rel, None)
            )
    else:
        gps = topics.get("vehicle_gps_position")
        if gps is not None:
            base = None
            for t, lat, lon, amsl, fix in zip(
                gps["timestamp"], *_gps_degrees(gps), gps["fix_type"], strict=True
            ):
                if fix < _GPS_3D_FIX:
                    continue
                base = amsl if base is None else base
                ref = home_alt if home_alt is not None else base
                yield OnboardFact(
                    float(t) * 1e-6 + offset_s, "position", (lat, lon, amsl - ref, None)
                )
    battery = topics.get("battery_status")
    if battery is not None:
        for t, remaining in zip(battery["timestamp"], battery["remaining"], strict=True):
            if remaining >= 0:
                yield OnboardFact(
                    float(t) * 1e-6 + offset_s, "battery", (float(remaining) * 100.0,)
                )
