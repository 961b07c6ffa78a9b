"""What the flight does to one vehicle: the commands it plans, and out of turn: go home,
back into OFFBOARD after our own stream lapsed, handed back by the operator, disarm.

Every command goes through `set_mode` / `arm` / ... here, so the vehicle's record
of what we told it (`Member.orders`) is always right: what the vehicle does that
is not in that record belongs to its pilot or its autopilot (failsafes.py). A
vehicle out of our command is never sent anything again, not even at the end.
The action tasks never raise a command's failure.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging

from bee_gcs.errors import CommandError, CommandRejectedError, LinkTimeoutError
from bee_gcs.flight.context import Flight, Member
from bee_gcs.flight.failsafes import Act, Authority, Role, Verdict, commanded
from bee_gcs.link.vehicle import LAND_MODE, PLAN_MODE, RTL_MODE
from bee_gcs.model import Autopilot, GlobalSetpoint, LandedState

log = logging.getLogger(__name__)

_REJOIN_TRIES = 4
_REJOIN_PAUSE_S = 0.5
_SETTLE_S = 2.0  # mission seconds for a taken-back vehicle to stop saying it is landing
# PX4 wants setpoints streaming before it accepts OFFBOARD (mission seconds).
PX4_PRESTREAM_S = 1.0
# Unconfirmed mode commands are said this many times (nobody will confirm them)...
_UNCONFIRMED_REPEATS = 3
# ...and may take this long to show (mission seconds): not someone else's change meanwhile.
_UNCONFIRMED_SETTLE_S = 3.0


def apply(f: Flight, m: Member, verdict: Verdict, now_s: float, tg: asyncio.TaskGroup) -> None:
    """Carry out a failsafe verdict for one vehicle (actions as tasks in `tg`)."""
    leaving = commanded(m.role) and verdict.role.authority is Authority.THEIRS
    m.role, m.role_mode = verdict.role, verdict.mode
    if verdict.note:
        m.note(now_s, verdict.note, kind="vehicle_left_plan" if leaving else verdict.kind)
    if verdict.act is Act.REJOIN:
        m.expect(m.link.state.mode)  # it stays in its fallback until OFFBOARD shows
        m.action = tg.create_task(rejoin(f, m, now_s), name=f"vehicle[{m.sysid}].rejoin")
    elif verdict.act is Act.SEND_HOME:
        m.expect(m.link.state.mode)
        m.action = tg.create_task(send_home(m), name=f"vehicle[{m.sysid}].home")
    elif verdict.act is Act.RELEASE:
        release(m)


def release(m: Member) -> None:
    """Out of our hands: nothing more is sent to it, and nothing of ours goes on for it."""
    m.cancel_all()
    m.link.let_go()


async def set_mode(m: Member, name: str) -> None:
    """Our mode command, confirmed from HEARTBEAT (link.set_mode), on the record."""
    previous, m.commanded_mode = m.commanded_mode, name
    # It may go on showing the mode it is in while ours settles, if that mode is ours
    # (or already expected): one someone chose since the watch's last tick (a pilot's,
    # during PX4's second of setpoints) stays theirs, and is judged so next tick.
    shown = m.link.state.mode
    m.expect(name, *([shown] if shown == previous or shown in m.expected_modes else []))
    try:
        with m.commanding():
            await m.link.set_mode(name)
    except CommandError:
        # Refused, or not confirmed in time: what we told it before stands, and a late
        # change to `name` is given a while to show before it counts as someone else's.
        m.commanded_mode = previous
        m.settle_until_s = m.clock.now_s() + _UNCONFIRMED_SETTLE_S
        raise
    if m.cruise_speed_m_s is not None and not m.link.state.on_ground:
        await change_speed(m, m.cruise_speed_m_s)  # a mode change forgets the last one


async def change_speed(m: Member, speed_m_s: float) -> None:
    """MAV_CMD_DO_CHANGE_SPEED, acknowledged; if refused, the vehicle keeps its own speed."""
    m.cruise_speed_m_s = speed_m_s
    try:
        await m.link.change_speed(speed_m_s)
    except CommandError as exc:
        log.info("%s: it flies at its own speed (%s)", exc, m.link.state.mode)
        return
    log.info("vehicle %d: %g m/s in %s", m.sysid, speed_m_s, m.link.state.mode)


async def arm(m: Member) -> None:
    m.armed_by_us = True
    with m.commanding():
        await m.link.arm()


async def takeoff(m: Member, rel_alt_m: float) -> None:
    with m.commanding():
        await m.link.takeoff(rel_alt_m)


async def rejoin(f: Flight, m: Member, now_s: float) -> None:
    """Back into OFFBOARD after our own stream lapsed; home if the vehicle will not go."""
    plan_mode = PLAN_MODE[m.link.autopilot]
    for attempt in range(_REJOIN_TRIES):
        if m.link.state.mode == plan_mode:
            return
        try:
            await set_mode(m, plan_mode)
            return
        except CommandRejectedError as exc:
            # PX4 refuses OFFBOARD until it has seen setpoints again: they are streaming.
            if exc.result != "TEMPORARILY_REJECTED" or attempt == _REJOIN_TRIES - 1:
                m.note(now_s, f"cannot rejoin ({exc}): going home")
                break
            await asyncio.sleep(f.clock.wall_s(_REJOIN_PAUSE_S))
        except CommandError as exc:
            m.note(now_s, f"cannot rejoin ({exc}): going home")
            break
    if commanded(m.role):  # not released meanwhile
        m.role = Role.RETURNING
        await send_home(m)


async def hand_back(f: Flight, m: Member) -> None:
    """The operator's `rejoin`: a vehicle someone else flew is ours again, in the plan."""
    s = m.link.state
    now_s = f.clock.now_s()
    if s.lat_deg is None or s.lon_deg is None:
        m.note(now_s, "rejoin refused: no position")
        return
    # Hold where it is until the next planning step; PX4 wants the stream before OFFBOARD.
    m.link.take_back()
    m.link.setpoint = GlobalSetpoint(s.lat_deg, s.lon_deg, f.mission.survey_altitude_m)
    m.armed_by_us, m.home_commanded = True, False
    try:
        with m.commanding():
            if m.link.autopilot is Autopilot.PX4:
                await asyncio.sleep(f.clock.wall_s(PX4_PRESTREAM_S))
            await set_mode(m, PLAN_MODE[m.link.autopilot])
            # One its autopilot was landing says so until its next EXTENDED_SYS_STATE: in
            # the plan that would read as a landing of its own, and release it again.
            with contextlib.suppress(LinkTimeoutError):
                await m.link.wait_for(
                    lambda st: st.landed is not LandedState.LANDING, timeout_s=_SETTLE_S
                )
    except CommandError as exc:
        release(m)
        m.note(f.clock.now_s(), f"rejoin failed ({exc}): still {m.label}")
        return
    m.role, m.role_mode = Role.PLAN, ""
    m.note(f.clock.now_s(), "handed back by the operator: in the plan", kind="vehicle_rejoined")


