"""The live separation watchdog: every tick, every pair of airborne vehicles, in 3D.

The survey's moves are deconflicted when they are planned (survey.py,
optimiser/deconflict.py); this watches what the vehicles actually fly, from
their telemetry, in every phase from the first take-off to the last landing:

- it keeps the smallest 3D distance of any two airborne vehicles (metrics.json's
  `min_separation_m`) and counts the breaches: a pair coming inside
  `safety.min_separation_m` (each time it does; logged, published as a
  `separation_breach` event, and said in the flight's closing line);
- it acts on a pair inside the limit, or on course to be within `HORIZON_S`:
  each vehicle of ours in the plan holds where it is (pushed apart to the limit
  if it is already inside it), and the survey plans it again once every pair of
  its is `_RESUME` limits apart and not closing (`separation_hold`,
  `separation_resumed` events). A vehicle out of our hands (a pilot's, one
  lost, one its autopilot flies) is never commanded: ours holds away from it.
  Vehicles taking off or going home are watched and reported, not acted on:
  they climb straight up from launch points checked before take-off, and come
  home in the autopilot's own RTL.
- a pair whose launch points stood inside the limit (`crowded`, found at take-off)
  is no breach until it is first measured the limit apart, and is held only when it
  closes in: held where it is it would never get apart (spread.py spreads it). From
  its first moment apart it is any pair.

`planning_mission` is the separation the survey and the spread plan with: the limit
plus `TRACKING_ALLOWANCE_M`.
"""

from __future__ import annotations

import logging
from dataclasses import replace

import numpy as np

from bee_gcs.flight.context import Flight, Member
from bee_gcs.flight.failsafes import Role
from bee_gcs.geo import cell_to_wgs84, wgs84_to_cell
from bee_gcs.mission import Mission
from bee_gcs.model import GlobalSetpoint
from bee_gcs.optimiser.deconflict import closing_pairs, escape_points
from bee_gcs.optimiser.spatial import close_pairs, closest_pair

log = logging.getLogger(__name__)

# Mission seconds ahead the watchdog looks on the vehicles' velocities: about the time a
# multirotor at cruise speed needs to stop (8 m/s at 3 m/s^2: 2.7 s).
HORIZON_S = 3.0
# A vehicle inside the limit is pushed apart to this many limits; a held vehicle is
# planned again once every pair of its is `_RESUME` limits apart and not closing.
_APART = 1.25
_RESUME = 1.1
# Positions are carried forward on their velocities by at most this (mission seconds).
_CARRY_S = 1.0
# A crowded pair is closing in when it is on course to come this much (metres) closer
# within HORIZON_S: a hover's drift is not.
_CLOSING_M = 0.5


# The survey plans its vehicles this much (metres) further apart than the mission's
# safe separation: a vehicle re-planned while it flies swings off the straight line to
# its new setpoint while it turns (measured on the stub: up to about 4 m at 8 m/s), and
# the position the plan starts from is a telemetry period old.
TRACKING_ALLOWANCE_M = 5.0


def planning_mission(mission: Mission) -> Mission:
    """The mission as the survey's planner sees it: the separation with the allowance."""
    safety = replace(
        mission.safety, min_separation_m=mission.safety.min_separation_m + TRACKING_ALLOWANCE_M
    )
    return replace(mission, safety=safety)


def check(f: Flight, now_s: float) -> None:
    """One tick of the watchdog (watch.py calls it on every clock tick)."""
    limit_m = f.mission.safety.min_separation_m
    up = [m for m in f.members if airborne(m)]
    rec = f.separation
    if len(up) < 2:
        _resume(f, up, np.zeros((0, 2), dtype=np.int64), now_s)
        rec.inside.clear()
        return
    xyz, velocity = local(f, up, now_s)
    # Only the pairs near enough to matter, from a spatial index: a distance matrix of
    # every pair cost 43 ms a tick at 1,000 vehicles (issue 24).
    a, b, nearest_m = closest_pair(xyz)
    if nearest_m < rec.min_m:
        rec.min_m = nearest_m
        rec.pair = (min(up[a].sysid, up[b].sysid), max(up[a].sysid, up[b].sysid))
    near, near_m = close_pairs(xyz, _RESUME * limit_m)
    pairs, now_m, closest_m = closing_pairs(xyz, velocity, limit_m, HORIZON_S)
    inside = near_m < limit_m
    _spread_apart(f, up, near[inside])
    # A crowded pair (launched inside the limit) is no breach, and is held only when it
    # closes in: held, it would stay too close; spread.py moves it apart.
    crowded = _crowded(f, up, near)
    _report(f, up, near[inside & ~crowded], near_m[inside & ~crowded], limit_m, now_s)
    pairs = pairs[~_crowded(f, up, pairs) | (closest_m < now_m - _CLOSING_M)]
    near = near[~crowded]
    _hold(f, up, xyz, pairs, limit_m, now_s)
    # A held vehicle stays held while closing on anyone or closer than _RESUME limits.
    _resume(f, up, np.concatenate([pairs, near]), now_s)


def airborne(m: Member) -> bool:
    s = m.link.state
    return (
        not s.on_ground
        and s.lat_deg is not None
        and s.lon_deg is not None
        and s.rel_alt_m is not None
    )


