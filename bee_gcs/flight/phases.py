"""The phases of a flight, each a small async function over the shared `Flight`.

connect -> preflight -> takeoff -> survey (survey.py) -> return. Every phase
runs under `timed`, which turns its timeout or its vehicles' command failures
into a MissionFailedError naming the phase and the vehicles at fault.
"""

from __future__ import annotations

import asyncio
import logging
from collections.abc import Awaitable, Callable

import numpy as np

from bee_gcs.errors import (
    CommandError,
    CommandRejectedError,
    CommandTimeoutError,
    MissionFailedError,
    present,
)
from bee_gcs.flight.context import Flight, Member
from bee_gcs.link.vehicle import ESTIMATOR_MESSAGE, PLAN_MODE, TELEMETRY_MESSAGES, UNUSED_MESSAGES
from bee_gcs.model import Autopilot, GlobalSetpoint, VehicleState

log = logging.getLogger(__name__)

# Survey altitude reached, for take-off and for coverage (fraction of survey_altitude_m).
AT_ALTITUDE = 0.9
# PX4 wants setpoints streaming before it accepts OFFBOARD (mission seconds).
_PX4_PRESTREAM_S = 1.0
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
    """Until the mission's vehicles are heard (their autopilot known)."""
    count = f.mission.vehicles.count
    while len(f.known()) < count:
        f.router.new_vehicle.clear()
        await f.router.new_vehicle.wait()
    links = sorted(f.known(), key=lambda link: link.vehicle_id)[:count]
    f.members = [Member(i, link, bridge=f.bridge) for i, link in enumerate(links)]
    for m in f.members:
        log.info("vehicle %d: %s", m.sysid, m.link.state.autopilot.value)
    return "connected"


async def preflight(f: Flight) -> str:
    """Telemetry at the mission's rates, then until every vehicle may take off."""
    async with asyncio.TaskGroup() as tg:
        for m in f.members:
            tg.create_task(_prepare(f, m), name=f"vehicle[{m.sysid}].preflight")
    return "ready"


async def _prepare(f: Flight, m: Member) -> None:
    link, rates = m.link, f.mission.rates
    wanted = [(name, hz or rates.telemetry_hz) for name, hz in TELEMETRY_MESSAGES.items()]
    if link.autopilot in ESTIMATOR_MESSAGE:
        wanted.append((ESTIMATOR_MESSAGE[link.autopilot], 1.0))
    requests = [link.request_interval(name, hz) for name, hz in wanted]
    requests += [link.stop_stream(name) for name in UNUSED_MESSAGES.get(link.autopilot, ())]
    for request in requests:
        try:
            await request
        except CommandError as exc:
            # PX4 streams most of these anyway; a refusal is not fatal, silence below is.
            log.info("%s", exc)
    await link.wait_for(lambda s: not not_ready(f, s), timeout_s=None)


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
    """Every vehicle climbs to the survey altitude, all at once."""
    _check_launch_spacing(f)
    async with asyncio.TaskGroup() as tg:
        for m in f.members:
            tg.create_task(_launch(f, m), name=f"vehicle[{m.sysid}].takeoff")
    return "airborne"


def _check_launch_spacing(f: Flight) -> None:
    xy = f.positions()
    d_m = np.linalg.norm(xy[:, None, :] - xy[None, :, :], axis=2) * f.mission.grid.cell_m
    np.fill_diagonal(d_m, np.inf)
    if d_m.size and d_m.min() < f.mission.safety.min_separation_m:
        i, j = np.unravel_index(int(np.argmin(d_m)), d_m.shape)
        log.warning(
            "vehicles %d and %d stand %.1f m apart (< %g m): they climb straight up",
            f.members[i].sysid,
            f.members[j].sysid,
            d_m[i, j],
            f.mission.safety.min_separation_m,
        )


async def _launch(f: Flight, m: Member) -> None:
    """Climb straight up from where the vehicle stands, in the plan's mode."""
    link, alt_m = m.link, f.mission.survey_altitude_m
    s = link.state
    # Preflight waited for a position.
    here = GlobalSetpoint(
        present(s.lat_deg, "its latitude"), present(s.lon_deg, "its longitude"), alt_m
    )
    m.role = "takeoff"
    if link.autopilot is Autopilot.PX4:
        link.setpoint = here  # streamed by the router before and after OFFBOARD
        await asyncio.sleep(f.clock.wall_s(_PX4_PRESTREAM_S))
        await link.set_mode(PLAN_MODE[Autopilot.PX4])
        await _arm(f, m)
    else:
        await link.set_mode(PLAN_MODE[Autopilot.ARDUPILOT])
        await _arm(f, m)
        # ArduCopter disarms on the ground after a few seconds: take off at once.
        await link.takeoff(alt_m)
    await link.wait_for(lambda st: (st.rel_alt_m or 0.0) >= AT_ALTITUDE * alt_m, timeout_s=None)
    link.setpoint = here
    m.role = "plan"
    log.info("vehicle %d at %.0f m", m.sysid, link.state.rel_alt_m or 0.0)


async def _arm(f: Flight, m: Member) -> None:
    """Arm, retrying while the autopilot refuses for now (pre-arm checks still settling)."""
    while True:
        try:
            await m.link.arm()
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
    """Until every vehicle we can hear is landed and disarmed."""
    f.phase = phase

    async def down(m: Member) -> None:
        await m.link.wait_for(lambda s: not s.armed or f.silent(s), timeout_s=None)
        if not m.link.state.armed:
            m.role = "down"  # as soon as it is: the table shows each vehicle's own state

    try:
        async with asyncio.timeout(f.clock.wall_s(timeout_s)), asyncio.TaskGroup() as tg:
            for m in f.members:
                if m.role == "quarantined":
                    continue  # never commanded home: not waited for
                tg.create_task(down(m), name=f"vehicle[{m.sysid}].down")
    except TimeoutError:
        up = [m.sysid for m in f.members if m.link.state.armed]
        raise MissionFailedError(
            phase, f"vehicles {up} still armed after {timeout_s:g} s"
        ) from None
    lost = [m.sysid for m in f.members if m.link.state.armed]
    if lost:
        log.warning("vehicles %s silent; last seen armed (RTL was sent)", lost)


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
        return f"{missing} (heard {heard})"
    parts = []
    for m in f.members:
        s = m.link.state
        if phase == "preflight" and (why := not_ready(f, s)):
            parts.append(f"vehicle {m.sysid}: {', '.join(why)}")
        elif phase == "takeoff" and m.role != "plan":
            parts.append(
                f"vehicle {m.sysid}: {s.mode}, {'armed' if s.armed else 'disarmed'}, "
                f"{s.rel_alt_m or 0.0:.1f} m"
            )
    return "; ".join(parts) or "no progress"
