"""The mission: frozen values, each section declared once, with its constraints.

Pure: no YAML, no pydantic. Constraints are `annotated_types` markers on the
fields; `bee_gcs.mission_file` reads them when it validates a file, so a field
added here is a key of the mission file, with its default and its bounds.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Annotated, Literal

from annotated_types import Ge, Gt, Le, Lt, MinLen

from bee_gcs.errors import Problem
from bee_gcs.geo import Origin

Positive = Annotated[float, Gt(0)]
NonNegative = Annotated[float, Ge(0)]
Percent = Annotated[float, Ge(0), Le(100)]
Probability = Annotated[float, Gt(0), Le(1)]


@dataclass(frozen=True)
class Grid:
    size_x: int
    size_y: int
    cell_m: Positive = 10.0


@dataclass(frozen=True)
class Hotspot:
    """An expert's estimate of a hotspot, in cells; sigma_m 0 and p_exists 1: exact and real."""

    x: float
    y: float
    weight: Positive = 1.0
    sigma_m: NonNegative = 0.0  # 1-sigma position error of the estimate, metres
    p_exists: Probability = 1.0  # the experts' confidence that it is real


@dataclass(frozen=True)
class Sensing:
    """The downward camera: footprint radius at survey altitude, chance one pass detects."""

    detect_radius_m: Positive | None = None  # None: cover_radius cells in metres
    p_detect: Probability = 1.0


@dataclass(frozen=True)
class SearchGoal:
    """How a search ends: how many hotspots the list may lack, how sure the operator wants to be.

    The survey of a searching mission ends once the probability that any hotspot,
    listed or not, remains undetected is below 1 - confidence (docs/MISSION.md).
    """

    unlisted_expected: NonNegative = 0.0  # hotspots the experts may have missed (a Poisson mean)
    confidence: Annotated[float, Gt(0), Lt(1)] = 0.95


@dataclass(frozen=True)
class SearchArea:
    """The polygon setpoints stay inside, in grid cells, with holes (no-fly zones)."""

    exterior: tuple[tuple[float, float], ...]
    holes: tuple[tuple[tuple[float, float], ...], ...] = ()
    fence: tuple[tuple[float, float], ...] = ()  # the exterior widened by the geofence margin


# The vehicles' MAV_TYPEs by name (MAV_TYPE_ in lower case, without the prefix): the
# multirotors fly by default; another type (whose autopilot has other mode numbers) only
# when the mission lists it. Never a ground station, gimbal, camera or other peripheral.
VehicleType = Literal[
    "quadrotor", "coaxial", "helicopter", "hexarotor", "octorotor", "tricopter",
    "dodecarotor", "decarotor", "generic_multirotor",
    "generic", "fixed_wing", "antenna_tracker", "airship", "free_balloon", "rocket",
    "ground_rover", "surface_boat", "submarine", "flapping_wing", "kite", "parafoil",
    "vtol_duorotor", "vtol_quadrotor", "vtol_tiltrotor", "vtol_gyrodyne", "ground_quadruped",
]  # fmt: skip
# What ArduCopter and PX4's multicopter firmware report for their frames.
MULTIROTORS: tuple[VehicleType, ...] = (
    "quadrotor", "hexarotor", "octorotor", "tricopter", "coaxial", "helicopter",
    "dodecarotor", "decarotor", "generic_multirotor",
)  # fmt: skip
# Sysids 1..255 but the ground station's own (0 is the broadcast, never a vehicle).
MAX_VEHICLES_PER_CONNECTION = 254


def too_many_vehicles(count: int, connections: int) -> str:
    most = MAX_VEHICLES_PER_CONNECTION * connections
    carry = "1 connection carries" if connections == 1 else f"{connections} connections carry"
    return (
        f"more than {MAX_VEHICLES_PER_CONNECTION} vehicles on one connection: "
        f"{carry} at most {most} (got {count})"
    )


@dataclass(frozen=True)
class Servo:
    """`release: servo`: MAV_CMD_DO_SET_SERVO of this output to this pulse width."""

    channel: Annotated[int, Ge(1), Le(16)]
    pwm: Annotated[int, Ge(500), Le(2500)]


@dataclass(frozen=True)
class Payload:
    """The sensors each vehicle carries, and how one is released over a hotspot."""

    sensors: Annotated[int, Ge(1)]
    release: Literal["gripper", "servo"] = "gripper"  # MAV_CMD_DO_GRIPPER or DO_SET_SERVO
    drop_altitude_m: Positive = 8.0  # above the launch point, as survey_altitude_m
    dwell_s: NonNegative = 2.0  # held within drop_tolerance_m before the release
    drop_tolerance_m: Positive = 3.0
    servo: Servo | None = None  # required with release: servo


@dataclass(frozen=True)
class Battery:
    """One battery's flight time; sorties end home with `reserve` of it left, then a swap."""

    endurance_s: Positive
    reserve: Annotated[float, Ge(0), Lt(1)] = 0.25  # the fraction kept for landing and margin
    swap_s: NonNegative = 180.0  # on the ground between sorties: battery and sensors
    confirm_swap: bool = False  # wait for the operator's `reloaded` as well

    @property
    def usable_s(self) -> float:
        """Seconds of one sortie, the reserve left out."""
        return self.endurance_s * (1.0 - self.reserve)


@dataclass(frozen=True)
class Vehicles:
    count: Annotated[int, Gt(0)]
    connect: Annotated[tuple[str, ...], MinLen(1)] = ("udpin:0.0.0.0:14550",)
    sysids: tuple[int, ...] | None = None  # None: the first `count` sysids heard
    payload: Payload | None = None  # None: nothing is released; a pass places a sensor
    battery: Battery | None = None  # None: the whole job in one flight (limits)
    allowed_types: Annotated[tuple[VehicleType, ...], MinLen(1)] = MULTIROTORS


