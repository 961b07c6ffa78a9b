"""What the flight does to one vehicle out of turn: rejoin the plan, go home, disarm.

Each is an action task of its own (`Member.action`) that never raises a
command's failure: a vehicle that will not rejoin is sent home, one that will
not go home in one mode is asked in the other, and at the very end nobody is
left armed without a command to come home.
"""

from __future__ import annotations

import asyncio
import logging

from bee_gcs.errors import CommandError, CommandRejectedError
from bee_gcs.flight.context import Flight, Member
from bee_gcs.flight.failsafes import Act, Verdict
from bee_gcs.link.vehicle import LAND_MODE, PLAN_MODE, RTL_MODE

log = logging.getLogger(__name__)

_REJOIN_TRIES = 4
_REJOIN_PAUSE_S = 0.5
# Unconfirmed mode commands are said this many times (nobody will confirm them).
_UNCONFIRMED_REPEATS = 3


def apply(f: Flight, m: Member, verdict: Verdict, now_s: float, tg: asyncio.TaskGroup) -> None:
    """Carry out a failsafe verdict for one vehicle (actions as tasks in `tg`)."""
    m.role = verdict.role
    m.note(now_s, verdict.note, kind=verdict.kind)
    if verdict.act is Act.REJOIN:
        m.action = tg.create_task(rejoin(f, m, now_s), name=f"vehicle[{m.sysid}].rejoin")
    elif verdict.act is Act.SEND_HOME:
        m.action = tg.create_task(send_home(m), name=f"vehicle[{m.sysid}].home")
    elif verdict.act is Act.GOING_HOME:
        m.home_commanded = True


async def rejoin(f: Flight, m: Member, now_s: float) -> None:
    """Back into the plan's mode; home if the vehicle will not go."""
    plan_mode = PLAN_MODE[m.link.autopilot]
    for attempt in range(_REJOIN_TRIES):
        if m.link.state.mode == plan_mode:
            m.role = "plan"
            return
        try:
            await m.link.set_mode(plan_mode)
        except CommandRejectedError as exc:
            # PX4 refuses OFFBOARD until it has seen setpoints again: they are streaming.
            if exc.result != "TEMPORARILY_REJECTED" or attempt == _REJOIN_TRIES - 1:
                m.note(now_s, f"cannot rejoin ({exc}): going home")
                break
            await asyncio.sleep(f.clock.wall_s(_REJOIN_PAUSE_S))
        except CommandError as exc:
            m.note(now_s, f"cannot rejoin ({exc}): going home")
            break
    else:
        m.role = "plan"
        return
    m.role = "home"
    await send_home(m)


async def send_home(m: Member, *, mode: str = "rtl") -> None:
    """RTL (or LAND), confirmed; if refused, the other one; never raises."""
    link = m.link
    m.home_commanded = True
    link.setpoint = None
    first, second = (RTL_MODE, LAND_MODE) if mode == "rtl" else (LAND_MODE, RTL_MODE)
    for table in (first, second):
        name = table[link.autopilot]
        try:
            await link.set_mode(name)
            log.info("vehicle %d: %s", m.sysid, name)
            return
        except CommandError as exc:
            log.warning("%s", exc)
    link.send_mode_unconfirmed(first[link.autopilot])


def send_home_unconfirmed(m: Member, *, mode: str = "rtl") -> None:
    """Say RTL (or LAND) a few times without waiting: nobody would confirm it."""
    table = LAND_MODE if mode == "land" else RTL_MODE
    m.link.setpoint = None
    m.link.send_mode_unconfirmed(table[m.link.autopilot], times=_UNCONFIRMED_REPEATS)
    m.home_commanded = True


async def disarm(m: Member) -> None:
    """Disarm on the ground; if refused (it is flying after all), land it."""
    m.home_commanded = True
    try:
        await m.link.disarm()
    except CommandError as exc:
        log.warning("%s: landing instead", exc)
        await send_home(m, mode="land")


async def come_home(f: Flight, *, mode: str) -> None:
    """Every vehicle not on the ground (or not known to be) goes home, all at once."""
    async with asyncio.TaskGroup() as tg:
        for m in f.members:
            if m.home_commanded and m.role in ("home", "quarantined"):
                continue  # on its way (battery, the operator, its failsafe), or not ours
            m.cancel_action()
            s = m.link.state
            silent = f.silent(s)
            if s.on_ground and not silent:
                m.link.setpoint = None
                if s.armed:  # armed but never left the ground (a failed take-off)
                    tg.create_task(disarm(m), name=f"vehicle[{m.sysid}].disarm")
                continue
            if silent:
                # Its own failsafe does the rest.
                send_home_unconfirmed(m, mode=mode)
                continue
            m.role = "home"
            tg.create_task(send_home(m, mode=mode), name=f"vehicle[{m.sysid}].home")


def last_resort(f: Flight) -> None:
    """Whatever went wrong: nobody stays in the air without a command to come home."""
    for m in f.members:
        if m.link.state.armed and not m.home_commanded:
            log.error("vehicle %d still armed at exit: sending RTL", m.sysid)
            send_home_unconfirmed(m)