async def send_home(m: Member, *, mode: str = "rtl") -> None:
    """RTL (or LAND), confirmed; if refused, the other one; never raises."""
    link = m.link
    m.home_commanded = True
    link.setpoint = None
    first, second = (RTL_MODE, LAND_MODE) if mode == "rtl" else (LAND_MODE, RTL_MODE)
    for table in (first, second):
        name = table[link.autopilot]
        try:
            await set_mode(m, name)
            log.info("vehicle %d: %s", m.sysid, name)
            return
        except CommandError as exc:
            log.warning("%s", exc)
    send_home_unconfirmed(m, mode=mode, repeats=1)


def send_home_unconfirmed(
    m: Member, *, mode: str = "rtl", repeats: int = _UNCONFIRMED_REPEATS
) -> None:
    """Say RTL (or LAND) without waiting: nobody would confirm it."""
    name = (LAND_MODE if mode == "land" else RTL_MODE)[m.link.autopilot]
    m.link.setpoint = None
    m.commanded_mode = name
    m.home_commanded = True
    m.settle_until_s = m.clock.now_s() + _UNCONFIRMED_SETTLE_S
    m.link.send_mode_unconfirmed(name, times=repeats)


async def disarm(m: Member) -> None:
    """Disarm on the ground; if refused (it is flying after all), land it."""
    m.home_commanded = True
    m.armed_by_us = False
    try:
        with m.commanding():
            await m.link.disarm()
    except CommandError as exc:
        log.warning("%s: landing instead", exc)
        await send_home(m, mode="land")


async def come_home(f: Flight, *, mode: str) -> None:
    """Every vehicle we command that is not on the ground goes home, all at once.

    Vehicles a pilot or the autopilot flies are left to them.
    """
    tick_s = 1.0 / f.mission.rates.telemetry_hz
    async with asyncio.TaskGroup() as tg:
        sent: dict[int, tuple[Member, asyncio.Task[None]]] = {}
        for m in f.members:
            if m.role is Role.LOST:
                # Its own failsafe does the rest, if it hears nothing of this.
                send_home_unconfirmed(m, mode=mode)
                continue
            if not commanded(m.role) or (
                m.role in (Role.RETURNING, Role.HOME) and m.home_commanded
            ):
                continue  # someone else's, or already on its way
            m.cancel_action()
            s = m.link.state
            if s.on_ground:
                m.link.setpoint = None
                if s.armed:  # armed but never left the ground (a failed take-off)
                    task = tg.create_task(disarm(m), name=f"vehicle[{m.sysid}].disarm")
                    sent[m.sysid] = (m, task)
                continue
            m.role = Role.RETURNING
            task = tg.create_task(send_home(m, mode=mode), name=f"vehicle[{m.sysid}].home")
            sent[m.sysid] = (m, task)
        # A vehicle lost (or taken) while we wait for its confirmation is not waited for.
        while waiting := [task for _, task in sent.values() if not task.done()]:
            await asyncio.wait(waiting, timeout=f.clock.wall_s(tick_s))
            for m, task in sent.values():
                if not task.done() and not commanded(m.role):
                    task.cancel()
                    if m.role is Role.LOST:
                        send_home_unconfirmed(m, mode=mode)


def last_resort(f: Flight) -> None:
    """Whatever went wrong: nobody of ours stays in the air without a command to come home."""
    for m in f.members:
        ours = m.role.authority is not Authority.THEIRS
        if ours and m.link.state.armed and not m.home_commanded:
            log.error("vehicle %d still armed at exit: sending RTL", m.sysid)
            send_home_unconfirmed(m)
