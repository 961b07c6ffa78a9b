"""The flight's journal (journal.jsonl): what `fly --resume` needs after fly itself died.

Append-only JSON lines, one event a line, each with its sequence number (`seq`,
from 1, across sessions), the mission clock (`t_s`) and its kind (`event`);
every line is fsynced before the next, so a kill -9 loses at most the line
being written. Reading tolerates that torn last line (counted, skipped); any
other line that is not an event is one clear error naming the file and line.

Events: `flight` (the mission's path and SHA-256, seed, speedup, when the
mission clock read 0, the session), `vehicles` (ids in the flight's order),
`phase`, `role`, `covered` (a hotspot: its row, cell, vehicle, time, step),
`end` (the flight's status and reason). `follow` writes them from the flight's
state every 0.1 mission seconds; `rebuild` puts the coverage back from them.
"""

from __future__ import annotations

import asyncio
import hashlib
import json
import os
from collections.abc import Iterable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import IO, Any

import numpy as np

from bee_gcs import coverage as cov
from bee_gcs.errors import InputError
from bee_gcs.flight.context import Flight
from bee_gcs.flight.failsafes import label

JOURNAL_FILE = "journal.jsonl"
_FOLLOW_S = 0.1  # mission seconds between looks at the flight's state


class JournalError(InputError):
    """A journal that cannot be read: `FILE:LINE: journal: what is wrong`."""


@dataclass(frozen=True)
class Event:
    seq: int
    t_s: float
    event: str
    data: dict[str, Any]


@dataclass(frozen=True)
class JournalRead:
    events: tuple[Event, ...]
    torn: int  # the last line, cut short by a kill: skipped

    def of(self, kind: str) -> list[Event]:
        return [e for e in self.events if e.event == kind]

    @property
    def finished(self) -> bool:
        """The flight got to its end (phase done), or ended by an abort or a failure."""
        return any(e.event == "end" for e in self.events)


def mission_sha256(path: Path) -> str | None:
    """The mission file's content hash: --resume refuses another mission."""
    return hashlib.sha256(path.read_bytes()).hexdigest() if path.is_file() else None


def begin(journal: JournalWriter, f: Flight, *, zero_unix_s: float, session: int) -> None:
    """The first event of a session: which mission, how its clock runs."""
    path = Path(f.mission.path)
    journal.write(
        "flight",
        f.clock.now_s(),
        mission=str(path.resolve()),
        mission_sha256=mission_sha256(path),
        seed=f.mission.seed,
        speedup=f.clock.speedup,
        zero_unix_s=round(zero_unix_s, 6),
        session=session,
    )


def end(journal: JournalWriter, f: Flight) -> None:
    """The flight ended by itself (whatever its status): nothing is left to resume."""
    journal.write("end", f.clock.now_s(), status=f.status, reason=f.reason)


class JournalWriter:
    """Appends events, fsynced one by one; numbering goes on from an earlier session's."""

    def __init__(self, path: Path, *, next_seq: int = 1) -> None:
        self.path = path
        self._file: IO[str] = path.open("a", encoding="utf-8")
        self._seq = next_seq - 1

    def write(self, event: str, t_s: float, **data: Any) -> None:
        self._seq += 1
        line = json.dumps({"seq": self._seq, "t_s": round(t_s, 3), "event": event, **data})
        self._file.write(line + "\n")
        self._file.flush()
        os.fsync(self._file.fileno())

    def close(self) -> None:
        self._file.close()

    def __enter__(self) -> JournalWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def read(path: Path) -> JournalRead:
    """Every event of the journal at `path`; JournalError on a bad line but the last."""
    try:
        text = path.read_text(encoding="utf-8", errors="replace")
    except OSError as exc:
        raise JournalError(f"{path}: journal: cannot read it ({exc.strerror})") from exc
    lines = text.split("\n")
    written = [number for number, line in enumerate(lines, start=1) if line.strip()]
    last = written[-1] if written else 0
    events: list[Event] = []
    torn = 0
    for number, line in enumerate(lines, start=1):
        if not line.strip():
            continue
        event = _event(line)
        if event is None or (events and event.seq <= events[-1].seq):
            if number == last:
                torn += 1  # written in part when fly died
                continue
            raise JournalError(
                f"{path}:{number}: journal: not an event in order (got {line[:60]!r})"
            )
        events.append(event)
    return JournalRead(tuple(events), torn)


def _event(line: str) -> Event | None:
    try:
        doc = json.loads(line)
    except json.JSONDecodeError:
        return None
    if not isinstance(doc, dict):
        return None
    seq, t_s, kind = doc.pop("seq", None), doc.pop("t_s", None), doc.pop("event", None)
    if not (isinstance(seq, int) and isinstance(t_s, int | float) and isinstance(kind, str)):
        return None
    return Event(seq, float(t_s), kind, doc)


def rebuild(state: cov.CoverageState, events: Iterable[Event]) -> cov.CoverageState:
    """`state` with the hotspots the journal has covered (each once): what resuming plans on."""
    covered, by = state.covered.copy(), state.covered_by.copy()
    step, t_s = state.covered_step.copy(), state.covered_t_s.copy()
    for e in events:
        if e.event != "covered":
            continue
        row = int(e.data["row"])
        if 0 <= row < state.n_hotspots and not covered[row]:
            covered[row], by[row], step[row], t_s[row] = (
                True,
                int(e.data["index"]),
                int(e.data["step"]),
                e.t_s,
            )
    return replace(state, covered=covered, covered_by=by, covered_step=step, covered_t_s=t_s)


@dataclass
class _Seen:
    """What the journal holds already."""

    phase: str = ""
    vehicles: tuple[int, ...] = ()
    roles: dict[int, str] = field(default_factory=dict)
    covered: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.bool_))


async def follow(f: Flight, journal: JournalWriter) -> None:
    """Journal what changed in the flight, once every 0.1 mission seconds, until cancelled."""
    seen = _Seen(covered=f.coverage.covered.copy())
    try:
        while True:
            note(f, journal, seen)
            await asyncio.sleep(f.clock.wall_s(_FOLLOW_S))
    finally:
        note(f, journal, seen)  # the last changes, before the flight's end is written


def note(f: Flight, journal: JournalWriter, seen: _Seen) -> None:
    """Journal the differences between the flight and `seen`, and update `seen`."""
    now_s = f.clock.now_s()
    if f.phase != seen.phase:
        journal.write("phase", now_s, phase=f.phase)
        seen.phase = f.phase
    vehicles = tuple(m.sysid for m in f.members)
    if vehicles != seen.vehicles:
        journal.write("vehicles", now_s, ids=list(vehicles))
        seen.vehicles = vehicles
    for m in f.members:
        role = label(m.role, m.role_mode)
        if seen.roles.get(m.sysid) != role:
            journal.write("role", now_s, sysid=m.sysid, role=role)
            seen.roles[m.sysid] = role
    c = f.coverage
    before = np.zeros(c.n_hotspots, dtype=np.bool_)  # a search adds rows as it detects
    n = min(c.n_hotspots, seen.covered.shape[0])
    before[:n] = seen.covered[:n]
    for row in np.flatnonzero(c.covered & ~before).tolist():
        x, y = (float(v) for v in c.hotspots_xy[row])
        index = int(c.covered_by[row])
        journal.write(
            "covered",
            float(c.covered_t_s[row]),
            row=row,
            x=round(x, 3),
            y=round(y, 3),
            index=index,
            sysid=f.members[index].sysid if 0 <= index < len(f.members) else None,
            step=int(c.covered_step[row]),
        )
    seen.covered = c.covered.copy()
