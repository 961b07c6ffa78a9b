"""Preflight's parameter audit: each vehicle's own failsafes read back and, as the
mission says (`safety.vehicle_params`), set where they are missing; a vehicle that
cannot be made safe is kept on the ground with one line saying why, and the rest fly.

Every vehicle is audited at once (its own preflight task), and within a vehicle every
parameter is read, then set, at once: a swarm of fifty takes about as long as one
vehicle's slowest answer, each read and set with the mission's command timeout and
retries. What `ensure` changed is on the vehicle's record (metrics.json
`params_changed`) with the old value, and `safety.restore_params` puts it back once
every vehicle is down after a clean flight.
"""

from __future__ import annotations

import asyncio
import functools
import logging
from collections.abc import Awaitable, Callable, Mapping
from typing import TypeVar

from bee_gcs.errors import CommandError
from bee_gcs.flight.actions import release
from bee_gcs.flight.context import Flight, Member
from bee_gcs.flight.failsafes import Role
from bee_gcs.flight.vehicle_params import Need, ParamChange, Slot, needs
from bee_gcs.link.vehicle import ParamValue

log = logging.getLogger(__name__)

_T = TypeVar("_T")


async def audit(f: Flight, m: Member) -> None:
    """Check (and with `ensure`, set) this vehicle's parameters; ground it if it falls short."""
    mode = f.mission.safety.vehicle_params
    if mode == "ignore":
        return
    rows = needs(f.mission, Slot(m.link.autopilot, m.index, m.sysid))
    why = await _audit(m, rows, ensure=mode == "ensure")
    if why is not None:
        release(m)
        m.role = Role.REFUSED
        m.note(f.clock.now_s(), f"not armed: {why}")


async def _audit(m: Member, rows: tuple[Need, ...], *, ensure: bool) -> str | None:
    """Why the vehicle may not fly (None: it may)."""
    held = await _each({n.name: functools.partial(_read_any, m, n.names) for n in rows})
    values = {name: v for name, v in held.items() if isinstance(v, ParamValue)}
    unread = [
        f"{' or '.join(n.names)} not read ({_said(m, held[n.name])})"
        for n in rows
        if n.name not in values
    ]
    if unread:
        return "; ".join(unread)
    # From here on each parameter goes by the name the vehicle answered to.
    wrong = [n for n in rows if not n.accepts(values[n.name].value)]
    if not wrong:
        return None
    if not ensure:
        return "; ".join(
            f"{values[n.name].name} is {values[n.name].value:g}, needs {n.needed} ({n.why})"
            for n in wrong
        )
    set_ = await _each(
        {
            n.name: functools.partial(
                m.link.set_param, values[n.name].name, n.set_to, mav_type=values[n.name].mav_type
            )
            for n in wrong
        }
    )
    refused = []
    for n in wrong:
        result = set_[n.name]
        name, old = values[n.name].name, values[n.name].value
        if isinstance(result, ParamValue):
            m.params_changed.append(ParamChange(name, old, result.value))
            log.warning(
                "vehicle %d: %s %g -> %g (%s)",
                m.sysid,
                name,
                old,
                result.value,
                n.why,
                extra={"vehicle_id": m.sysid},
            )
        else:
            refused.append(
                f"{name} is {old:g} and could not be set to {n.set_to:g} ({_said(m, result)})"
            )
    return "; ".join(refused) or None


async def _read_any(m: Member, names: tuple[str, ...]) -> ParamValue:
    """The parameter under whichever of its `names` the vehicle answers to, all asked at
    once: the first answer ends the others (a firmware has one of them, and the name it
    lacks goes unanswered until its retries run out). The first name's error if none is."""
    if len(names) == 1:
        return await m.link.read_param(names[0])

    async def one(name: str) -> tuple[str, ParamValue | CommandError]:
        try:
            return name, await m.link.read_param(name)
        except CommandError as exc:
            return name, exc

    errors: dict[str, CommandError] = {}
    async with asyncio.TaskGroup() as tg:
        tasks = [tg.create_task(one(name), name=f"param[{name}]") for name in names]
        for next_done in asyncio.as_completed(tasks):
            name, got = await next_done
            if isinstance(got, ParamValue):
                for task in tasks:
                    task.cancel()
                return got
            errors[name] = got
    raise errors[names[0]]


def _said(m: Member, result: object) -> str:
    """A link error without the vehicle it names (the line names it once)."""
    return str(result).removeprefix(f"vehicle {m.sysid}: ")


async def _each(
    calls: Mapping[str, Callable[[], Awaitable[_T]]],
) -> dict[str, _T | CommandError]:
    """Every parameter's call at once: its result, or the CommandError it ended in."""

    async def one(call: Callable[[], Awaitable[_T]]) -> _T | CommandError:
        try:
            return await call()
        except CommandError as exc:
            return exc

    async with asyncio.TaskGroup() as tg:
        tasks = {name: tg.create_task(one(c), name=f"param[{name}]") for name, c in calls.items()}
    return {name: task.result() for name, task in tasks.items()}


async def restore(f: Flight) -> None:
    """Put back what `ensure` changed, on every vehicle heard and disarmed (never raises)."""
    async with asyncio.TaskGroup() as tg:
        for m in f.members:
            s = m.link.state
            if m.params_changed and not s.armed and not f.silent(s):
                tg.create_task(_restore(m), name=f"vehicle[{m.sysid}].restore")


async def _restore(m: Member) -> None:
    heard = m.link.params_heard
    back = {
        c.name: functools.partial(m.link.set_param, c.name, c.old, mav_type=heard[c.name].mav_type)
        for c in m.params_changed
        if c.name in heard
    }
    results = await _each(back)
    for i, c in enumerate(m.params_changed):
        result = results.get(c.name)
        if isinstance(result, ParamValue):
            m.params_changed[i] = ParamChange(c.name, c.old, c.new, restored=True)
            log.info("vehicle %d: %s restored to %g", m.sysid, c.name, c.old)
        elif result is not None:
            log.warning("vehicle %d: %s not restored: %s", m.sysid, c.name, _said(m, result))
