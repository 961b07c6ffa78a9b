"""Building .tlog files for the replay tests with pymavlink's own encoders (not our codec)."""

from __future__ import annotations

import struct
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from pymavlink.dialects.v10 import ardupilotmega as mav1
from pymavlink.dialects.v20 import ardupilotmega as mav2

from bee_gcs.geo import cell_to_wgs84
from bee_gcs.mission import Mission

T0_UNIX_S = 1_760_000_000.0  # an arbitrary start of the log
GUIDED, RTL = 4, 6  # ArduCopter custom_mode
ARMED = mav2.MAV_MODE_FLAG_SAFETY_ARMED | mav2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
DISARMED = mav2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED


class _Capture:
    def __init__(self) -> None:
        self.frame = b""

    def write(self, data: bytes) -> None:
        self.frame = bytes(data)


@dataclass
class LogBuilder:
    """Records (t since the log start, frame) from any number of senders, written as a .tlog."""

    mission: Mission
    records: list[tuple[float, bytes]] = field(default_factory=list)
    _senders: dict[tuple[int, int, int], Any] = field(default_factory=dict)

    def _mav(self, sysid: int, compid: int, version: int) -> Any:
        key = (sysid, compid, version)
        if key not in self._senders:
            dialect = mav2 if version == 2 else mav1
            self._senders[key] = dialect.MAVLink(_Capture(), srcSystem=sysid, srcComponent=compid)
        return self._senders[key]

    def add(
        self,
        t_s: float,
        sysid: int,
        message_name: str,
        *,
        compid: int = 1,
        version: int = 2,
        **fields: Any,
    ) -> bytes:
        mav = self._mav(sysid, compid, version)
        dialect = mav2 if version == 2 else mav1
        cls = getattr(dialect, f"MAVLink_{message_name.lower()}_message")
        mav.send(cls(**fields))
        frame: bytes = mav.file.frame
        self.records.append((t_s, frame))
        return frame

    def heartbeat(
        self,
        t_s: float,
        sysid: int,
        *,
        armed: bool = True,
        custom_mode: int = GUIDED,
        autopilot: int = mav2.MAV_AUTOPILOT_ARDUPILOTMEGA,
        mav_type: int = mav2.MAV_TYPE_QUADROTOR,
        compid: int = 1,
        version: int = 2,
    ) -> bytes:
        return self.add(
            t_s,
            sysid,
            "HEARTBEAT",
            compid=compid,
            version=version,
            type=mav_type,
            autopilot=autopilot,
            base_mode=ARMED if armed else DISARMED,
            custom_mode=custom_mode,
            system_status=mav2.MAV_STATE_ACTIVE,
            mavlink_version=3,
        )

    def position(
        self,
        t_s: float,
        sysid: int,
        xy: Iterable[float],
        *,
        rel_alt_m: float = 30.0,
        version: int = 2,
    ) -> bytes:
        lat, lon = cell_to_wgs84(self.mission, np.asarray(list(xy), dtype=np.float64))
        return self.add(
            t_s,
            sysid,
            "GLOBAL_POSITION_INT",
            version=version,
            time_boot_ms=int(t_s * 1000),
            lat=round(float(lat) * 1e7),
            lon=round(float(lon) * 1e7),
            alt=int((self.mission.origin.alt_m + rel_alt_m) * 1000),
            relative_alt=int(rel_alt_m * 1000),
            vx=0,
            vy=0,
            vz=0,
            hdg=0,
        )

    def statustext(
        self, t_s: float, sysid: int, text: str, severity: int = mav2.MAV_SEVERITY_WARNING
    ) -> bytes:
        return self.add(
            t_s, sysid, "STATUSTEXT", severity=severity, text=text.encode(), id=0, chunk_seq=0
        )

    def data(self) -> bytes:
        out = bytearray()
        for t_s, frame in sorted(self.records, key=lambda r: r[0]):
            out += struct.pack(">Q", int((T0_UNIX_S + t_s) * 1e6)) + frame
        return bytes(out)

    def write(self, path: Path) -> Path:
        path.write_bytes(self.data())
        return path


def two_vehicle_flight(mission: Mission) -> LogBuilder:
    """The hand-computable flight of test_replay: see the comments there."""
    log = LogBuilder(mission)
    log.heartbeat(
        0.0,
        255,
        armed=False,
        custom_mode=0,
        autopilot=mav2.MAV_AUTOPILOT_INVALID,
        mav_type=mav2.MAV_TYPE_GCS,
        compid=190,
    )
    for second in range(22):
        t = float(second)
        for sysid in (1, 2):
            if second <= 20:
                log.heartbeat(
                    t + 0.01 * sysid, sysid, armed=True, custom_mode=RTL if second == 20 else GUIDED
                )
            else:
                log.heartbeat(t + 0.01 * sysid, sysid, armed=False, custom_mode=RTL)
        if second <= 19:
            log.position(t + 0.5, 1, (second, 5))
            log.position(t + 0.5, 2, (19 - second, 15))
    log.heartbeat(0.2, 1, compid=154, mav_type=mav2.MAV_TYPE_GIMBAL)  # not an autopilot
    log.statustext(12.2, 1, "Battery Failsafe", severity=mav2.MAV_SEVERITY_CRITICAL)
    log.statustext(13.2, 1, "all is well", severity=mav2.MAV_SEVERITY_INFO)
    return log
