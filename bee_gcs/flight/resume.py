"""`fly --resume FLIGHT_DIR [--take-back]`: finish a flight whose `fly` died.

The journal (journal.py) says which mission was flown, how its clock ran and
what was covered; the resumed flight goes on in the same folder, on the same
mission clock, with those hotspots covered, so none is placed twice. Once
connected, each vehicle in the air is judged by the authority rules: one in
the plan's own mode (GUIDED, OFFBOARD: nothing else has flown it since) is
ours again; one on its own failsafe (RTL, LAND: its GCS-loss failsafe found us
gone) is the autopilot's unless the operator said `--take-back` (without it,
and no other vehicle to fly, the session is refused, exit 2, and may be run
again); one a pilot flies is the pilot's. A vehicle on the ground stays there.
"""

from __future__ import annotations

import asyncio
import logging
from pathlib import Path

from bee_gcs.errors import InputError, LinkTimeoutError, MissionFailedError, present
from bee_gcs.flight import actions, journal, phases
from bee_gcs.flight.context import Flight, Member
from bee_gcs.flight.failsafes import Role, authority
from bee_gcs.link.vehicle import PLAN_MODE
from bee_gcs.mission import Mission
from bee_gcs.model import GlobalSetpoint, VehicleState

log = logging.getLogger(__name__)


def mission_of(folder: Path) -> Path:
    """The mission file the flight in `folder` was flown with (its journal says)."""
    path = folder / journal.JOURNAL_FILE
    if not path.is_file():
        raise InputError(f"--resume {folder}: no {journal.JOURNAL_FILE} there: not a flight of fly")
    firsts = journal.read(path).of("flight")
    if not firsts:
        raise InputError(f"{path}: journal: no flight event: nothing to resume")
    return Path(str(firsts[0].data.get("mission")))


def resumable(folder: Path, mission: Mission, *, take_back: bool) -> journal.Resumed:
    """The flight in `folder`, if it may be resumed with `mission`; InputError if not."""
    where = f"--resume {folder}"
    mission_of(folder)  # a folder with a journal of a flight
    path = folder / journal.JOURNAL_FILE
    read = journal.read(path)
    firsts = read.of("flight")
    if read.finished:
        (last,) = read.of("end")[-1:]
        raise InputError(
            f"{where}: that flight ended ({last.data.get('status')}: "
            f"{last.data.get('reason')}): nothing to resume"
        )
    first = firsts[0].data
    flown = first.get("mission_sha256")
    ours = journal.mission_sha256(Path(mission.path))
    if flown is None or flown != ours:
        raise InputError(
            f"{where}: flown with another mission ({first.get('mission')}, sha256 "
            f"{str(flown)[:12]}), not {mission.path} ({str(ours)[:12]})"
        )
    if read.torn:
        log.warning("%s: the last line was cut short when fly died: skipped", path)
    return journal.Resumed(
        folder=folder,
        journal=read,
        take_back=take_back,
        zero_unix_s=float(first["zero_unix_s"]),
        speedup=float(first["speedup"]),
        session=len(firsts) + 1,
    )


def adopt(f: Flight) -> None:
    """Right after connect, before anything judges them: each vehicle's role from what it
    is doing. In the plan's own mode it is ours, holding where it is; on its failsafe the
    autopilot's; in another mode the pilot's; on the ground, down."""
    for m in f.members:
        s = m.link.state
        if s.on_ground and not s.armed:
            m.role = Role.DOWN
        elif (
            s.mode == PLAN_MODE.get(m.link.autopilot)
            and s.lat_deg is not None
            and s.lon_deg is not None
        ):
            m.link.setpoint = GlobalSetpoint(s.lat_deg, s.lon_deg, f.mission.survey_altitude_m)
            m.armed_by_us, m.commanded_mode = True, s.mode
            m.role = Role.PLAN
        else:
            m.role = authority(m.link.autopilot, s.mode)
            m.role_mode = s.mode if m.role is Role.FAILSAFE else ""
        log.warning("vehicle %d (%s, %s): %s", m.sysid, s.mode, _where(s), m.label)


def _in_plan(m: Member) -> bool:
    return m.role is Role.PLAN


def _where(s: VehicleState) -> str:
    return "on the ground" if s.on_ground else f"{s.rel_alt_m or 0.0:.0f} m up"


async def take_back(f: Flight) -> str:
    """With --take-back, each vehicle on its own failsafe back into the plan, and each on
    the ground flown again (in a job of sorties, after its swap: sorties.resume_grounded);
    then the survey needs one vehicle in it."""
    resumed = present(f.options.resume, "the --resume folder")
    vehicles = f.mission.vehicles
    sorties_job = vehicles.payload is not None or vehicles.battery is not None
    waiting = 0  # on the ground, for their swap
    grounded: list[Member] = []
    for m in f.members:
        if m.role is Role.PLAN:
            await actions.change_speed(m, f.mission.cruise_speed_mps)
        elif m.role is Role.FAILSAFE and resumed.take_back:
            was = m.role_mode
            await actions.hand_back(f, m)
            if _in_plan(m):  # not if the vehicle refused
                log.warning("vehicle %d: taken back into the plan (was %s)", m.sysid, was)
                await actions.change_speed(m, f.mission.cruise_speed_mps)
        elif m.role is Role.DOWN and resumed.take_back:
            if sorties_job:
                waiting += 1
                log.warning(
                    "vehicle %d: taken back on the ground: its swap, then a sortie", m.sysid
                )
                continue
            grounded.append(m)
    async with asyncio.TaskGroup() as tg:  # side by side: one take-off timeout for all
        for m in grounded:
            tg.create_task(_relaunch(f, m), name=f"vehicle[{m.sysid}].relaunch")
    if not waiting and not any(_in_plan(m) for m in f.members):
        homeward = [m for m in f.members if m.role is Role.FAILSAFE]
        if homeward and not resumed.take_back:
            # The operator may still say so: this session ends as refused, not finished.
            names = ", ".join(f"{m.sysid} ({m.role_mode})" for m in homeward)
            raise InputError(
                f"--resume {resumed.folder}: no vehicle to take back: on their own failsafe: "
                f"vehicles {names}; --take-back takes them back into the plan"
            )
        raise MissionFailedError("resume", "no vehicle to take back into the plan")
    return "taken back"


async def _relaunch(f: Flight, m: Member) -> None:
    """Once its pre-flight checks pass (just connected, its state is still coming in):
    half the take-off timeout for them, half for the climb."""
    try:
        await m.link.wait_for(
            lambda st: not phases.not_ready(f, st), timeout_s=f.mission.timeouts.takeoff_s / 2
        )
    except LinkTimeoutError:
        why = "; ".join(phases.not_ready(f, m.link.state))
        log.warning("vehicle %d: stays on the ground: %s", m.sysid, why)
        return
    await phases.relaunch(f, m)
    if _in_plan(m):
        log.warning("vehicle %d: taken back into the plan (was on the ground)", m.sysid)
        await actions.change_speed(m, f.mission.cruise_speed_mps)
