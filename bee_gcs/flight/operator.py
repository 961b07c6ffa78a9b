"""The operator's commands applied to the running flight, from MQTT or the web map.

`obey` takes a parsed command and returns '' (done) or the reason it is
refused; the bridge acknowledges it either way.
"""

from __future__ import annotations

import asyncio
import logging
from collections.abc import Mapping
from typing import Any

import numpy as np

from bee_gcs import coverage as cov
from bee_gcs.commands import (
    AddHotspotCommand,
    Command,
    DetectionCommand,
    LandCommand,
    PauseCommand,
    RejoinCommand,
    ReloadedCommand,
    RemoveHotspotCommand,
    ResumeCommand,
    RtlCommand,
    parse_command,
)
from bee_gcs.errors import CommandRejected
from bee_gcs.flight import actions
from bee_gcs.flight.context import Flight
from bee_gcs.flight.detections import detected
from bee_gcs.flight.failsafes import Role, commanded
from bee_gcs.model import GlobalSetpoint
from bee_gcs.mqtt import MqttBridge

log = logging.getLogger(__name__)

# Phases in which the survey is still to come or going on.
_BEFORE_RETURN = frozenset({"connect", "preflight", "takeoff", "survey"})


async def serve(f: Flight, bridge: MqttBridge) -> None:
    """Obey the bridge's commands for as long as the flight runs."""
    async with asyncio.TaskGroup() as tg:
        async for command in bridge.commands():
            reason = obey(f, command, tg)
            bridge.ack(command, accepted=not reason, reason=reason)


class MapInbox:
    """Commands from the web map, waiting for the flight's operator task (bounded: 16)."""

    def __init__(self, f: Flight, *, size: int = 16, timeout_s: float = 10.0) -> None:
        self._f = f
        self._timeout_s = timeout_s
        self._queue: asyncio.Queue[tuple[object, asyncio.Future[dict[str, Any]]]] = asyncio.Queue(
            maxsize=size
        )

    async def submit(self, doc: Mapping[str, Any]) -> dict[str, Any]:
        """Hand one command to the flight and wait for its ack (the page shows it)."""
        if self._queue.full():
            return {
                "id": doc.get("id"),
                "command": doc.get("command"),
                "accepted": False,
                "reason": "busy: 16 commands are waiting for the flight",
            }
        done: asyncio.Future[dict[str, Any]] = asyncio.get_running_loop().create_future()
        self._queue.put_nowait((doc, done))
        try:
            async with asyncio.timeout(self._timeout_s):
                return await done
        except TimeoutError:
            return {
                "id": doc.get("id"),
                "command": doc.get("command"),
                "accepted": False,
                "reason": f"the flight did not answer within {self._timeout_s:g} s",
            }

    async def serve(self) -> None:
        """Carry out the map's commands for as long as the flight runs."""
        async with asyncio.TaskGroup() as tg:
            while True:
                doc, done = await self._queue.get()
                if not done.done():
                    done.set_result(answer(self._f, doc, tg))


def answer(f: Flight, doc: object, tg: asyncio.TaskGroup) -> dict[str, Any]:
    """A command from the web map, through the same validation and `obey` as MQTT; its ack."""
    try:
        command = parse_command(doc, grid=f.mission.grid, origin=f.mission.origin)
    except CommandRejected as exc:
        log.warning("map: command refused: %s", exc)
        return {"id": exc.id, "command": exc.command, "accepted": False, "reason": str(exc)}
    reason = obey(f, command, tg)
    log.log(
        logging.WARNING if reason else logging.INFO,
        "map: command %s %r %s%s",
        command.name,
        command.id,
        "refused" if reason else "accepted",
        f": {reason}" if reason else "",
    )
    return {"id": command.id, "command": command.name, "accepted": not reason, "reason": reason}


def obey(f: Flight, command: Command, tg: asyncio.TaskGroup) -> str:
    """Carry out an operator's command; the reason it is refused, or ''."""
    if isinstance(command, PauseCommand | ResumeCommand):
        return _pause(f, command)
    if isinstance(command, RtlCommand | LandCommand):
        return _home(f, command, tg)
    if isinstance(command, RejoinCommand):
        return _rejoin(f, command, tg)
    if isinstance(command, ReloadedCommand):
        return _reloaded(f, command)
    if isinstance(command, AddHotspotCommand | RemoveHotspotCommand | DetectionCommand):
        if f.phase not in _BEFORE_RETURN:
            return f"the survey is over (phase {f.phase})"
        if isinstance(command, DetectionCommand):
            return _detection(f, command)
        if isinstance(command, AddHotspotCommand):
            f.coverage = cov.with_hotspot(f.coverage, command.x, command.y, command.weight)
            log.info("hotspot added at (%g, %g), weight %g", command.x, command.y, command.weight)
            return ""
        return _remove_hotspot(f, command)
    return f"unknown command {command.name}"


