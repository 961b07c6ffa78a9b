"""`fly --resume FLIGHT_DIR [--take-back]`: finish a flight whose `fly` died.

The journal (journal.py) says which mission was flown, how its clock ran and
what was covered; the resumed flight goes on in the same folder, on the same
mission clock, with those hotspots covered, so none is placed twice. Once
connected, each vehicle in the air is judged by the authority rules: one in
the plan's own mode (GUIDED, OFFBOARD: nothing else has flown it since) is
ours again; one on its own failsafe (RTL, LAND: its GCS-loss failsafe found us
gone) is the autopilot's unless the operator said `--take-back`; one a pilot
flies is the pilot's. A vehicle on the ground stays there.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from pathlib import Path

from bee_gcs.errors import InputError, MissionFailedError
from bee_gcs.flight import actions, journal
from bee_gcs.flight.context import Flight
from bee_gcs.flight.failsafes import AUTOPILOT_MODES, Role, authority, label
from bee_gcs.link.vehicle import PLAN_MODE
from bee_gcs.mission import Mission
from bee_gcs.model import MissionClock

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Resumed:
    """What the journal of the flight being resumed holds."""

    folder: Path
    journal: journal.JournalRead
    take_back: bool
    zero_unix_s: float  # when the first session's mission clock read 0
    speedup: float
    session: int  # this one's number

    @property
    def next_seq(self) -> int:
        return self.journal.events[-1].seq + 1

    def clock(self) -> MissionClock:
        """The first session's mission clock, going on (the time fly was dead included)."""
        since_zero_s = time.time() - self.zero_unix_s
        return MissionClock(speedup=self.speedup, start_monotonic_s=time.monotonic() - since_zero_s)


def mission_of(folder: Path) -> Path:
    """The mission file the flight in `folder` was flown with (its journal says)."""
    path = folder / journal.JOURNAL_FILE
    if not path.is_file():
        raise InputError(f"--resume {folder}: no {journal.JOURNAL_FILE} there: not a flight of fly")
    firsts = journal.read(path).of("flight")
    if not firsts:
        raise InputError(f"{path}: journal: no flight event: nothing to resume")
    return Path(str(firsts[0].data.get("mission")))


def resumable(folder: Path, mission: Mission, *, take_back: bool) -> Resumed:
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
    return Resumed(
        folder=folder,
        journal=read,
        take_back=take_back,
        zero_unix_s=float(first["zero_unix_s"]),
        speedup=float(first["speedup"]),
        session=len(firsts) + 1,
    )


async def take_back(f: Flight) -> str:
    """Each vehicle in the air: ours again, or left to whoever flies it (module doc)."""
    resumed = f.options.resume
    assert resumed is not None
    for m in f.members:
        s = m.link.state
        if s.on_ground and not s.armed:
            m.role = Role.DOWN
            log.info("vehicle %d: on the ground: stays there", m.sysid)
            continue
        ours = s.mode == PLAN_MODE.get(m.link.autopilot)
        failsafe = s.mode in AUTOPILOT_MODES.get(m.link.autopilot, frozenset())
        if ours or (failsafe and resumed.take_back):
            was = s.mode
            await actions.hand_back(f, m)
            if m.role is Role.PLAN:
                log.warning("vehicle %d: taken back into the plan (was %s)", m.sysid, was)
                await actions.change_speed(m, f.mission.cruise_speed_mps)
            continue
        m.role = authority(m.link.autopilot, s.mode)
        m.role_mode = s.mode if m.role is Role.FAILSAFE else ""
        why = " (--take-back would take it)" if failsafe else ""
        log.warning("vehicle %d: %s: left to it%s", m.sysid, label(m.role, m.role_mode), why)
    if not any(m.role is Role.PLAN for m in f.members):
        raise MissionFailedError("resume", "no vehicle to take back into the plan")
    return "taken back"
