"""The flight's journal (journal.jsonl): what `fly --resume` needs after fly itself died.

Append-only JSON lines, one event a line, each with its sequence number (`seq`,
from 1, across sessions), the mission clock (`t_s`) and its kind (`event`).
Each line is handed to the kernel as it is written, so a kill -9 loses at most
the line being written; the fsync that also survives the machine's own crash
runs in a worker thread, never on the event loop. Reading tolerates that torn
last line (counted, skipped); any other line that is not an event is one clear
error naming the file and line.

Events: `flight` (the mission's path and SHA-256, seed, speedup, when the
mission clock read 0, the session), `vehicles` (ids in the flight's order),
`phase`, `role`, `hotspot` (a row the flight added: a detection or the
operator's), `removed` (a row the operator took away), `covered` (a hotspot:
its row, cell, vehicle, time, step, closest point), `drop` (a sensor
released), `sortie` (a vehicle's sortie and sensors left), `end` (the flight's
status and reason). Rows are named by their cell, not their number, since the
operator's removals renumber them (`row_key`). `journaling.follow` writes them
from the flight's state every 0.1 mission seconds; `rebuild` puts the coverage
back from them, `sorties_of` and `drops_of` the sorties, and `Resumed` is what
`fly --resume` reads of them. Knows no other flight module.
"""

from __future__ import annotations

import hashlib
import json
import os
import time
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

import numpy as np

from bee_gcs import coverage as cov
from bee_gcs.drops import Drop
from bee_gcs.errors import InputError
from bee_gcs.model import MissionClock

JOURNAL_FILE = "journal.jsonl"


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


class JournalWriter:
    """Appends events, each flushed to the kernel as written; `sync` makes them durable.
    Numbering goes on from an earlier session's."""

    def __init__(self, path: Path, *, next_seq: int = 1) -> None:
        self.path = path
        self._file: IO[str] = path.open("a", encoding="utf-8")
        self._seq = next_seq - 1
        self._synced = self._seq

    def write(self, event: str, t_s: float, **data: Any) -> None:
        self._seq += 1
        line = json.dumps({"seq": self._seq, "t_s": round(t_s, 3), "event": event, **data})
        self._file.write(line + "\n")
        self._file.flush()

    @property
    def unsynced(self) -> bool:
        return self._seq != self._synced

    def sync(self) -> None:
        """fsync what was written (it blocks: from a worker thread during a flight)."""
        seq = self._seq
        os.fsync(self._file.fileno())
        self._synced = seq

    def close(self) -> None:
        if not self._file.closed:
            self.sync()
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


def row_key(x: float, y: float) -> tuple[float, float]:
    """A row's name in the journal: its cell, as written."""
    return round(float(x), 3), round(float(y), 3)


def _row_of(state: cov.CoverageState, x: float, y: float) -> int:
    """The row at cell (x, y), or -1."""
    if state.n_hotspots == 0:
        return -1
    keys = np.round(state.hotspots_xy, 3)
    hits = np.flatnonzero(np.all(keys == np.asarray(row_key(x, y)), axis=1))
    return int(hits[0]) if hits.size else -1


def rebuild(state: cov.CoverageState, events: Iterable[Event]) -> cov.CoverageState:
    """`state` with the rows the journal added or removed and the hotspots it has covered
    (each once): what resuming plans on. A detection is attributed again as it was found;
    the misses a search had counted are not journalled, so a resumed search looks again."""
    for e in events:
        d = e.data
        if e.event == "hotspot" and _row_of(state, d["x"], d["y"]) < 0:
            state = (
                cov.with_detection(state, d["x"], d["y"])
                if d.get("detected")
                else cov.with_hotspot(state, d["x"], d["y"], float(d.get("weight", 1.0)))
            )
        elif e.event == "removed" and (row := _row_of(state, d["x"], d["y"])) >= 0:
            state = cov.without_hotspot(state, row)
        elif e.event == "covered":
            row = _row_of(state, d["x"], d["y"]) if "x" in d else int(d["row"])
            if 0 <= row < state.n_hotspots and not state.covered[row]:
                state = _covered(state, row, e)
    return state


def _covered(state: cov.CoverageState, row: int, e: Event) -> cov.CoverageState:
    """The row covered as the event says: coverage's own `with_release` (a drop point, or
    the pass's closest point, when the event has it)."""
    d = e.data
    xy = np.array([d["cx"], d["cy"]], dtype=np.float64) if "cx" in d else state.closest_xy[row]
    return cov.with_release(
        state, row, vehicle=int(d["index"]), xy=xy, t_s=e.t_s, step=int(d["step"])
    )


def sorties_of(events: Iterable[Event]) -> dict[int, tuple[int, int]]:
    """Each vehicle's last journalled (sortie, sensors left), by sysid."""
    return {
        int(e.data["sysid"]): (int(e.data["sortie"]), int(e.data["sensors_left"]))
        for e in events
        if e.event == "sortie"
    }


def drops_of(events: Iterable[Event], index_of: dict[int, int]) -> list[Drop]:
    """The releases journalled, their vehicles by this flight's index (`index_of[sysid]`)."""
    return [
        Drop(
            index_of[int(e.data["sysid"])],
            int(e.data["sortie"]),
            int(e.data["hotspot"]),
            float(e.data["x"]),
            float(e.data["y"]),
            e.t_s,
        )
        for e in events
        if e.event == "drop" and int(e.data["sysid"]) in index_of
    ]


@dataclass(frozen=True)
class Resumed:
    """What the journal of the flight being resumed holds."""

    folder: Path
    journal: JournalRead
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
