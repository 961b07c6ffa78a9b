"""ArduPilot's onboard log (DataFlash .bin) as the facts replay needs, read by pymavlink.

pymavlink's `DFReader_binary` parses the file (FMT records define the others) and
puts every record on the log's GPS clock (GPS.GWk/GMS against TimeUS, leap
seconds included), so `_timestamp` is Unix time like a tlog's. Read here: PARM
SYSID_THISMAV (MAV_SYSID from ArduPilot 4.7: who the vehicle is), POS (positions;
GPS while no POS has come), MODE (ModeNum is the HEARTBEAT custom_mode), EV 10/11
and ARM (arming) and BAT (RemPct). DFReader skips damaged bytes and stops at a
truncated record; what it skipped and what was left unread are counted here, never
raised.
"""

from __future__ import annotations

import contextlib
import io
import os
import struct
import sys
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any, NamedTuple

from pymavlink import DFReader

_TYPES = ["PARM", "GPS", "POS", "MODE", "EV", "ARM", "BAT"]
_EV_ARMED, _EV_DISARMED = 10, 11  # AP_Logger LogEvent ARMED, DISARMED
_GPS_3D_FIX = 3
_SYSID_PARAMS = ("SYSID_THISMAV", "MAV_SYSID")  # ArduPilot 4.7 renamed the first
_DAMAGE_WORDS = ("Skipped", "Failed to parse", "bad msg")
_BLOCK = 4096  # records read between two yields


class OnboardFact(NamedTuple):
    """One thing an onboard log says, at Unix time `t_unix_s`.

    kind: "sysid" (n), "mode" (custom_mode), "armed" (bool), "position" (lat_deg,
    lon_deg, rel_alt_m, heading_deg or None), "battery" (remaining %).
    """

    t_unix_s: float
    kind: str
    values: tuple[Any, ...]


class OnboardStats:
    """What reading one onboard log met: records read, damage skipped, bytes unread."""

    def __init__(self) -> None:
        self.records = 0
        self.bad_records = 0
        self.bad_bytes = 0
        self.bytes_read = 0


def read_dataflash(path: Path, stats: OnboardStats) -> Iterator[OnboardFact]:
    """The facts of a DataFlash log in file order; damage counted in `stats`.

    A log whose first word on arming is a disarming began armed: ArduPilot (at its
    default LOG_DISARMED 0) opens the file on arming, after the arming's own EV and ARM
    records have gone nowhere (the real SITL's logs do so). Armed, then, from its first
    record.
    """
    before: list[OnboardFact] | None = []
    for fact in _records(path, stats):
        if before is None:
            yield fact
        elif fact.kind != "armed":
            before.append(fact)
        else:
            if not fact.values[0] and before:
                yield OnboardFact(before[0].t_unix_s, "armed", (True,))
            yield from before
            yield fact
            before = None
    yield from before or ()