def local(f: Flight, up: list[Member], now_s: float) -> tuple[np.ndarray, np.ndarray]:
    """East, north, up metres (the mission's grid, heights above home) and velocities.

    Each position is carried forward on its velocity to `now_s` (up to `_CARRY_S`): the
    vehicles' latest samples arrived at different times, and comparing a vehicle where it
    was with another where it is would make two at cruise speed metres closer or farther.
    """
    states = [m.link.state for m in up]
    lat = np.array([s.lat_deg for s in states], dtype=np.float64)
    lon = np.array([s.lon_deg for s in states], dtype=np.float64)
    xy = np.asarray(wgs84_to_cell(f.mission, lat, lon)).reshape(-1, 2) * f.mission.grid.cell_m
    z = np.array([s.rel_alt_m for s in states], dtype=np.float64)
    ned = np.array([s.velocity_ned_m_s for s in states], dtype=np.float64).reshape(-1, 3)
    velocity = np.stack([ned[:, 1], ned[:, 0], -ned[:, 2]], axis=1)
    age_s = np.array([0.0 if s.position_t_s is None else now_s - s.position_t_s for s in states])
    carried = velocity * np.clip(age_s, 0.0, _CARRY_S)[:, None]
    return np.column_stack([xy, z]) + carried, velocity


def _crowded(f: Flight, up: list[Member], pairs: np.ndarray) -> np.ndarray:
    """Which rows of `pairs` (indices into `up`) are crowded pairs."""
    crowded = f.separation.crowded
    if not crowded:
        return np.zeros(pairs.shape[0], dtype=np.bool_)
    return np.array(
        [_pair(up, i, j) in crowded for i, j in pairs.tolist()], dtype=np.bool_
    ).reshape(pairs.shape[0])


def _pair(up: list[Member], i: int, j: int) -> tuple[int, int]:
    a, b = up[i].sysid, up[j].sysid
    return (a, b) if a < b else (b, a)


def _spread_apart(f: Flight, up: list[Member], inside: np.ndarray) -> None:
    """Crowded pairs both airborne and not `inside` the limit are apart: any pair from now."""
    crowded = f.separation.crowded
    if not crowded:
        return
    airborne_ids = {m.sysid for m in up}
    still = {_pair(up, i, j) for i, j in inside.tolist()}
    apart = {p for p in crowded if p[0] in airborne_ids and p[1] in airborne_ids} - still
    for pair in sorted(apart):
        log.info("vehicles %d and %d apart, launched inside the limit", *pair)
    crowded -= apart


def _report(
    f: Flight,
    up: list[Member],
    pairs: np.ndarray,
    gaps: np.ndarray,
    limit_m: float,
    now_s: float,
) -> None:
    """Count, log and publish each pair that comes inside the limit, and when it leaves.

    `pairs` (i < j, row by row) are the pairs inside the limit, `gaps` their distances.
    """
    rec = f.separation
    inside: set[tuple[int, int]] = set()
    for (i, j), gap in zip(pairs.tolist(), gaps.tolist(), strict=True):
        pair = (up[i].sysid, up[j].sysid)
        inside.add(pair)
        if pair not in rec.inside:
            rec.breaches += 1
            up[i].tell(
                now_s,
                f"separation broken: {gap:.1f} m from vehicle {pair[1]} "
                f"(limit {limit_m:g} m, {f.phase})",
                kind="separation_breach",
                data={
                    "other": pair[1],
                    "distance_m": round(gap, 2),
                    "limit_m": limit_m,
                    "phase": f.phase,
                },
            )
    for pair in rec.inside - inside:
        log.info("vehicles %d and %d apart again (limit %g m)", *pair, limit_m)
    rec.inside = inside


def _hold(
    f: Flight,
    up: list[Member],
    xyz: np.ndarray,
    pairs: np.ndarray,
    limit_m: float,
    now_s: float,
) -> None:
    """Each vehicle of ours in the plan that is in a pair holds, pushed apart to the limit."""
    if pairs.shape[0] == 0:
        return
    ours = np.array([m.role is Role.PLAN and not f.paused for m in up], dtype=np.bool_)
    points = escape_points(xyz[:, :2], pairs, ours, _APART * limit_m)
    lat, lon = cell_to_wgs84(f.mission, points / f.mission.grid.cell_m)
    lat, lon = np.atleast_1d(lat), np.atleast_1d(lon)
    for k in np.unique(pairs).tolist():
        m = up[k]
        if not ours[k]:
            continue
        if m.separation_hold is None:
            f.separation.holds += 1
            others = sorted(
                {up[int(o)].sysid for p in pairs.tolist() if k in p for o in p} - {m.sysid}
            )
            m.tell(
                now_s,
                f"holding: on course to pass within {limit_m:g} m of vehicle(s) "
                f"{', '.join(map(str, others))}",
                kind="separation_hold",
                data={"others": ", ".join(map(str, others)), "limit_m": limit_m},
            )
        alt_m = f.mission.survey_altitude_m
        m.separation_hold = GlobalSetpoint(float(lat[k]), float(lon[k]), alt_m)
        m.link.setpoint = m.separation_hold


def _resume(
    f: Flight,
    up: list[Member],
    pairs: np.ndarray,
    now_s: float,
) -> None:
    """Held vehicles in none of `pairs` go back to the plan (or are let go)."""
    held = [m for m in f.members if m.separation_hold is not None]
    if not held:  # the usual tick: nothing to look up
        return
    index = {m.sysid: k for k, m in enumerate(up)}
    in_pair = set(np.unique(pairs).tolist())
    for m in held:
        k = index.get(m.sysid)
        still = m.role is Role.PLAN and k is not None and k in in_pair
        if not still:
            m.separation_hold = None
            if m.role is Role.PLAN:
                m.tell(now_s, "clear again: back in the plan", kind="separation_resumed")
