"""The phases of a flight, each a small async function over the shared `Flight`.

connect -> preflight -> takeoff -> survey (survey.py) -> return. Every phase
runs under `timed`, which turns its timeout or its vehicles' command failures
into a MissionFailedError naming the phase and the vehicles at fault. Every
wait on a vehicle is `watch.until`: re-checked on a clock tick as well as on
frames, and given up when the vehicle is lost or someone else flies it, so a
silent vehicle never holds a phase to its timeout: the flight goes on without it.
"""

from __future__ import annotations

import asyncio
import contextlib
import functools
import logging
from collections.abc import Awaitable, Callable

import numpy as np

from bee_gcs.coverage import survey_floor_m
from bee_gcs.errors import (
    CommandError,
    CommandRejectedError,
    CommandTimeoutError,
    MissionFailedError,
)
from bee_gcs.flight import actions, audit, plans, spread
from bee_gcs.flight.context import Flight, Member
from bee_gcs.flight.failsafes import OffboardLoss, Role, commanded, px4_offboard_loss
from bee_gcs.flight.watch import tick_s, until
from bee_gcs.link.vehicle import (
    ESTIMATOR_MESSAGE,
    PLAN_MODE,
    TELEMETRY_MESSAGES,
    UNUSED_MESSAGES,
    VehicleLink,
)
from bee_gcs.model import Autopilot, GlobalSetpoint, VehicleState
from bee_gcs.optimiser.spatial import close_pairs

log = logging.getLogger(__name__)

_ARM_RETRY_S = 1.0


async def timed(
    f: Flight, phase: str, timeout_s: float, body: Callable[[Flight], Awaitable[str]]
) -> None:
    """Run one phase under its timeout (mission seconds)."""
    f.phase = phase
    log.info("phase %s (timeout %g s)", phase, timeout_s)
    try:
        try:
            async with asyncio.timeout(f.clock.wall_s(timeout_s)):
                await body(f)
        except* CommandError as group:
            reasons = "; ".join(str(e) for e in group.exceptions)
            raise MissionFailedError(phase, reasons) from None
    except TimeoutError:
        raise MissionFailedError(
            phase, f"timed out after {timeout_s:g} s: {waiting_for(f, phase)}"
        ) from None


async def connect(f: Flight) -> str:
    """Until the mission's vehicles are heard (their autopilot known), and not silent since."""
    count = f.mission.vehicles.count
    while len(_heard(f)) < count:
        f.router.new_vehicle.clear()
        with contextlib.suppress(TimeoutError):  # a tick: one heard may have fallen silent
            async with asyncio.timeout(f.clock.wall_s(tick_s(f))):
                await f.router.new_vehicle.wait()
    f.router.fix_vehicle_ids()
    links = sorted(_heard(f), key=lambda link: link.vehicle_id)[:count]
    f.members = [Member(i, link, clock=f.clock, bridge=f.bridge) for i, link in enumerate(links)]
    for m in f.members:
        log.info("vehicle %d: %s", m.sysid, m.link.state.autopilot.value)
    return "connected"


def _heard(f: Flight) -> list[VehicleLink]:
    return [link for link in f.known() if not f.silent(link.state)]


async def preflight(f: Flight) -> str:
    """Telemetry at the mission's rates, until every vehicle may take off; then each
    one's geofence and rally point, read back (a vehicle that does not hold them as sent
    is not armed)."""
    async with asyncio.TaskGroup() as tg:
        for m in f.members:
            m.own(tg.create_task(_prepare(f, m), name=f"vehicle[{m.sysid}].preflight"))
    await plans.hand_over(f)
    if not any(m.role is Role.GROUND for m in f.members):
        raise MissionFailedError("preflight", "no vehicle left to fly: " + roles(f))
    return "ready"


async def _prepare(f: Flight, m: Member) -> None:
    link, rates = m.link, f.mission.rates
    wanted = [(name, hz or rates.telemetry_hz) for name, hz in TELEMETRY_MESSAGES.items()]
    if link.autopilot in ESTIMATOR_MESSAGE:
        wanted.append((ESTIMATOR_MESSAGE[link.autopilot], 1.0))
    # Made one at a time, as each is sent: a preflight cancelled half-way (a duplicate
    # sysid, a lost vehicle) leaves no coroutine behind that was never awaited.
    requests = [functools.partial(link.request_interval, name, hz) for name, hz in wanted]
    requests += [
        functools.partial(link.stop_stream, name)
        for name in UNUSED_MESSAGES.get(link.autopilot, ())
    ]
    for request in requests:
        if not commanded(m.role):
            continue  # lost meanwhile: no point asking
        try:
            await request()
        except CommandError as exc:
            # PX4 streams most of these anyway; a refusal is not fatal, silence below is.
            log.info("%s", exc)
    await audit.audit(f, m)
    if link.autopilot is Autopilot.PX4 and commanded(m.role):
        m.offboard_loss = await _offboard_loss(m)
    if commanded(m.role):
        await until(f, m, lambda s: not not_ready(f, s))


