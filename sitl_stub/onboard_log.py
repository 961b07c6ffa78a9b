"""`--onboard-log DIR`: each vehicle writes its own log, as an autopilot does on its SD card.

Stand-ins for the real ones (docs/STUB.md), small but in the real formats, so that
`bee-gcs replay` can be tested on onboard logs with no autopilot built:
ArduPilot a DataFlash `.bin` (FMT records, then PARM SYSID_THISMAV, GPS with
GWk/GMS, POS, MODE, BAT, EV arm/disarm), PX4 a ULog `.ulg` (header, flag bits,
formats, the MAV_SYS_ID parameter, add_logged, data of vehicle_gps_position,
vehicle_global_position, vehicle_status, battery_status). The GPS clock is the
stub's start (Unix time) plus sim time: at `--speedup` it runs faster than the
wall, as a real SITL's does. Records are flushed every second of sim time, so a
killed stub leaves a log cut at a record boundary at worst (or mid-record: read
up to the damage).
"""

from __future__ import annotations

import struct
import time
from pathlib import Path
from typing import BinaryIO

from sitl_stub.onboard_ulog import UlogWriter
from sitl_stub.state import OnboardLog, VehicleState
from sitl_stub.telemetry import reported_ned

SAMPLE_PERIOD_S = 0.1  # positions at 10 Hz of sim time, as ArduPilot's POS
_BATTERY_PERIOD_S = 1.0
_FLUSH_PERIOD_S = 1.0
_GPS_EPOCH_UNIX_S = 315964800.0  # 1980-01-06
_LEAP_S = 18.0  # GPS - UTC since 2017
_WEEK_S = 7 * 86400.0
_EV_ARMED, _EV_DISARMED = 10, 11

# DataFlash: a record is 0xA3 0x95 type, then its fields; FMT (type 128) defines the types.
_HEAD = b"\xa3\x95"
_FMT = struct.Struct("<BB4s16s64s")
_FORMATS = {  # name: (type, format, columns)
    "PARM": (64, "QNf", "TimeUS,Name,Value"),
    "GPS": (65, "QBIHBLLf", "TimeUS,Status,GMS,GWk,NSats,Lat,Lng,Alt"),
    "POS": (66, "QLLff", "TimeUS,Lat,Lng,Alt,RelHomeAlt"),
    "MODE": (67, "QMBB", "TimeUS,Mode,ModeNum,Rsn"),
    "BAT": (68, "QBffB", "TimeUS,Inst,Volt,Curr,RemPct"),
    "EV": (69, "QB", "TimeUS,Id"),
}
_STRUCT_OF = {"Q": "Q", "B": "B", "I": "I", "H": "H", "L": "i", "f": "f", "M": "B", "N": "16s"}


