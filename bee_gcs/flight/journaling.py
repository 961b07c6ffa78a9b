"""The flight's state into its journal (journal.py): a session's first event, each change, its end.

`follow` looks at the flight every 0.1 mission seconds and writes what changed
(phase, vehicles, roles, rows added or removed, hotspots covered, drops and
sorties); `begin` and `end` frame a session.
"""

from __future__ import annotations

import asyncio
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from bee_gcs.flight.context import Flight
from bee_gcs.flight.failsafes import label
from bee_gcs.flight.journal import JournalWriter, mission_sha256, row_key

_FOLLOW_S = 0.1  # mission seconds between looks at the flight's state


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


@dataclass
class _Seen:
    """What the journal holds already."""

    phase: str = ""
    vehicles: tuple[int, ...] = ()
    roles: dict[int, str] = field(default_factory=dict)
    rows: set[tuple[float, float]] = field(default_factory=set)
    covered: set[tuple[float, float]] = field(default_factory=set)
    drops: int | None = None  # None until the sorties start (a resumed one's: restored)
    sorties: dict[int, tuple[int, int]] = field(default_factory=dict)

    @classmethod
    def of(cls, f: Flight) -> _Seen:
        """The flight as it starts (a resumed one: as the journal left it)."""
        c = f.coverage
        keys = [row_key(x, y) for x, y in c.hotspots_xy.tolist()]
        return cls(
            rows=set(keys), covered={k for k, done in zip(keys, c.covered, strict=True) if done}
        )


async def follow(f: Flight, journal: JournalWriter) -> None:
    """Journal what changed in the flight, once every 0.1 mission seconds, until cancelled."""
    seen = _Seen.of(f)
    try:
        while True:
            note(f, journal, seen)
            if journal.unsynced:
                await asyncio.to_thread(journal.sync)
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
    _note_rows(f, journal, seen, now_s)
    _note_sorties(f, journal, seen, now_s)


def _note_rows(f: Flight, journal: JournalWriter, seen: _Seen, now_s: float) -> None:
    c = f.coverage
    keys = [row_key(x, y) for x, y in c.hotspots_xy.tolist()]
    detected = (
        np.zeros(c.n_hotspots, dtype=np.bool_) if c.search is None else c.search.row_detection
    )
    for row, key in enumerate(keys):
        if key not in seen.rows:
            journal.write(
                "hotspot",
                now_s,
                x=key[0],
                y=key[1],
                weight=float(c.weights[row]),
                detected=bool(detected[row]),
            )
    for key in sorted(seen.rows - set(keys)):
        journal.write("removed", now_s, x=key[0], y=key[1])
    seen.rows = set(keys)
    for row in np.flatnonzero(c.covered).tolist():
        if keys[row] in seen.covered:
            continue
        index = int(c.covered_by[row])
        cx, cy = (float(v) for v in c.closest_xy[row])
        closest = {"cx": round(cx, 3), "cy": round(cy, 3)} if np.isfinite([cx, cy]).all() else {}
        journal.write(
            "covered",
            float(c.covered_t_s[row]),
            row=row,
            x=keys[row][0],
            y=keys[row][1],
            index=index,
            sysid=f.members[index].sysid if 0 <= index < len(f.members) else None,
            step=int(c.covered_step[row]),
            **closest,
        )
        seen.covered.add(keys[row])


def _note_sorties(f: Flight, journal: JournalWriter, seen: _Seen, now_s: float) -> None:
    s = f.sorties
    if s is None:
        return
    if seen.drops is None:
        seen.drops = s.restored_drops
    for drop in s.drops[seen.drops :]:
        sysid = f.members[drop.vehicle].sysid
        journal.write(
            "drop",
            drop.t_s,
            sysid=sysid,
            sortie=drop.sortie,
            hotspot=drop.hotspot,
            x=round(drop.x, 3),
            y=round(drop.y, 3),
        )
    seen.drops = len(s.drops)
    for m in f.members:
        if m.index >= s.sortie.shape[0]:
            continue
        now = (int(s.sortie[m.index]), int(s.sensors_left[m.index]))
        if seen.sorties.get(m.sysid) != now:
            journal.write("sortie", now_s, sysid=m.sysid, sortie=now[0], sensors_left=now[1])
            seen.sorties[m.sysid] = now
