"""What the mission protocol stores: plan items, an upload under way, and the fence and
rally points they make in the fleet's NED frame.

Pure data and geometry: `mission_protocol` moves items over the wire, `geofence`
checks a position against the shapes, `modes` takes the nearest rally point home.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

M = mavlink2
FENCE: int = M.MAV_MISSION_TYPE_FENCE
RALLY: int = M.MAV_MISSION_TYPE_RALLY
INCLUSION: int = M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION
EXCLUSION: int = M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION
CIRCLE_INCLUSION: int = M.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION
CIRCLE_EXCLUSION: int = M.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION
RETURN_POINT: int = M.MAV_CMD_NAV_FENCE_RETURN_POINT
RALLY_POINT: int = M.MAV_CMD_NAV_RALLY_POINT
# What each plan type may hold (ArduPilot MissionItemProtocol_Fence / _Rally; PX4 alike).
COMMANDS: dict[int, frozenset[int]] = {
    FENCE: frozenset({INCLUSION, EXCLUSION, CIRCLE_INCLUSION, CIRCLE_EXCLUSION, RETURN_POINT}),
    RALLY: frozenset({RALLY_POINT}),
}
GLOBAL_FRAMES = frozenset(
    {
        M.MAV_FRAME_GLOBAL,
        M.MAV_FRAME_GLOBAL_INT,
        M.MAV_FRAME_GLOBAL_RELATIVE_ALT,
        M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
        M.MAV_FRAME_GLOBAL_TERRAIN_ALT,
        M.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT,
    }
)
MAX_ITEMS = 256  # more is MAV_MISSION_NO_SPACE
Ne = tuple[float, float]


@dataclass(frozen=True)
class PlanItem:
    """One MISSION_ITEM_INT as stored (lat/lon in 1e-7 degrees, as on the wire)."""

    command: int
    frame: int
    param1: float
    param2: float
    param3: float
    param4: float
    x: int
    y: int
    z: float


@dataclass
class Upload:
    """A MISSION_COUNT being answered: the items so far, who sends them, when last heard."""

    mission_type: int
    count: int
    source: tuple[int, int]  # the sender's (sysid, compid)
    link_name: str
    heard_s: float
    requested_s: float
    items: list[PlanItem] = field(default_factory=list)


@dataclass(frozen=True)
class Shape:
    """A fence shape in the fleet NED frame: a polygon (vertices) or a circle (radius)."""

    inclusion: bool
    vertices: tuple[Ne, ...] = ()
    centre: Ne = (0.0, 0.0)
    radius_m: float = 0.0

    def contains(self, n: float, e: float) -> bool:
        if not self.vertices:
            return math.hypot(n - self.centre[0], e - self.centre[1]) <= self.radius_m
        inside = False
        pts = self.vertices
        for k in range(len(pts)):
            (n1, e1), (n2, e2) = pts[k], pts[k - 1]
            if (e1 > e) != (e2 > e) and n < n1 + (e - e1) * (n2 - n1) / (e2 - e1):
                inside = not inside
        return inside


def polygons_valid(items: list[PlanItem]) -> bool:
    """Each polygon is `param1` consecutive vertices of one kind, at least 3
    (ArduPilot's AC_PolyFence_loader refuses the whole fence otherwise)."""
    k = 0
    while k < len(items):
        item = items[k]
        if item.command not in (INCLUSION, EXCLUSION):
            k += 1
            continue
        count = int(item.param1)
        group = items[k : k + count]
        if count < 3 or len(group) < count:
            return False
        if any(g.command != item.command or int(g.param1) != count for g in group):
            return False
        k += count
    return True


def shapes(items: tuple[PlanItem, ...], to_ned: Callable[[float, float], Ne]) -> tuple[Shape, ...]:
    """The fence's shapes in NED; `to_ned(lat_deg, lon_deg) -> (n, e)` (World.to_ned)."""
    convert = to_ned
    out: list[Shape] = []
    k = 0
    while k < len(items):
        item = items[k]
        if item.command in (INCLUSION, EXCLUSION):
            count = int(item.param1)
            group = items[k : k + count]
            vertices = tuple(convert(g.x * 1e-7, g.y * 1e-7) for g in group)
            out.append(Shape(item.command == INCLUSION, vertices=vertices))
            k += count
            continue
        if item.command in (CIRCLE_INCLUSION, CIRCLE_EXCLUSION):
            centre = convert(item.x * 1e-7, item.y * 1e-7)
            out.append(Shape(item.command == CIRCLE_INCLUSION, centre=centre, radius_m=item.param1))
        k += 1
    return tuple(out)