def _reloaded(f: Flight, command: ReloadedCommand) -> str:
    """The crew's word that a vehicle waiting on the ground (confirm_swap) is ready."""
    battery = f.mission.vehicles.battery
    if f.sorties is None or battery is None or not battery.confirm_swap:
        return "no swap to confirm (vehicles.battery.confirm_swap is not set)"
    if command.sysid not in {m.sysid for m in f.members}:
        return f"no vehicle {command.sysid} in this flight"
    f.sorties.reloaded.setdefault(command.sysid, asyncio.Event()).set()
    log.info("vehicle %d reloaded (the operator)", command.sysid)
    return ""


def _detection(f: Flight, command: DetectionCommand) -> str:
    """A hotspot seen by someone else: the same path as the cameras' detections."""
    detected(f, command.x, command.y, source=command.source, confidence=command.confidence)
    return ""


def _pause(f: Flight, command: PauseCommand | ResumeCommand) -> str:
    if f.phase != "survey":
        return f"only during the survey (phase {f.phase})"
    if isinstance(command, ResumeCommand):
        if not f.paused:
            return "not paused"
        f.paused = False
        return ""
    f.paused = True
    for m in f.members:  # hold where they are
        s = m.link.state
        if m.role is Role.PLAN and s.lat_deg is not None and s.lon_deg is not None:
            m.link.setpoint = GlobalSetpoint(s.lat_deg, s.lon_deg, f.mission.survey_altitude_m)
    return ""


def _home(f: Flight, command: RtlCommand | LandCommand, tg: asyncio.TaskGroup) -> str:
    mode = "rtl" if isinstance(command, RtlCommand) else "land"
    if command.sysid is None and f.phase in _BEFORE_RETURN:
        # Everyone home is the operator ending the flight, as Ctrl-C does: the
        # phases stop (a take-off too) and the flight ends "aborted".
        if not f.abort.is_set():
            f.operator_stop = (mode, f"{mode}, command {command.id!r}")
            f.abort.set()
        return ""
    targets = [m for m in f.members if command.sysid in (None, m.sysid)]
    if not targets:
        return f"vehicle {command.sysid} is not in this flight"
    if command.sysid is not None and not commanded(targets[0].role):
        return f"vehicle {command.sysid} is not ours to command ({targets[0].label}): rejoin first"
    now_s = f.clock.now_s()
    for m in targets:
        if m.link.state.on_ground or not commanded(m.role):
            continue
        m.cancel_action()
        m.role = Role.HOME  # still ours: on the way home the operator asked for
        m.expect(m.link.state.mode)
        m.note(now_s, f"operator: {mode}")
        m.action = tg.create_task(
            actions.send_home(m, mode=mode), name=f"vehicle[{m.sysid}].{mode}"
        )
    return ""


def _rejoin(f: Flight, command: RejoinCommand, tg: asyncio.TaskGroup) -> str:
    """The operator hands a vehicle someone else flew back to the plan."""
    if f.phase != "survey":
        return f"only during the survey (phase {f.phase})"
    m = next((m for m in f.members if m.sysid == command.sysid), None)
    if m is None:
        return f"vehicle {command.sysid} is not in this flight"
    if commanded(m.role):
        return f"vehicle {m.sysid} is ours already ({m.label})"
    s = m.link.state
    if m.role is Role.LOST or f.silent(s):
        return f"vehicle {m.sysid} is not heard"
    if not s.armed or s.on_ground:
        return f"vehicle {m.sysid} is on the ground"
    m.cancel_action()
    m.action = tg.create_task(actions.hand_back(f, m), name=f"vehicle[{m.sysid}].rejoin")
    return ""


def _remove_hotspot(f: Flight, command: RemoveHotspotCommand) -> str:
    n = f.coverage.n_hotspots
    if command.index is not None:
        index = command.index
    elif command.x is not None and command.y is not None and n:
        d = np.linalg.norm(f.coverage.hotspots_xy - [command.x, command.y], axis=1)
        index = int(np.argmin(d))
        if d[index] > f.mission.cover_radius:
            return f"no hotspot within {f.mission.cover_radius:g} cells of that point"
    else:
        return "give index, or x and y"
    if not 0 <= index < n:
        return f"no hotspot {index} (there are {n})"
    f.coverage = cov.without_hotspot(f.coverage, index)
    log.info("hotspot %d removed", index)
    return ""
