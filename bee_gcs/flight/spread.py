"""Vehicles launched closer than the separation spread apart before the survey.

A team lays its launch pads 2-3 m apart; the separation may be 5 m. Such a pair
(the watchdog's `crowded` pairs, found at take-off) climbs straight up side by
side: near the ground nothing else is safe. At the survey altitude, before the
survey, every vehicle of ours in such a pair goes to its spread point
(optimiser/deconflict.spread_points, found once: pushed apart from each neighbour
until every pair is the survey's planning separation apart, the limit plus
`separation.TRACKING_ALLOWANCE_M`, so that the survey's first moves start as from
launch points that far apart). Each tick, from where they are, the moves are
deconflicted one vehicle at a time, the outer ones first (`deconflict_outward`: a
pair still too close may only move apart, never closer). Held, as the watchdog
holds a pair inside the limit, such a pair would stay too close for good and the
survey would stall. The watchdog drops a pair from `crowded` the first time it
measures it the limit apart (from then on it is any pair); the spread ends when
every pair it spreads is `_DONE` of the planning separation apart or out of our
hands, or every vehicle spread is at its spread point. Vehicles out of our hands
are never commanded: ours spread away from them.
"""

from __future__ import annotations

import asyncio
import logging

import numpy as np

from bee_gcs.flight.context import Flight, Member
from bee_gcs.flight.failsafes import Role
from bee_gcs.flight.separation import airborne, local, planning_mission
from bee_gcs.flight.watch import tick_s
from bee_gcs.geo import cell_to_wgs84
from bee_gcs.model import GlobalSetpoint
from bee_gcs.optimiser.deconflict import deconflict_outward, spread_points

log = logging.getLogger(__name__)

# The spread is done when its pairs are this much of the planning separation apart (a
# position controller closes the last metre slowly), or every vehicle spread is this
# close (metres) to its spread point.
_DONE = 0.9
_THERE_M = 1.0


async def spread(f: Flight) -> None:
    """Until every crowded pair of ours is spread (the take-off phase's timeout bounds it)."""
    pairs = set(f.separation.crowded)
    apart_m = planning_mission(f.mission).safety.min_separation_m
    if not _to_spread(f, pairs, _DONE * apart_m):
        return
    started_s = f.clock.now_s()
    targets = await asyncio.to_thread(_spread_points, f, pairs, apart_m)  # 0.1 s for 20
    log.info("spreading %d vehicle(s) launched inside the limit", len(targets))
    while _to_spread(f, pairs, _DONE * apart_m) and not _there(f, targets):
        if not f.paused:  # the operator's pause holds them where they are, as in the survey
            _step(f, targets)
        await asyncio.sleep(f.clock.wall_s(tick_s(f)))
    log.info("spread apart in %.1f s", f.clock.now_s() - started_s)


def _to_spread(f: Flight, pairs: set[tuple[int, int]], done_m: float) -> set[tuple[int, int]]:
    """The pairs still closer than `done_m`: both airborne, at least one of them ours."""
    by_id = {m.sysid: m for m in f.members}
    live = [
        (a, b)
        for a, b in sorted(pairs)
        if airborne(by_id[a]) and airborne(by_id[b]) and Role.PLAN in (by_id[a].role, by_id[b].role)
    ]
    if not live:
        return set()
    ab = [by_id[s] for pair in live for s in pair]
    xyz, _ = local(f, ab, f.clock.now_s())
    gap_m = np.linalg.norm(xyz[0::2] - xyz[1::2], axis=1)
    return {pair for pair, gap in zip(live, gap_m.tolist(), strict=True) if gap < done_m}


def _spread_points(f: Flight, pairs: set[tuple[int, int]], apart_m: float) -> dict[int, np.ndarray]:
    """Each vehicle of ours in a crowded pair: its spread point (east, north metres)."""
    mission = f.mission
    up = [m for m in f.members if airborne(m)]
    xyz, _ = local(f, up, f.clock.now_s())
    in_pair = {s for pair in pairs for s in pair}
    movable = np.array([_ours(m) and m.sysid in in_pair for m in up], dtype=np.bool_)
    points = spread_points(xyz[:, :2], movable, apart_m)
    lo = mission.safety.geofence_margin_cells * mission.grid.cell_m
    hi = (np.array([mission.grid.size_x, mission.grid.size_y]) - 1) * mission.grid.cell_m - lo
    points = np.clip(points, lo, hi)
    return {m.sysid: points[k] for k, m in enumerate(up) if movable[k]}


def _there(f: Flight, targets: dict[int, np.ndarray]) -> bool:
    """Whether every vehicle of ours still spreading is at its spread point."""
    spreading = [m for m in f.members if m.sysid in targets and _ours(m) and airborne(m)]
    if not spreading:
        return True
    xyz, _ = local(f, spreading, f.clock.now_s())
    off = xyz[:, :2] - np.array([targets[m.sysid] for m in spreading])
    return bool((np.linalg.norm(off, axis=1) <= _THERE_M).all())


def _step(f: Flight, targets: dict[int, np.ndarray]) -> None:
    """One tick: every vehicle of ours with a spread point towards it, outer ones first."""
    mission = f.mission
    limit_m = mission.safety.min_separation_m
    up = [m for m in f.members if airborne(m)]
    xyz, _ = local(f, up, f.clock.now_s())
    xy = xyz[:, :2]
    # Only ours move, and not while the watchdog holds one (closing in).
    movable = np.array([_ours(m) and m.sysid in targets for m in up], dtype=np.bool_)
    goals = np.array([targets.get(m.sysid, xy[k]) for k, m in enumerate(up)]).reshape(-1, 2)
    moves = deconflict_outward(xy, goals, movable, limit_m)
    lat, lon = cell_to_wgs84(mission, moves / mission.grid.cell_m)
    lat, lon = np.atleast_1d(lat), np.atleast_1d(lon)
    for k, m in enumerate(up):
        if movable[k] and _ours(m):
            m.link.setpoint = GlobalSetpoint(
                float(lat[k]), float(lon[k]), mission.survey_altitude_m
            )


def _ours(m: Member) -> bool:
    return m.role is Role.PLAN and m.separation_hold is None