def _records(path: Path, stats: OnboardStats) -> Iterator[OnboardFact]:
    if path.stat().st_size == 0:  # DFReader cannot map it (and leaves the file open)
        stats.bad_records += 1
        raise DataflashError("empty file")
    noise = io.StringIO()  # DFReader says what it skipped on stderr: counted instead
    with _stderr_captured() as indexer_said:
        try:
            log = DFReader.DFReader_binary(str(path), zero_time_base=False)
        except (OSError, ValueError, struct.error, IndexError, KeyError) as exc:
            stats.bad_records += 1
            raise DataflashError(str(exc) or type(exc).__name__) from exc
    _count_skipped(indexer_said(), stats)
    try:
        stats.bytes_read = log.data_len
        home_alt_m: float | None = None
        have_pos = False
        for m in _messages(log, noise, stats):
            stats.records += 1
            kind = m.get_type()
            t = float(m._timestamp)
            if kind == "PARM":
                if m.Name in _SYSID_PARAMS:
                    yield OnboardFact(t, "sysid", (int(m.Value),))
            elif kind == "POS":
                have_pos = True
                rel = getattr(m, "RelHomeAlt", None)
                if rel is None:
                    home_alt_m = m.Alt if home_alt_m is None else home_alt_m
                    rel = m.Alt - home_alt_m
                yield OnboardFact(t, "position", (m.Lat, m.Lng, float(rel), None))
            elif kind == "GPS":
                if m.Status >= _GPS_3D_FIX and not have_pos:
                    home_alt_m = m.Alt if home_alt_m is None else home_alt_m
                    yield OnboardFact(t, "position", (m.Lat, m.Lng, m.Alt - home_alt_m, None))
            elif kind == "MODE":
                yield OnboardFact(t, "mode", (int(m.ModeNum),))
            elif kind == "EV":
                if m.Id in (_EV_ARMED, _EV_DISARMED):
                    yield OnboardFact(t, "armed", (m.Id == _EV_ARMED,))
            elif kind == "ARM":
                yield OnboardFact(t, "armed", (bool(m.ArmState),))
            elif kind == "BAT" and getattr(m, "RemPct", None) is not None:
                yield OnboardFact(t, "battery", (float(m.RemPct),))
    finally:
        log.close()
    said = noise.getvalue().splitlines()
    stats.bad_records += sum(any(w in line for w in _DAMAGE_WORDS) for line in said)
    _count_cut_end(log, stats)


def _messages(log: Any, noise: io.StringIO, stats: OnboardStats) -> Iterator[Any]:
    """The records of `_TYPES`, read a block at a time with DFReader's chatter captured: not
    around a yield, where the consumer's own output would be captured too."""
    while True:
        block: list[Any] = []
        with contextlib.redirect_stderr(noise), contextlib.redirect_stdout(noise):
            while len(block) < _BLOCK:
                try:
                    m = log.recv_match(type=_TYPES)
                except Exception:
                    stats.bad_records += 1
                    m = None
                if m is None:
                    break
                block.append(m)
        yield from block
        if len(block) < _BLOCK:
            return


@contextlib.contextmanager
def _stderr_captured() -> Iterator[Callable[[], str]]:
    """What is written to stderr meanwhile, at the file descriptor: pymavlink's indexer is C
    (dfindexer) and its Python fallback prints, and both report each bad byte there."""
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile() as sink:
        os.dup2(sink.fileno(), 2)
        text: list[str] = []
        try:
            with contextlib.redirect_stderr(io.StringIO()) as py_said:
                yield lambda: "".join(text)
        finally:
            sys.stderr.flush()
            os.dup2(saved, 2)
            os.close(saved)
            sink.seek(0)
            text.append(sink.read().decode(errors="replace"))
            text.append(py_said.getvalue())


def _count_cut_end(log: Any, stats: OnboardStats) -> None:
    """A last record cut short (a truncated file), or bytes after the last whole one: one bad
    record. The index knows where every record starts, whole or not (`offsets` by type)."""
    starts = [(o[-1], t) for t, o in enumerate(log.offsets) if o]
    if not starts:
        return
    last_start, mtype = max(starts)
    last_end = last_start + log.formats[mtype].len
    if last_end != log.data_len:
        stats.bad_records += 1
        stats.bad_bytes += log.data_len - (last_start if last_end > log.data_len else last_end)


def _count_skipped(said: str, stats: OnboardStats) -> None:
    """Each run of bad bytes the indexer skipped ('bad header ... at OFFSET') is one bad record."""
    last = -2
    for line in said.splitlines():
        if line.startswith("bad header") and " at " in line:
            offset = int(line.rsplit(" at ", 1)[1])
            stats.bad_bytes += 1
            if offset != last + 1:
                stats.bad_records += 1
            last = offset
        elif "unknown msg type" in line:
            stats.bad_records += 1


class DataflashError(Exception):
    """The file cannot be opened as a DataFlash log at all."""
