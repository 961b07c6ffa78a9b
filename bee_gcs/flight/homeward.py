"""The deconflicted return: each vehicle home in its own altitude band, onto its own
landing spot, landing in sequence; the separation measured until the last is down.

At the end of a survey every vehicle still in the plan and in the air (only those:
one a pilot or its autopilot flies is never commanded) is given, from its own
`Flight.return_alt_m` band and `Flight.landing_xy` spot (flight/plans.py, fence.py):

1. its band, straight up or down where it is (the survey kept them apart);
2. the way to above its spot, at its band (bands are at least the separation apart);
3. LAND there, once every vehicle in a lower band (or the same band, earlier in
   vehicle order) is above its own spot, or down, or no longer ours: whoever is
   lower is then over a spot of its own, the separation away, and whoever is higher
   is still above.

Within `timeouts.return_s`; what is not home by then is sent RTL (actions.come_home).
Without landing spots (no geofence given) the return is RTL, as before.
"""

from __future__ import annotations

import asyncio
import logging
import math

import numpy as np

from bee_gcs.flight import actions
from bee_gcs.flight.context import Flight, Member
from bee_gcs.flight.failsafes import Role, commanded
from bee_gcs.flight.watch import tick_s, until
from bee_gcs.geo import cell_to_wgs84
from bee_gcs.model import GlobalSetpoint, VehicleState
from bee_gcs.optimiser.spatial import closest_pair

log = logging.getLogger(__name__)

_EARTH_RADIUS_M = 6_371_008.8  # the mean radius
_BAND_TOLERANCE_M = 1.0  # at its band when this close to it
_ARRIVED_M = 0.5  # above its spot when this close to it, horizontally (LAND holds there)
# Samples of the separation are taken in these phases (return, and the abort's return).
_RETURNING = ("return", "abort")


async def bring_home(f: Flight) -> None:
    """Every vehicle of ours in the air home by its band and spot (above), or RTL."""
    spots = f.landing_xy
    flying = [
        m
        for m in f.members
        if m.role is Role.PLAN
        and m.link.state.armed
        and not m.link.state.on_ground
        and (spots is None or np.isfinite(spots[m.index]).all())
    ]
    if spots is None or not f.return_alt_m or not flying:
        await actions.come_home(f, mode="rtl")
        return
    lat, lon = cell_to_wgs84(f.mission, spots)
    order = sorted(flying, key=lambda m: (f.return_alt_m[m.index], m.index))
    settled = {m.index: asyncio.Event() for m in order}
    try:
        async with (
            asyncio.timeout(f.clock.wall_s(f.mission.timeouts.return_s)),
            asyncio.TaskGroup() as tg,
        ):
            for k, m in enumerate(order):
                m.cancel_action()
                m.role = Role.RETURNING
                spot = GlobalSetpoint(
                    float(lat[m.index]), float(lon[m.index]), f.return_alt_m[m.index]
                )
                before = [settled[b.index] for b in order[:k]]
                tg.create_task(
                    _home(f, m, spot, settled[m.index], before), name=f"vehicle[{m.sysid}].home"
                )
    except TimeoutError:
        log.warning(
            "return: not all home within %g s: RTL for the rest", f.mission.timeouts.return_s
        )
    await actions.come_home(f, mode="rtl")  # anyone of ours not yet told to land


async def _home(
    f: Flight,
    m: Member,
    spot: GlobalSetpoint,
    settled: asyncio.Event,
    before: list[asyncio.Event],
) -> None:
    link = m.link
    try:
        s = link.state
        if s.lat_deg is None or s.lon_deg is None:
            return
        log.info(
            "vehicle %d: home at %.0f m to (%.7f, %.7f)",
            m.sysid,
            spot.rel_alt_m,
            spot.lat_deg,
            spot.lon_deg,
        )
        link.setpoint = GlobalSetpoint(s.lat_deg, s.lon_deg, spot.rel_alt_m)
        if not await until(f, m, lambda st: _in_band(st, spot.rel_alt_m)):
            return
        link.setpoint = spot
        if not await until(f, m, lambda st: _horizontal_m(f, st, spot) <= _ARRIVED_M):
            return
    finally:
        settled.set()  # above its spot, or not ours: no longer in the way of the lower ones
    for event in before:
        await event.wait()
    if not commanded(m.role):
        return
    log.info("vehicle %d: landing on its spot", m.sysid)
    # Not waited for once it is out of our command: lost on the way down, it gets LAND
    # unconfirmed (its own failsafe does the rest); taken, it is left alone.
    async with asyncio.TaskGroup() as tg:
        landing = tg.create_task(actions.send_home(m, mode="land"), name=f"vehicle[{m.sysid}].land")
        while not landing.done():
            await asyncio.wait({landing}, timeout=f.clock.wall_s(tick_s(f)))
            if not landing.done() and not commanded(m.role):
                landing.cancel()
                if m.role is Role.LOST:
                    actions.send_home_unconfirmed(m, mode="land")


def _in_band(s: VehicleState, alt_m: float) -> bool:
    return abs((s.rel_alt_m or 0.0) - alt_m) <= _BAND_TOLERANCE_M


def _horizontal_m(f: Flight, s: VehicleState, spot: GlobalSetpoint) -> float:
    if s.lat_deg is None or s.lon_deg is None:
        return math.inf
    n, e = _local_m(np.array([s.lat_deg]), np.array([s.lon_deg]), spot.lat_deg, spot.lon_deg)
    return float(np.hypot(n[0], e[0]))


def _local_m(
    lat_deg: np.ndarray, lon_deg: np.ndarray, lat0_deg: float, lon0_deg: float
) -> tuple[np.ndarray, np.ndarray]:
    """North and east metres from (lat0, lon0): flat-earth, good to centimetres over the
    few kilometres of a survey, and cheap enough for a check on every frame (the geodetic
    conversion is not)."""
    n = np.radians(lat_deg - lat0_deg) * _EARTH_RADIUS_M
    e = np.radians(lon_deg - lon0_deg) * _EARTH_RADIUS_M * math.cos(math.radians(lat0_deg))
    return n, e


def separation_m(f: Flight) -> float | None:
    """The smallest 3D distance between two armed vehicles now (m); None with fewer than two.

    Horizontal from their positions, vertical from their altitudes above their own homes.
    """
    states = [m.link.state for m in f.members]
    up = [
        s
        for s in states
        if s.armed and s.lat_deg is not None and s.lon_deg is not None and not f.silent(s)
    ]
    if len(up) < 2:
        return None
    lat = np.array([s.lat_deg for s in up], dtype=np.float64)
    lon = np.array([s.lon_deg for s in up], dtype=np.float64)
    n, e = _local_m(lat, lon, f.mission.origin.lat_deg, f.mission.origin.lon_deg)
    z = np.array([s.rel_alt_m or 0.0 for s in up], dtype=np.float64)
    # The nearest pair from a spatial index, not an N x N matrix each tick (issue 24).
    return closest_pair(np.column_stack([n, e, z]))[2]


async def measure(f: Flight) -> None:
    """Sample the separation on every tick of the return until cancelled (a background task)."""
    while True:
        await asyncio.sleep(f.clock.wall_s(tick_s(f)))
        if f.phase not in _RETURNING:
            continue
        d = separation_m(f)
        if d is not None and (f.return_min_separation_m is None or d < f.return_min_separation_m):
            f.return_min_separation_m = d
