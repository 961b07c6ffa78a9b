"""Before arming: what each vehicle keeps to without us, put on it and read back.

Every vehicle still on the ground gets the mission's geofence (bee_gcs/fence.py: the
area widened by the margin, each no-fly zone excluded) and one rally point, at its own
landing spot and return altitude, over the mission protocol (link/plans.py). Each plan
is read back and compared with what was sent: a vehicle whose plan did not get on it
as sent (refused, no answer, read back different) is not armed, with one line saying
why, and the others fly. Without `safety.geofence` nothing is uploaded.
"""

from __future__ import annotations

import asyncio
import logging

import numpy as np

from bee_gcs.errors import PlanError
from bee_gcs.fence import geofence, landing_spots, return_bands
from bee_gcs.flight.actions import release
from bee_gcs.flight.context import Flight, Member
from bee_gcs.flight.failsafes import Role
from bee_gcs.geo import cell_to_wgs84
from bee_gcs.link import plans
from bee_gcs.link.plans import PlanItem, PlanParams

log = logging.getLogger(__name__)

_PLAN_RETRIES = 5  # the MAVLink guide's


def fence_items(f: Flight) -> tuple[PlanItem, ...]:
    """The mission's geofence as MISSION_ITEM_INTs: the inclusion polygon, then each exclusion."""
    fence = geofence(f.mission)
    items = [
        plans.fence_vertex(lat, lon, inclusion=True, count=len(fence.inclusion))
        for lat, lon in fence.inclusion
    ]
    for ring in fence.exclusions:
        items += [
            plans.fence_vertex(lat, lon, inclusion=False, count=len(ring)) for lat, lon in ring
        ]
    return tuple(items)


async def hand_over(f: Flight) -> None:
    """Every vehicle on the ground gets its fence and rally point, or is refused."""
    if not f.mission.safety.geofence:
        return
    spots = landing_spots(f.mission, f.positions())
    f.landing_xy = spots
    f.return_alt_m = return_bands(f.mission, len(f.members))
    lat, lon = cell_to_wgs84(f.mission, spots)
    fence = fence_items(f)
    async with asyncio.TaskGroup() as tg:
        for m in f.members:
            if m.role is not Role.GROUND or not np.isfinite(spots[m.index]).all():
                continue
            rally = (
                plans.rally_point(
                    float(lat[m.index]), float(lon[m.index]), f.return_alt_m[m.index]
                ),
            )
            tg.create_task(_give(f, m, fence, rally), name=f"vehicle[{m.sysid}].plans")


async def _give(
    f: Flight, m: Member, fence: tuple[PlanItem, ...], rally: tuple[PlanItem, ...]
) -> None:
    params = PlanParams(
        timeout_s=f.mission.timeouts.command_s,
        retries=max(f.mission.timeouts.command_retries, _PLAN_RETRIES),
    )
    try:
        for mission_type, items in ((plans.FENCE, fence), (plans.RALLY, rally)):
            await plans.upload(m.link, mission_type, items, params)
            got = await plans.download(m.link, mission_type, params)
            plans.compare(m.sysid, mission_type, items, got)
    except PlanError as exc:
        if m.role is not Role.GROUND:
            return  # lost or taken meanwhile: its own role says so
        release(m)
        m.role = Role.REFUSED
        m.note(f.clock.now_s(), f"not armed: {exc}")
        return
    log.info(
        "vehicle %d: geofence (%d items) and rally point read back as sent",
        m.sysid,
        len(fence),
    )