async def _offboard_loss(m: Member) -> OffboardLoss | None:
    """What this PX4 does when our setpoints stop, from its own parameters (None: unknown,
    and then PX4 leaving OFFBOARD is never mended)."""
    try:
        action = await m.link.read_param("COM_OBL_RC_ACT")
        after = await m.link.read_param("COM_OF_LOSS_T")
    except CommandError as exc:
        log.warning("vehicle %d: offboard-loss fallback unknown, never mended: %s", m.sysid, exc)
        return None
    loss = px4_offboard_loss(round(action.value), after.value)
    log.info(
        "vehicle %d: COM_OBL_RC_ACT %d, COM_OF_LOSS_T %g s: back into OFFBOARD only from %s",
        m.sysid,
        round(action.value),
        after.value,
        ", ".join(sorted(loss.modes)) or "no mode",
    )
    return loss


def not_ready(f: Flight, s: VehicleState) -> list[str]:
    """Why a vehicle may not take off yet (empty: ready)."""
    why = []
    safety = f.mission.safety
    if s.gps_fix < 3:
        why.append(f"no 3D fix (fix type {s.gps_fix})")
    if not s.estimator_ready:
        why.append("estimator has no absolute position")
    if s.lat_deg is None:
        why.append("no GLOBAL_POSITION_INT")
    if s.battery_pct is None:
        why.append("no battery level")
    elif s.battery_pct < safety.min_battery_pct:
        why.append(f"battery {s.battery_pct:.0f}% < {safety.min_battery_pct:g}%")
    if s.armed:
        why.append("already armed")
    return why


async def takeoff(f: Flight) -> str:
    """Every vehicle still ours climbs to the survey altitude, all at once; vehicles
    launched closer than the separation then spread apart (spread.py)."""
    _check_launch_spacing(f)
    async with asyncio.TaskGroup() as tg:
        for m in f.members:
            if m.role is Role.GROUND:
                m.own(tg.create_task(launch(f, m), name=f"vehicle[{m.sysid}].takeoff"))
    await spread.spread(f)
    return "airborne"


def _check_launch_spacing(f: Flight) -> None:
    """The pairs standing closer than the separation: the watchdog's `crowded` pairs."""
    limit_m = f.mission.safety.min_separation_m
    xy_m = f.positions() * f.mission.grid.cell_m
    seen = np.flatnonzero(np.all(np.isfinite(xy_m), axis=1))
    pairs, gaps_m = close_pairs(xy_m[seen], limit_m)
    crowded = {
        (min(a, b), max(a, b))
        for a, b in ((f.members[seen[i]].sysid, f.members[seen[j]].sysid) for i, j in pairs)
    }
    f.separation.crowded = crowded
    f.separation.launched_crowded = len(crowded)
    if crowded:
        k = int(np.argmin(gaps_m))
        log.warning(
            "%d pair(s) stand closer than %g m (vehicles %d and %d: %.1f m): they climb "
            "straight up and spread apart at the survey altitude before the survey",
            len(crowded),
            limit_m,
            f.members[seen[pairs[k, 0]]].sysid,
            f.members[seen[pairs[k, 1]]].sysid,
            gaps_m[k],
        )


async def relaunch(f: Flight, m: Member) -> None:
    """A vehicle down as we asked, or one the operator said to take back from the ground,
    flies again: ours from the ground up (the watch let its link go on landing)."""
    m.link.take_back()
    m.role, m.home_commanded, m.armed_by_us = Role.GROUND, False, False
    await launch(f, m)


