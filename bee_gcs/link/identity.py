"""Vehicle identity: (connection, sysid), its vehicle id, two sources claiming one
sysid, and (with signing on) the sources whose frames are dropped unheard.

Two connections (radios, networks) may each carry a sysid 1: they are two
vehicles. On one connection a sysid belongs to one source. A second source
claiming it is a conflict, the commonest swarm set-up mistake (every vehicle
flashed with sysid 1), and is reported, never merged:

- another address: an autopilot HEARTBEAT from a second address while the
  first was heard within `CONFLICT_WINDOW_S` (a vehicle that went quiet and
  came back from a new address, after a reboot, has moved, not doubled);
- one address, two sequence streams interleaved (two vehicles behind one
  serial radio or TCP link): a single stream's sequence numbers step forward
  (by one, or a little more over a lossy link); a second vehicle's run on
  their own, elsewhere in 0..255 (`SequenceWatch`). A reboot makes one jump,
  UDP reordering the odd late frame: neither is a conflict.
"""

from __future__ import annotations

import logging
from collections import Counter, deque
from collections.abc import Iterable
from dataclasses import dataclass, field

from bee_gcs.errors import SysidConflictError
from bee_gcs.model import CONNECTION_ID_STRIDE

log = logging.getLogger(__name__)

CONFLICT_WINDOW_S = 3.0  # mission seconds
SEQUENCE_WINDOW = 64
_NEAR = 32  # a step forward this small continues a stream; this far behind is a late frame
_CONFIRM = 3


def vehicle_ids(keys: Iterable[tuple[int, int]]) -> dict[tuple[int, int], int]:
    """Each (connection, sysid)'s vehicle id, the id the flight shows it by: its sysid,
    plus 1000 for each connection before its own (the mission's or `--connect`'s order)
    with a vehicle of that sysid. Two networks' sysid 1 are vehicles 1 and 1001 whichever
    is heard first; one connection per vehicle (as over TCP) keeps every id its sysid."""
    ranks: Counter[int] = Counter()
    ids = {}
    for connection, sysid in sorted(keys):
        ids[(connection, sysid)] = ranks[sysid] * CONNECTION_ID_STRIDE + sysid
        ranks[sysid] += 1
    return ids


@dataclass
class RejectedSource:
    """What one source sent that signing rejected: frames, the sysids they claimed."""

    frames: int = 0
    sysids: set[int] = field(default_factory=set)
    mavlink1: bool = False  # MAVLink 1 frames among them (which cannot be signed)


class SigningRejects:
    """Frames dropped because signing is on (unsigned, badly signed, replayed), per source.

    They decide nothing: no vehicle joins, moves or is doubled by them, and no
    protocol-version rule reads them. Counted here, and told once per source.
    """

    def __init__(self) -> None:
        self.sources: dict[str, RejectedSource] = {}  # by "URL ADDRESS"

    def drop(self, source: str, sysid: int, *, mavlink1: bool) -> None:
        entry = self.sources.get(source)
        if entry is None:
            entry = self.sources[source] = RejectedSource()
            log.warning(
                "signing is on: dropping unsigned, badly signed and replayed frames from %s "
                "(sysid %d%s), counted in metrics.json signing_rejected",
                source,
                sysid,
                ", MAVLink 1" if mavlink1 else "",
            )
        entry.frames += 1
        entry.sysids.add(sysid)
        entry.mavlink1 |= mavlink1

    def counts(self) -> dict[str, int]:
        return {source: entry.frames for source, entry in sorted(self.sources.items())}

    def describe(self) -> str:
        """Why a vehicle may not have been heard: sources whose frames were all dropped."""
        parts = []
        for source, entry in sorted(self.sources.items()):
            why = " (MAVLink 1 only? signing needs MAVLink 2)" if entry.mavlink1 else ""
            parts.append(
                f"{entry.frames} unsigned or badly signed frames from {source} "
                f"claiming sysid {', '.join(map(str, sorted(entry.sysids)))} dropped{why}"
            )
        return "; ".join(parts)


@dataclass(frozen=True)
class IdentityConflict:
    """A second source claiming a sysid already heard on the same connection."""

    vehicle_id: int
    sysid: int
    connection: str  # the transport's URL
    first: str  # the source the sysid was first heard from
    second: str  # the one that claims it too
    t_s: float

    def error(self) -> SysidConflictError:
        return SysidConflictError(self.sysid, self.connection, self.first, self.second)

    def __str__(self) -> str:
        return str(self.error())


class SequenceWatch:
    """One source's sequence numbers: the stream it follows, and frames from outside it.

    `step` places each frame: in the followed stream (a small step forward: its
    gap is returned), just behind it (a late frame), or far from it. Frames
    outside the followed stream are kept out of the vehicle's state. Three in
    a row outside it mean the stream jumped (a reboot, a long loss, a starved
    receiver): it is followed from the last of them. A second vehicle shows as
    a far stream whose frames follow each other (`_CONFIRM` of them) while the
    followed one goes on between them, or, close to it, as late frames right
    after followed ones making up a quarter of the last `SEQUENCE_WINDOW`.
    """

    def __init__(self) -> None:
        self._last: int | None = None
        self._misses = 0  # frames in a row outside the followed stream
        self._other: int | None = None  # the last seq of a far stream being watched
        self._other_frames = 0
        self._ours_since_other = 0
        self._late: deque[bool] = deque(maxlen=SEQUENCE_WINDOW)
        self._late_count = 0
        self.interleaved = False

    def step(self, seq: int) -> int | None:
        """Frames missing before this one in the followed stream, or None if not in it."""
        last = self._last
        if last is None:
            self._last = seq
            return 0
        ahead = (seq - last) % 256
        if 0 < ahead <= _NEAR:
            self._last = seq
            self._misses = 0
            self._ours_since_other += 1
            self._note_late(False)
            return ahead - 1
        late = ahead == 0 or ahead > 256 - _NEAR
        self._note_late(late and self._misses == 0)
        self._misses += 1
        if not late:
            self._far(seq)
        if self._misses >= _CONFIRM:
            self._last, self._misses, self._other = seq, 0, None
        return None

    def _note_late(self, late: bool) -> None:
        window = self._late
        if len(window) == window.maxlen and window[0]:
            self._late_count -= 1
        window.append(late)
        self._late_count += late
        if len(window) == window.maxlen and self._late_count * 4 >= len(window):
            self.interleaved = True

    def _far(self, seq: int) -> None:
        other = self._other
        if other is not None and 0 < (seq - other) % 256 <= _NEAR:
            self._other_frames += 1
        else:
            self._other_frames, self._ours_since_other = 1, 0
        self._other = seq
        if self._other_frames >= _CONFIRM and self._ours_since_other >= _CONFIRM:
            self.interleaved = True
