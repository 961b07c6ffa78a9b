"""Shared frozen value types: the mission clock, setpoints, telemetry samples, vehicle states."""

from __future__ import annotations

import time
from dataclasses import dataclass, field, fields
from enum import Enum
from typing import Any, Literal

from bee_gcs.errors import InternalError

# A vehicle id: its sysid, + this for each earlier connection (in the mission's or --connect's
# order) with a vehicle of that sysid: two networks' sysid 1 are vehicles 1 and 1001
# (link.identity).
CONNECTION_ID_STRIDE = 1000

# What the flight tells the operator about (MQTT events, the log).
EventKind = Literal[
    "hotspot_covered",
    "hotspot_detected",  # a detection fed to the flight: the camera's, or from the topic
    "vehicle_lost",
    "vehicle_rejoined",  # back in the plan: its link returned, or the operator's rejoin
    "vehicle_left_plan",  # a pilot or the autopilot took it (its role says which)
    "vehicle_quarantined",  # a second source claimed its sysid
    "failsafe",
    "phase_changed",
    "separation_breach",  # two airborne vehicles closer than safety.min_separation_m
    "separation_hold",  # the watchdog holds a vehicle of ours apart from another
    "separation_resumed",  # ...and it is clear again, back in the plan
    "sensor_released",  # a release acknowledged (issue 20): hotspot, sortie, drop point
    "sortie_changed",  # home early on its battery, waiting for `reloaded`, the next sortie
]


@dataclass(frozen=True)
class MissionClock:
    """Mission time: wall time since `start_monotonic_s`, sped up by `speedup`.

    The stub can run K times faster than real time; every rate and timeout of
    the GCS is in mission time, so a sped-up flight behaves like a real-time one.
    """

    speedup: float = 1.0
    start_monotonic_s: float = field(default_factory=time.monotonic)

    def now_s(self) -> float:
        """Mission seconds since the start."""
        return (time.monotonic() - self.start_monotonic_s) * self.speedup

    def wall_s(self, mission_s: float) -> float:
        """Wall-clock seconds that `mission_s` mission seconds take."""
        return mission_s / self.speedup


class Autopilot(Enum):
    """The autopilot dialect a vehicle speaks, from HEARTBEAT.autopilot."""

    UNKNOWN = "unknown"
    ARDUPILOT = "ardupilot"
    PX4 = "px4"


class LandedState(Enum):
    """MAV_LANDED_STATE, or UNKNOWN when the vehicle never said."""

    UNKNOWN = 0
    ON_GROUND = 1
    IN_AIR = 2
    TAKEOFF = 3
    LANDING = 4


@dataclass(frozen=True)
class GlobalSetpoint:
    """A position setpoint: WGS84 and metres above the vehicle's home."""

    lat_deg: float
    lon_deg: float
    rel_alt_m: float


@dataclass(frozen=True)
class LinkQuality:
    """What one vehicle's link delivered: frames, losses and rejects."""

    received: int = 0
    sequence_gaps: int = 0  # frames missing from the vehicle's sequence numbers
    crc_errors: int = 0
    bad_signatures: int = 0
    replayed: int = 0  # signed frames not newer than their stream's last: rejected

    @property
    def quality_pct(self) -> float:
        """Share of the frames the vehicle sent that arrived intact (100 before any)."""
        total = self.received + self.sequence_gaps + self.crc_errors + self.bad_signatures
        return 100.0 if total == 0 else 100.0 * self.received / total


@dataclass(frozen=True)
class VehicleState:
    """Everything known about one vehicle from its telemetry, at one instant."""

    sysid: int  # the vehicle id (link.identity): its sysid, unless another network has it
    autopilot: Autopilot = Autopilot.UNKNOWN
    mode: str = "?"
    custom_mode: int = -1
    mode_since_s: float | None = None  # mission time its mode was first heard
    armed: bool = False
    landed: LandedState = LandedState.UNKNOWN
    lat_deg: float | None = None
    lon_deg: float | None = None
    alt_amsl_m: float | None = None
    rel_alt_m: float | None = None
    velocity_ned_m_s: tuple[float, float, float] = (0.0, 0.0, 0.0)
    heading_deg: float | None = None
    battery_pct: float | None = None
    gps_fix: int = 0
    satellites: int = 0
    estimator_ready: bool = False
    home_lat_deg: float | None = None
    home_lon_deg: float | None = None
    last_heard_s: float | None = None  # mission time of the last message
    position_t_s: float | None = None  # mission time of the last GLOBAL_POSITION_INT
    # ...and the vehicle's own clock in it: seconds since its boot (time_boot_ms), None
    # if it sends none. Real autopilots wrap it after 49.7 days; the stub sends sim time.
    vehicle_clock_s: float | None = None
    link: LinkQuality = LinkQuality()

    def age_s(self, now_s: float) -> float:
        """Mission seconds since the vehicle was last heard (inf if never)."""
        return float("inf") if self.last_heard_s is None else now_s - self.last_heard_s

    @property
    def on_ground(self) -> bool:
        """Disarmed, or armed but saying it is on the ground."""
        return (not self.armed) or self.landed is LandedState.ON_GROUND

    def updated(self, changes: dict[str, Any]) -> VehicleState:
        """`dataclasses.replace(self, **changes)` without its walk over every field.

        A link rebuilds its state after each message read, thousands of times a second
        at 250 vehicles: 7.8 us by replace, 1.0 us here (issue 24). There is no
        __post_init__, so copying the fields is all that replace does.
        """
        if not changes.keys() <= _STATE_FIELDS:
            unknown = sorted(changes.keys() - _STATE_FIELDS)
            raise InternalError(f"bug: not VehicleState fields: {unknown}")
        new = object.__new__(VehicleState)
        new.__dict__.update(self.__dict__)
        new.__dict__.update(changes)
        return new


_STATE_FIELDS = frozenset(f.name for f in fields(VehicleState))


@dataclass(frozen=True)
class TrackSample:
    """One measured position of a vehicle in the mission grid."""

    t_s: float
    x: float
    y: float
    rel_alt_m: float
