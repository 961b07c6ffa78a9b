"""The files of one replay (.tlog, .bin, .ulg), merged on their common clock into one stream.

A tlog's records carry Unix time; an onboard log's are put on Unix time by its
GPS clock (link.onboard). So several files of one flight merge by time into the
frames of one flight: the ground's view and each vehicle's own, a vehicle being
its sysid in all of them (docs/REPLAY.md). Each file's damage is counted apart
and told with its name; the per-vehicle position counts by kind of file say
which source each track came from.
"""

from __future__ import annotations

import heapq
from collections import Counter
from collections.abc import Iterator, Sequence
from pathlib import Path

from bee_gcs.errors import LogError
from bee_gcs.link import codec
from bee_gcs.link.onboard import ONBOARD_SUFFIXES, OnboardLogError, OnboardReader
from bee_gcs.link.tlog import TlogFrame, TlogReader, connection_of

_POSITION = codec.message_id("GLOBAL_POSITION_INT")
# A vehicle of the N-th connection's tlog is sysid + N x 1000, as fly numbers the vehicles
# of later connections (link.identity.vehicle_ids): sysid 1 on two networks is two vehicles.
NETWORK_ID_STEP = 1000

Reader = TlogReader | OnboardReader


def kind_of(path: Path) -> str:
    """'tlog', 'bin' or 'ulg': what a file is read as (by its suffix; anything else: tlog)."""
    suffix = path.suffix.lower()
    return suffix[1:] if suffix in ONBOARD_SUFFIXES else "tlog"


def with_connections(paths: Sequence[Path]) -> tuple[Path, ...]:
    """`paths` and, after each flight tlog, its other connections' tlogs not already given
    (fly writes flight.conn1.tlog and on beside flight.tlog: link.tlog.connection_tlog_path)."""
    given = set(paths)
    out: list[Path] = []
    for p in paths:
        out.append(p)
        if kind_of(p) == "tlog" and connection_of(p) == 0:
            siblings = sorted(p.parent.glob(f"{p.stem}.conn*{p.suffix}"), key=connection_of)
            out.extend(s for s in siblings if connection_of(s) > 0 and s not in given)
    return tuple(out)


class LogSources:
    """Every file's frames, merged by time; counters summed over the files."""

    def __init__(self, paths: Sequence[Path], wanted: Sequence[int] | None, gcs_sysid: int) -> None:
        self.paths = tuple(paths)
        self._gcs_sysid = gcs_sysid
        self.readers: list[Reader] = [
            OnboardReader(p) if kind_of(p) != "tlog" else TlogReader(p, wanted=wanted)
            for p in self.paths
        ]
        self.track_sources: dict[int, Counter[str]] = {}  # sysid: positions by kind of file

    def __iter__(self) -> Iterator[TlogFrame]:
        streams = [self._counted(p, r) for p, r in zip(self.paths, self.readers, strict=True)]
        if len(streams) == 1:
            return streams[0]
        return heapq.merge(*streams, key=lambda fr: fr.t_unix_s)

    def _counted(self, path: Path, reader: Reader) -> Iterator[TlogFrame]:
        kind = kind_of(path)
        tracks = self.track_sources
        step = NETWORK_ID_STEP * (connection_of(path) if kind == "tlog" else 0)
        gcs = self._gcs_sysid
        try:
            for frame in reader:
                fr = frame
                if step and fr.sysid != gcs:
                    fr = fr._replace(sysid=fr.sysid + step)
                if fr.msgid == _POSITION:
                    tracks.setdefault(fr.sysid, Counter())[kind] += 1
                yield fr
        except OnboardLogError as exc:
            raise LogError(str(path), f"cannot read as a .{kind} log: {exc}") from exc
        except OSError as exc:
            raise LogError(str(path), f"cannot read: {exc.strerror or exc}") from exc

    def total(self, counter: str) -> int:
        return sum(int(getattr(r, counter)) for r in self.readers)

    def track_source(self, sysid: int) -> str:
        """Where a vehicle's positions came from: e.g. 'tlog 812 + bin 9120'."""
        counts = self.track_sources.get(sysid, Counter())
        return " + ".join(f"{k} {n}" for k, n in sorted(counts.items())) or "none"