async def launch(f: Flight, m: Member) -> None:
    """Climb straight up from where the vehicle stands, in the plan's mode."""
    link, alt_m = m.link, f.mission.survey_altitude_m
    s = link.state
    if s.lat_deg is None or s.lon_deg is None:  # preflight waited for it: it is not ours
        return
    here = GlobalSetpoint(s.lat_deg, s.lon_deg, alt_m)
    m.role = Role.TAKEOFF
    # From here the mode it stands in is ours to keep: a change before our own mode
    # command (PX4's 1 s of setpoints first) is someone else's, as any later one.
    m.commanded_mode = s.mode
    floor_m = survey_floor_m(alt_m)
    try:
        if link.autopilot is Autopilot.PX4:
            link.setpoint = here  # streamed by the router before and after OFFBOARD
            await asyncio.sleep(f.clock.wall_s(actions.PX4_PRESTREAM_S))
            await actions.set_mode(m, PLAN_MODE[Autopilot.PX4])
            await _arm(f, m)
        else:
            await actions.set_mode(m, PLAN_MODE[Autopilot.ARDUPILOT])
            await _arm(f, m)
            # ArduCopter disarms on the ground after a few seconds: take off at once.
            await actions.takeoff(m, alt_m)
    except CommandError:
        if commanded(m.role):
            raise
        log.warning("vehicle %d: take-off given up (%s)", m.sysid, m.label)
        return
    if not await until(f, m, lambda st: (st.rel_alt_m or 0.0) >= floor_m):
        return
    link.setpoint = here
    m.role = Role.PLAN
    await actions.change_speed(m, f.mission.cruise_speed_mps)
    log.info("vehicle %d at %.0f m", m.sysid, link.state.rel_alt_m or 0.0)


async def _arm(f: Flight, m: Member) -> None:
    """Arm, retrying while the autopilot refuses for now (pre-arm checks still settling)."""
    while commanded(m.role):
        try:
            await actions.arm(m)
            return
        except CommandRejectedError as exc:
            reasons = [t for t in m.link.statustexts if "arm" in t.lower()]
            log.warning("%s%s", exc, f" ({reasons[-1]})" if reasons else "")
            if exc.result not in ("TEMPORARILY_REJECTED", "FAILED"):
                raise
        except CommandTimeoutError as exc:
            # No ACK or no armed HEARTBEAT yet (a busy link): arming again is harmless.
            log.warning("%s; again", exc)
        await asyncio.sleep(f.clock.wall_s(_ARM_RETRY_S))


async def wait_down(f: Flight, *, timeout_s: float, phase: str) -> None:
    """Until every vehicle we still command is landed and disarmed.

    Vehicles lost, or flown by a pilot or their autopilot, are not waited for.
    """
    f.phase = phase

    async def down(m: Member) -> None:
        if await until(f, m, lambda s: not s.armed):
            m.role = Role.DOWN  # as soon as it is: the table shows each vehicle's own state

    try:
        async with asyncio.timeout(f.clock.wall_s(timeout_s)), asyncio.TaskGroup() as tg:
            for m in f.members:
                tg.create_task(down(m), name=f"vehicle[{m.sysid}].down")
    except TimeoutError:
        up = [m.sysid for m in f.members if commanded(m.role) and m.link.state.armed]
        raise MissionFailedError(
            phase, f"vehicles {up} still armed after {timeout_s:g} s"
        ) from None
    others = [m for m in f.members if m.role is not Role.DOWN]
    if others:
        log.warning("not waited for: %s", roles(f, others))


def roles(f: Flight, members: list[Member] | None = None) -> str:
    """Each vehicle's role and whether it is up, for an operator."""
    return ", ".join(
        f"vehicle {m.sysid}: {m.label} ({'armed' if m.link.state.armed else 'disarmed'})"
        for m in (f.members if members is None else members)
    )


def waiting_for(f: Flight, phase: str) -> str:
    """Who a timed-out phase was waiting for, and why."""
    if phase == "connect":
        heard = sorted(v.sysid for v in f.known())
        want = f.mission.vehicles.sysids
        missing = (
            f"missing sysids {sorted(set(want) - set(heard))}"
            if want
            else f"heard {len(heard)} of {f.mission.vehicles.count} vehicles"
        )
        silent = sorted(v.sysid for v in f.known() if f.silent(v.state))
        rejected = f.router.signing_rejected.describe()
        return (
            f"{missing} (heard {heard}{f'; silent since: {silent}' if silent else ''})"
            f"{f'; {rejected}' if rejected else ''}"
        )
    parts = []
    for m in f.members:
        s = m.link.state
        if phase == "preflight" and (why := not_ready(f, s)):
            parts.append(f"vehicle {m.sysid}: {', '.join(why)}")
        elif phase == "takeoff" and m.role is not Role.PLAN:
            parts.append(
                f"vehicle {m.sysid}: {s.mode}, {'armed' if s.armed else 'disarmed'}, "
                f"{s.rel_alt_m or 0.0:.1f} m"
            )
    return "; ".join(parts) or "no progress"
