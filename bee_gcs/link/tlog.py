"""Telemetry logs in the standard .tlog format (MAVProxy, QGroundControl, pymavlink).

Each record is an 8-byte big-endian count of microseconds since the Unix epoch
followed by one raw MAVLink frame. `TlogWriter` appends records; `TlogReader`
streams them back, checking every frame's CRC and skipping (and counting)
whatever is not a record: truncated tails, garbage, corrupt frames.
"""

from __future__ import annotations

import binascii
import re
import struct
import time
from collections.abc import Callable, Collection, Iterator
from pathlib import Path
from types import TracebackType
from typing import Any, BinaryIO, NamedTuple

from bee_gcs.link import codec

_TIMESTAMP = struct.Struct(">Q")


def connection_tlog_path(path: Path, connection: int) -> Path:
    """Where `fly` logs connection `connection` (from 0) of a flight logged at `path`: the
    first in `path` itself, each other in its own file, e.g. flight.conn1.tlog."""
    return path if connection == 0 else path.with_name(f"{path.stem}.conn{connection}{path.suffix}")


def connection_of(path: Path) -> int:
    """The connection a tlog holds, by its name (`connection_tlog_path`): 0 unless .connN."""
    stem = path.stem
    head, dot, tail = stem.rpartition(".conn")
    return int(tail) if dot and head and tail.isdigit() else 0


class TlogWriter:
    """Appends frames to a .tlog; flushes to the OS at least every `flush_interval_s`."""

    def __init__(self, path: Path, *, flush_interval_s: float = 1.0) -> None:
        self.path = path
        self._flush_interval_s = flush_interval_s
        path.parent.mkdir(parents=True, exist_ok=True)
        self._file: BinaryIO = path.open("ab")
        self._last_flush = time.monotonic()
        self.records = 0

    def write(self, frame: bytes, *, t_unix_s: float | None = None) -> None:
        t = time.time() if t_unix_s is None else t_unix_s
        self._file.write(_TIMESTAMP.pack(int(t * 1e6)) + frame)
        self.records += 1
        now = time.monotonic()
        if now - self._last_flush >= self._flush_interval_s:
            self.flush()

    def flush(self) -> None:
        self._file.flush()
        self._last_flush = time.monotonic()

    def close(self) -> None:
        if not self._file.closed:
            self._file.flush()
            self._file.close()

    def __enter__(self) -> TlogWriter:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()


# -- reading -------------------------------------------------------------------------------

_MAGIC_V2 = 0xFD
_MAGIC_V1 = 0xFE
_MAGIC = re.compile(b"[\xfd\xfe]")
_TS = 8  # timestamp bytes before each frame
_V2_HEADER = 10  # magic, len, incompat, compat, seq, sysid, compid, msgid (3)
_V1_HEADER = 6  # magic, len, seq, sysid, compid, msgid
_SIGNATURE = 13
_MAX_RECORD = _TS + _V2_HEADER + 255 + 2 + _SIGNATURE
_MIN_RECORD = _TS + _V1_HEADER + 2
# binascii.crc_hqx over bit-reversed bytes computes the MAVLink CRC bit-reversed
# (codec.BIT_REVERSED says why); reversing the stored CRC's bytes compares them.
_REVERSED = codec.BIT_REVERSED


def _reversed_crc_extras() -> dict[int, bytes]:
    return {msgid: bytes([_REVERSED[extra]]) for msgid, extra in codec.crc_extras().items()}


_CRC_EXTRAS = _reversed_crc_extras()


class TlogFrame(NamedTuple):
    """One valid frame of a log: when it was logged, who sent it, and its bytes."""

    t_unix_s: float
    sysid: int
    compid: int
    msgid: int
    payload: bytes  # as on the wire (MAVLink 2 may have trimmed trailing zeros)
    frame: bytes  # the whole frame, as received