class DataflashWriter:
    """One vehicle's DataFlash log."""

    def __init__(self, path: Path, sysid: int, start_unix_s: float, *, sysid_param: str) -> None:
        self._file: BinaryIO = path.open("wb")
        self._start_unix_s = start_unix_s
        self._structs: dict[str, struct.Struct] = {}
        for name, (mtype, fmt, columns) in _FORMATS.items():
            body = struct.Struct("<" + "".join(_STRUCT_OF[c] for c in fmt))
            self._structs[name] = body
            self._file.write(
                _HEAD
                + b"\x80"
                + _FMT.pack(mtype, 3 + body.size, name.encode(), fmt.encode(), columns.encode())
            )
        self._record("PARM", 0, sysid_param.encode(), float(sysid))
        self._state = _Sampled()

    def _record(self, name: str, *fields: object) -> None:
        self._file.write(_HEAD + bytes([_FORMATS[name][0]]) + self._structs[name].pack(*fields))

    def sample(self, v: VehicleState, now_s: float) -> None:
        us = int(now_s * 1e6)
        s = self._state
        if v.mode.custom_mode != s.custom_mode:
            s.custom_mode = v.mode.custom_mode
            self._record("MODE", us, s.custom_mode, s.custom_mode, 0)
        if v.armed != s.armed:
            s.armed = v.armed
            self._record("EV", us, _EV_ARMED if v.armed else _EV_DISARMED)
        if v.gps_ok and s.due(now_s):
            lat, lon, amsl, rel = _position(v)
            gps_s = self._start_unix_s + now_s - _GPS_EPOCH_UNIX_S + _LEAP_S
            week = int(gps_s // _WEEK_S)
            gms = round((gps_s - week * _WEEK_S) * 1000.0)
            lat7, lon7 = int(lat * 1e7), int(lon * 1e7)
            self._record("GPS", us, 3, gms, week, 14, lat7, lon7, amsl)
            if v.position_ok:
                self._record("POS", us, lat7, lon7, amsl, rel)
        if s.battery_due(now_s):
            self._record(
                "BAT", us, 0, 16.8 * v.battery_pct / 100.0, v.current_a, round(v.battery_pct)
            )
        if s.flush_due(now_s):
            self._file.flush()

    def close(self) -> None:
        self._file.close()


class _Sampled:
    """What a writer last wrote, and when each kind of record is next due."""

    def __init__(self) -> None:
        self.custom_mode = -1
        self.armed = False
        self._next = {"pos": 0.0, "bat": 0.0, "flush": 0.0}

    def _due(self, what: str, now_s: float, period_s: float) -> bool:
        if now_s + 1e-9 < self._next[what]:
            return False
        self._next[what] = max(self._next[what] + period_s, now_s)
        return True

    def due(self, now_s: float) -> bool:
        return self._due("pos", now_s, SAMPLE_PERIOD_S)

    def battery_due(self, now_s: float) -> bool:
        return self._due("bat", now_s, _BATTERY_PERIOD_S)

    def flush_due(self, now_s: float) -> bool:
        return self._due("flush", now_s, _FLUSH_PERIOD_S)


def _position(v: VehicleState) -> tuple[float, float, float, float]:
    """Latitude, longitude, altitude AMSL and above home, as GLOBAL_POSITION_INT says them."""
    n, e, d = reported_ned(v)
    lat, lon = v.world.to_wgs84(n, e)
    return lat, lon, v.world.home_alt_m - d, v.home_or_boot_ned[2] - d


class OnboardLogs:
    """The logs of every vehicle of the fleet in DIR (sysid<N>.bin or .ulg); none without DIR."""

    def __init__(
        self, directory: Path | None, vehicles: list[VehicleState], autopilot: str
    ) -> None:
        self._writers: list[OnboardLog] = []
        if directory is None:
            return
        directory.mkdir(parents=True, exist_ok=True)
        start_unix_s = time.time()
        for v in vehicles:
            if autopilot == "px4":
                path = directory / f"sysid{v.sysid}.ulg"
                self._writers.append(UlogPx4Writer(path, v.sysid, start_unix_s))
            else:
                path = directory / f"sysid{v.sysid}.bin"
                writer = DataflashWriter(
                    path, v.sysid, start_unix_s, sysid_param=v.dialect.sysid_param
                )
                self._writers.append(writer)
            v.onboard_log = self._writers[-1]

    def close(self) -> None:
        for w in self._writers:
            w.close()


# PX4 vehicle_status.nav_state of the stub's PX4 modes (vehicle_status.msg).
_NAV_STATE = {
    "MANUAL": 0, "ALTCTL": 1, "POSCTL": 2, "AUTO.MISSION": 3, "AUTO.LOITER": 4,
    "AUTO.RTL": 5, "ACRO": 10, "OFFBOARD": 14, "STABILIZED": 15, "AUTO.TAKEOFF": 17,
    "AUTO.LAND": 18, "AUTO.PRECLAND": 20,
}  # fmt: skip
_ARMING_STATE_ARMED, _ARMING_STATE_STANDBY = 2, 1


class UlogPx4Writer:
    """One PX4 vehicle's ULog: the topics replay reads, at the rates of the DataFlash one."""

    def __init__(self, path: Path, sysid: int, start_unix_s: float) -> None:
        self._ulog = UlogWriter(path)
        self._start_unix_s = start_unix_s
        self._ulog.parameter_int32("MAV_SYS_ID", sysid)
        self._state = _Sampled()
        self._nav_state = -1

    def sample(self, v: VehicleState, now_s: float) -> None:
        us = int(now_s * 1e6)
        s = self._state
        nav_state = _NAV_STATE.get(v.mode.name, 4)
        if nav_state != self._nav_state or v.armed != s.armed:
            self._nav_state, s.armed = nav_state, v.armed
            arming = _ARMING_STATE_ARMED if v.armed else _ARMING_STATE_STANDBY
            self._ulog.data("vehicle_status", us, nav_state, arming)
        if v.gps_ok and s.due(now_s):
            lat, lon, amsl, _ = _position(v)
            utc_us = int((self._start_unix_s + now_s) * 1e6)
            self._ulog.data(
                "vehicle_gps_position", us, utc_us, int(lat * 1e7), int(lon * 1e7),
                int(amsl * 1000), 3,
            )  # fmt: skip
            if v.position_ok:
                home = v.home_or_boot_ned
                self._ulog.data("vehicle_global_position", us, lat, lon, amsl)
                if not self._ulog.logged("home_position"):
                    self._ulog.data("home_position", us, lat, lon, v.world.home_alt_m - home[2])
        if s.battery_due(now_s):
            self._ulog.data(
                "battery_status", us, 16.8 * v.battery_pct / 100.0, v.battery_pct / 100.0
            )
        if s.flush_due(now_s):
            self._ulog.flush()

    def close(self) -> None:
        self._ulog.close()