@dataclass(frozen=True)
class Algorithm:
    name: str = "abc-search"
    levy_weight: Positive = 3.0
    params: tuple[
        tuple[str, float], ...
    ] = ()  # algorithm-specific knobs, validated by make_planner


@dataclass(frozen=True)
class Limits:
    max_steps: Annotated[int, Gt(0)] = 3000
    max_flight_time_s: Positive = 1800.0


@dataclass(frozen=True)
class Timeouts:
    connect_s: Positive = 30.0
    preflight_s: Positive = 120.0
    takeoff_s: Positive = 60.0
    return_s: Positive = 600.0
    command_s: Positive = 1.5
    command_retries: Annotated[int, Ge(0)] = 3


@dataclass(frozen=True)
class Rates:
    setpoint_hz: Annotated[float, Ge(2)] = 10.0  # PX4 leaves OFFBOARD below 2 Hz
    telemetry_hz: Positive = 5.0
    heartbeat_hz: Positive = 1.0


@dataclass(frozen=True)
class Safety:
    min_separation_m: NonNegative = 5.0
    link_lost_s: Positive = 3.0
    min_battery_pct: Percent = 50.0  # preflight: no take-off below this
    reserve_battery_pct: Percent = 25.0  # in flight: go home below this
    on_abort: Literal["rtl", "land"] = "rtl"
    geofence_margin_cells: NonNegative = 0.0
    # The geofence and rally points each vehicle is given before arming (bee_gcs/fence.py).
    geofence: bool = True
    geofence_margin_m: NonNegative = 10.0  # the inclusion polygon: the area widened by this
    ceiling_m: Positive = 120.0  # above home: the fence's altitude limit, over the return bands
    # Preflight, each vehicle's own failsafe parameters (flight/vehicle_params.py): set
    # what is missing, refuse to arm a vehicle that lacks them, or leave them be.
    vehicle_params: Literal["ensure", "check", "ignore"] = "ensure"
    restore_params: bool = False  # put the values `ensure` changed back at a clean end
    # Whole seconds without our heartbeat before a vehicle's own failsafe brings it home
    # (FS_GCS_TIMEOUT, COM_DL_LOSS_T at most this).
    gcs_loss_s: Annotated[int, Ge(1), Le(300)] = 5
    # PX4: whether an RC link is fitted. Unsaid, its parameters are left alone: disabling
    # sticks a safety pilot holds (COM_RC_IN_MODE 4) is never done on a guess.
    rc_fitted: bool | None = None


@dataclass(frozen=True)
class LinkSettings:
    gcs_sysid: Annotated[int, Ge(1), Le(255)] = 255
    signing_key_env: str | None = None  # name of an environment variable holding the key


@dataclass(frozen=True)
class Mqtt:
    url: str | None = None
    state_rate_hz: Positive = 2.0
    ca_file: str | None = None


@dataclass(frozen=True)
class MapSection:
    """The operator's web map (docs/MAP.md); `bind` None: no map unless `fly --map`."""

    bind: str | None = None  # PORT or HOST:PORT
    viewers: bool = False  # pages without the token may watch (never command)
    rate_hz: Annotated[float, Gt(0), Le(20)] = 2.0
    tiles_url: str | None = None  # a {z}/{x}/{y} tile URL template
    mbtiles: str | None = None  # an .mbtiles file, relative to the mission file


@dataclass(frozen=True)
class Mission:
    name: Annotated[str, MinLen(1)]
    path: str
    grid: Grid
    start: tuple[float, float]
    hotspots: tuple[Hotspot, ...]
    vehicles: Vehicles
    origin: Origin = field(default_factory=Origin)
    survey_altitude_m: Positive = 30.0
    cover_radius: Positive = 3.0
    max_step: Positive = 5.0
    cruise_speed_mps: Positive = 8.0
    algorithm: Algorithm = field(default_factory=Algorithm)
    limits: Limits = field(default_factory=Limits)
    timeouts: Timeouts = field(default_factory=Timeouts)
    rates: Rates = field(default_factory=Rates)
    safety: Safety = field(default_factory=Safety)
    link: LinkSettings = field(default_factory=LinkSettings)
    mqtt: Mqtt = field(default_factory=Mqtt)
    map: MapSection = field(default_factory=MapSection)
    seed: Annotated[int, Ge(0)] = 0
    sensing: Sensing = field(default_factory=Sensing)
    search: SearchGoal = field(default_factory=SearchGoal)
    search_area: SearchArea | None = None  # None: the whole grid
    locations: Mapping[str, tuple[int, int]] = field(
        default_factory=lambda: MappingProxyType({}), compare=False, repr=False
    )

    @property
    def step_period_s(self) -> float:
        """Seconds one planning step takes at cruise speed."""
        return self.max_step * self.grid.cell_m / self.cruise_speed_mps

    def problem(self, field_path: str, message: str) -> Problem:
        """A problem located at `field_path` (or its nearest ancestor) in this mission's file."""
        line, column = nearest_location(self.locations, field_path)
        return Problem(self.path, line, column, field_path, message)


def nearest_location(locations: Mapping[str, tuple[int, int]], path: str) -> tuple[int, int]:
    """(line, column) of `path` in a file, or of its nearest ancestor that has one."""
    while path:
        if path in locations:
            return locations[path]
        cut = max(path.rfind("."), path.rfind("["))
        path = path[:cut] if cut > 0 else ""
    return locations.get("", (1, 1))