class TlogReader:
    """Streams the valid frames of a .tlog; memory stays at one chunk whatever the file size.

    A frame is valid when its structure holds and its CRC (with the dialect's
    CRC_EXTRA) matches. Anything else is skipped up to the next magic byte that
    starts a valid frame, and counted: each skipped run is one bad record.
    Frames of message ids the dialect does not know are stepped over by their
    length (they cannot be checked) and counted as `unknown_messages`. A record
    whose timestamp goes backwards keeps the latest time seen so far, and is
    counted in `timestamps_backwards`. Only frames whose msgid is in `wanted`
    (all, if None) are yielded; the counters cover every record.
    """

    def __init__(
        self,
        path: Path,
        *,
        wanted: Collection[int] | None = None,
        chunk_bytes: int = 1 << 20,
    ) -> None:
        self.path = path
        self._wanted = None if wanted is None else frozenset(wanted)
        self._chunk_bytes = max(chunk_bytes, _MAX_RECORD)
        self.records = 0  # valid frames, yielded or not
        self.bad_records = 0
        self.bad_bytes = 0
        self.unknown_messages = 0
        self.timestamps_backwards = 0
        self.bytes_read = 0

    def __iter__(self) -> Iterator[TlogFrame]:
        with self.path.open("rb") as file:
            yield from self._scan(file)

    def _scan(self, file: BinaryIO) -> Iterator[TlogFrame]:
        # One hot loop with local names only: it runs once per record of the file.
        wanted = self._wanted
        extras = _CRC_EXTRAS
        crc = binascii.crc_hqx
        search = _MAGIC.search
        timestamp = _TIMESTAMP.unpack_from
        chunk_bytes = self._chunk_bytes
        buf = b""
        rview = memoryview(b"")
        base = 0  # file offset of buf[0]
        pos = 0
        eof = False
        synced = True  # after garbage, only a CRC-checked frame resynchronises
        bad_from = -1  # file offset where the current run of bad bytes began
        last_us = 0
        records = unknown = backwards = 0
        try:
            while True:
                n = len(buf)
                if n - pos < _MAX_RECORD and not eof:
                    chunk = file.read(chunk_bytes)
                    self.bytes_read += len(chunk)
                    eof = not chunk
                    base += pos
                    buf = buf[pos:] + chunk
                    rview = memoryview(buf.translate(_REVERSED))
                    pos = 0
                    continue
                if n - pos < _MIN_RECORD:
                    break
                start = pos + _TS
                magic = buf[start]
                end = -1
                if magic == _MAGIC_V2:
                    incompat = buf[start + 2]
                    header = _V2_HEADER
                    crc_at = start + _V2_HEADER + buf[start + 1]
                    msgid = buf[start + 7] | buf[start + 8] << 8 | buf[start + 9] << 16
                    if incompat == 0:
                        end = crc_at + 2
                    elif incompat == 1:
                        end = crc_at + 2 + _SIGNATURE
                    # (no other incompatibility flag exists: leave end = -1)
                elif magic == _MAGIC_V1:
                    header = _V1_HEADER
                    crc_at = start + _V1_HEADER + buf[start + 1]
                    end = crc_at + 2
                    msgid = buf[start + 5]
                extra = None
                if 0 < end <= n:
                    extra = extras.get(msgid)
                    if extra is None:
                        ok = synced
                    else:
                        ok = crc(extra, crc(rview[start + 1 : crc_at], 0xFFFF)) == (
                            rview[crc_at] << 8 | rview[crc_at + 1]
                        )
                else:
                    ok = False
                if not ok:
                    if bad_from < 0:
                        bad_from = base + pos
                    synced = False
                    found = search(buf, start + 1)
                    if found is not None:
                        pos = found.start() - _TS
                    elif eof:
                        pos = n
                        break
                    else:
                        pos = max(pos + 1, n - _TS)  # a frame may start in the next chunk
                    continue
                if bad_from >= 0:
                    self.bad_records += 1
                    self.bad_bytes += base + pos - bad_from
                    bad_from = -1
                synced = True
                if extra is None:
                    unknown += 1
                    pos = end
                    continue
                records += 1
                t_us = timestamp(buf, pos)[0]
                pos = end
                if t_us < last_us:
                    backwards += 1
                    t_us = last_us
                else:
                    last_us = t_us
                if wanted is None or msgid in wanted:
                    sysid_at = start + (5 if header == _V2_HEADER else 3)
                    yield TlogFrame(
                        t_us * 1e-6,
                        buf[sysid_at],
                        buf[sysid_at + 1],
                        msgid,
                        buf[start + header : crc_at],
                        buf[start:end],
                    )
            tail = len(buf) - pos
            if bad_from >= 0 or tail > 0:
                self.bad_records += 1
                self.bad_bytes += base + len(buf) - (bad_from if bad_from >= 0 else base + pos)
        finally:
            self.records += records
            self.unknown_messages += unknown
            self.timestamps_backwards += backwards


def decoder(name: str) -> Callable[[bytes], tuple[Any, ...]]:
    """A struct unpacker for one message type's payload (zero-padding trimmed payloads)."""
    return codec.payload_decoder(name)  # the one the live link's fast decode uses too


# A STATUSTEXT the GCS logs as the first record of a flight: the instant its mission clock
# started and how much faster than wall time that clock runs (SITL speedup).
CLOCK_MARKER = "bee-gcs clock speedup="


def clock_marker(speedup: float) -> str:
    """The text of the mission-clock STATUSTEXT (`fly` writes it; `replay` reads it)."""
    return f"{CLOCK_MARKER}{speedup:g}"


def clock_marker_frame(*, gcs_sysid: int, speedup: float) -> bytes:
    """The whole mission-clock STATUSTEXT frame, sent by the GCS's sysid, ready to log.

    `fly` writes it as the first record, timestamped with the wall time at which its
    mission clock read 0: `tlog.write(clock_marker_frame(...), t_unix_s=...)`.
    """
    return codec.Codec(sysid=gcs_sysid).statustext(text=clock_marker(speedup))


# A STATUSTEXT the GCS logs when a search's survey ends by itself: why (runs[].stop_reason),
# so that a replay of the log says what fly decided rather than guessing at a threshold.
SURVEY_END = "bee-gcs survey end: "


def survey_end_frame(*, gcs_sysid: int, stop_reason: str) -> bytes:
    """The STATUSTEXT frame `fly` logs when a searching survey ends (`replay` reads it)."""
    return codec.Codec(sysid=gcs_sysid).statustext(text=f"{SURVEY_END}{stop_reason}")


def parse_survey_end(text: str) -> str | None:
    """The stop_reason of a survey-end STATUSTEXT, None if `text` is not one."""
    return text[len(SURVEY_END) :] if text.startswith(SURVEY_END) else None


SESSION_MARKER = "bee-gcs resumed session="


def session_marker_frame(*, gcs_sysid: int, session: int) -> bytes:
    """The STATUSTEXT `fly --resume` logs where its session starts in the same tlog."""
    return codec.Codec(sysid=gcs_sysid).statustext(text=f"{SESSION_MARKER}{session}")


def parse_clock_marker(text: str) -> float | None:
    """The speedup of a mission-clock STATUSTEXT, None if `text` is not one."""
    if not text.startswith(CLOCK_MARKER):
        return None
    try:
        speedup = float(text[len(CLOCK_MARKER) :])
    except ValueError:
        return None
    return speedup if speedup > 0 else None
