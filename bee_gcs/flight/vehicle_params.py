"""What a swarm flight needs of each vehicle's own parameters: one table per autopilot.

A ground station that streams setpoints is a single point of failure; what a vehicle
does when we die (a laptop battery, a crash, kill -9) is decided by its parameters, and
both autopilots' defaults do nothing useful (ArduCopter FS_GCS_ENABLE 0 hovers in GUIDED
until the battery is flat; PX4 NAV_DLL_ACT 0 lands where it is). Each row: the
parameter, which values will do, the value `ensure` sets when the vehicle holds another,
and why. The tables are functions of the mission and of the vehicle's place in it, so
a row may differ per vehicle (an RTL altitude band): each autopilot's table is a tuple
of row functions, composed by `needs`, so a concern that needs more of the vehicle (a
fence) adds its own function there. docs/FLY.md shows the same tables. Pure: no network, no clock.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

from bee_gcs.fence import return_bands
from bee_gcs.mission import Mission
from bee_gcs.model import Autopilot


@dataclass(frozen=True)
class Need:
    """One parameter a flight needs: the values that will do, the one we set, why."""

    name: str
    set_to: float
    needed: str  # what will do, for the operator: "1, 3 or 6", "at most 5"
    why: str
    accepts: Callable[[float], bool]
    # The same parameter's name in other firmware versions (ArduPilot 4.7 renamed
    # SYSID_MYGCS to MAV_GCS_SYSID): the vehicle answers to exactly one of them.
    renamed: tuple[str, ...] = ()

    @property
    def names(self) -> tuple[str, ...]:
        return (self.name, *self.renamed)


@dataclass(frozen=True)
class ParamChange:
    """One parameter `ensure` changed on a vehicle (metrics.json `params_changed`)."""

    name: str
    old: float
    new: float
    restored: bool = False

    def to_json(self) -> dict[str, object]:
        return {"name": self.name, "old": self.old, "new": self.new, "restored": self.restored}


@dataclass(frozen=True)
class Slot:
    """The vehicle a table is drawn up for: its autopilot and its place in the flight."""

    autopilot: Autopilot
    index: int  # 0-based, in the order the flight took the vehicles
    sysid: int


def one_of(name: str, choices: dict[int, str], *, set_to: int, why: str) -> Need:
    """The parameter must hold one of `choices` (value -> what it means)."""
    said = ", ".join(f"{v} ({what})" for v, what in choices.items())
    return Need(name, float(set_to), said, why, lambda held: round(held) in choices)


def exactly(name: str, value: float, *, why: str, renamed: tuple[str, ...] = ()) -> Need:
    # To a thousandth: a float parameter comes back at float32 precision.
    return Need(
        name,
        value,
        f"{value:g}",
        why,
        lambda held: math.isclose(held, value, abs_tol=1e-3),
        renamed,
    )


def at_most(name: str, limit: float, *, set_to: float | None = None, why: str) -> Need:
    """The parameter must be above 0 and at most `limit` (a timeout: 0 would be off)."""
    return Need(
        name,
        limit if set_to is None else set_to,
        f"above 0 and at most {limit:g}",
        why,
        lambda held: 0 < held <= limit,
    )


_LOST = "our link lost (we died, say): it comes home by itself"
_BAND = "its own return altitude band (fence.return_bands): no two come home at one height"


# ArduPilot's FENCE_TYPE bits (AC_Fence.h).
_FENCE_ALT_MAX = 1
_FENCE_POLYGON = 4


def _about(name: str, value: float, *, why: str) -> Need:
    """Equal to `value` to a hundredth (a REAL32 parameter echoes a float32 of it)."""
    return Need(name, value, f"{value:g}", why, lambda held: abs(held - value) <= 0.01)


def _band_m(mission: Mission, slot: Slot) -> float:
    return return_bands(mission, mission.vehicles.count)[slot.index]


def _ardupilot(mission: Mission, slot: Slot) -> list[Need]:
    s = mission.safety
    home = {1: "RTL", 3: "SmartRTL or RTL", 6: "DO_LAND_START or RTL"}
    rows = [
        one_of("FS_GCS_ENABLE", home, set_to=1, why=_LOST),
        at_most("FS_GCS_TIMEOUT", s.gcs_loss_s, why="seconds without our heartbeat before it does"),
        exactly(
            "SYSID_MYGCS",
            mission.link.gcs_sysid,
            why="only this sysid's heartbeats hold off the GCS failsafe: ours",
            renamed=("MAV_GCS_SYSID",),  # ArduPilot 4.7 on (GCS_MAVLink/GCS.cpp)
        ),
        one_of(
            "FENCE_ACTION",
            {1: "RTL or Land", 3: "SmartRTL or RTL or Land"},
            set_to=1,
            why="a fence breach brings it home, not only a report",
        ),
        one_of(
            "BATT_FS_LOW_ACT",
            {2: "RTL", 3: "SmartRTL or RTL", 6: "DO_LAND_START or RTL"},
            set_to=2,
            why="a low battery brings it home, with or without us",
        ),
        exactly("RTL_ALT", round(_band_m(mission, slot) * 100), why="centimetres: " + _BAND),
    ]
    if s.geofence:
        rows += [
            exactly("FENCE_ENABLE", 1, why="the geofence preflight uploads is enforced"),
            Need(
                "FENCE_TYPE",
                _FENCE_ALT_MAX | _FENCE_POLYGON,
                "altitude (1) and polygons (4), no circle (2)",
                "the uploaded polygons and the ceiling; a circle about home knows no area",
                lambda held: round(held) & 7 == _FENCE_ALT_MAX | _FENCE_POLYGON,
            ),
            _about("FENCE_ALT_MAX", s.ceiling_m, why="metres above home: safety.ceiling_m"),
            one_of(
                "RALLY_INCL_HOME",
                {0: "rally points only"},
                set_to=0,
                why="its own RTL lands on its own rally point, not on a home crowded by others",
            ),
        ]
    return rows


def _px4(mission: Mission, slot: Slot) -> list[Need]:
    s = mission.safety
    rows = [
        one_of("NAV_DLL_ACT", {2: "Return"}, set_to=2, why=_LOST),
        at_most("COM_DL_LOSS_T", s.gcs_loss_s, why="seconds without our heartbeat before it does"),
        at_most(
            "COM_OF_LOSS_T",
            s.gcs_loss_s,
            set_to=min(1.0, s.gcs_loss_s),
            why="seconds without our setpoints before OFFBOARD is given up",
        ),
        one_of(
            "COM_OBL_RC_ACT",
            {3: "Return"},
            set_to=3,
            why="what it does when our setpoints stop: without RC, Position lands it where it is",
        ),
        one_of("GF_ACTION", {3: "Return"}, set_to=3, why="a fence breach brings it home"),
        _about("RTL_RETURN_ALT", _band_m(mission, slot), why="metres: " + _BAND),
    ]
    if s.geofence:
        rows.append(
            _about("GF_MAX_VER_DIST", s.ceiling_m, why="metres above home: safety.ceiling_m")
        )
    if s.rc_fitted is False:
        rows += [
            one_of(
                "COM_RC_IN_MODE",
                {4: "stick input disabled"},
                set_to=4,
                why="no RC is fitted (safety.rc_fitted: false): none is waited for",
            ),
            one_of(
                "NAV_RCL_ACT",
                {2: "Return"},
                set_to=2,
                why="should an RC link come and go anyway, it comes home",
            ),
        ]
    return rows


Rows = Callable[[Mission, Slot], list[Need]]
# Each autopilot's row functions, in order: a later row naming a parameter an earlier
# one named replaces it (a fence's own RTL altitude band, say).
TABLES: dict[Autopilot, tuple[Rows, ...]] = {
    Autopilot.ARDUPILOT: (_ardupilot,),
    Autopilot.PX4: (_px4,),
}


def needs(mission: Mission, slot: Slot) -> tuple[Need, ...]:
    """Every parameter this vehicle must hold for this mission, each named once."""
    rows: dict[str, Need] = {}
    for table in TABLES.get(slot.autopilot, ()):
        rows.update((n.name, n) for n in table(mission, slot))
    return tuple(rows.values())
