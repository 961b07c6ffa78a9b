"""An autopilot's onboard log (.bin, .ulg) as the frames a .tlog would have held.

Each fact the log states (codec.dataflash, link.ulog) becomes the MAVLink frame
the vehicle would have sent for it, from the sysid the log names (SYSID_THISMAV,
MAV_SYS_ID): a HEARTBEAT for every mode or arming change (and the first one, so
replay admits the vehicle), a GLOBAL_POSITION_INT for every position, a
BATTERY_STATUS for every battery sample, at the log's GPS time (Unix). So replay
reads them through the same code as a tlog's, merged with any other file on that
clock (docs/REPLAY.md). Facts before the log names its vehicle wait for it.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from bee_gcs.errors import present
from bee_gcs.link import codec
from bee_gcs.link.codec.dataflash import (
    DataflashError,
    OnboardFact,
    OnboardStats,
    read_dataflash,
)
from bee_gcs.link.tlog import TlogFrame
from bee_gcs.link.ulog import UlogError, read_ulog

ONBOARD_SUFFIXES = (".bin", ".ulg")
_MAV_TYPE_QUADROTOR = 2
_MAV_STATE_ACTIVE = 4
_UNKNOWN_HEADING = 65535
_PACKED = frozenset({"position", "battery"})  # facts whose frames are packed in blocks
_BATCH = 4096
_PENDING_KEPT = 100_000  # facts waiting for the vehicle's sysid; a log without one stays bounded
_HEARTBEAT = codec.message_id("HEARTBEAT")
_POSITION = codec.message_id("GLOBAL_POSITION_INT")
_BATTERY = codec.message_id("BATTERY_STATUS")


class OnboardLogError(Exception):
    """Not an onboard log at all (nothing could be read)."""


class OnboardReader:
    """The frames of one onboard log; the counters mirror `TlogReader`'s."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.px4 = path.suffix.lower() == ".ulg"
        self._stats = OnboardStats()
        self.unknown_messages = 0
        self.timestamps_backwards = 0
        self.sysid: int | None = None
        self._mode = 0
        self._armed = False

    @property
    def records(self) -> int:
        return self._stats.records

    @property
    def bad_records(self) -> int:
        return self._stats.bad_records

    @property
    def bad_bytes(self) -> int:
        return self._stats.bad_bytes

    @property
    def bytes_read(self) -> int:
        return self._stats.bytes_read

    def __iter__(self) -> Iterator[TlogFrame]:
        read = read_ulog if self.px4 else read_dataflash
        try:
            facts = read(self.path, self._stats)
            yield from self._frames(facts)
        except (DataflashError, UlogError) as exc:
            raise OnboardLogError(str(exc)) from exc

    def _frames(self, facts: Iterator[OnboardFact]) -> Iterator[TlogFrame]:
        pending: list[OnboardFact] = []
        # In order: the frames of positions and batteries to pack, a block at a time, and
        # each mode or arming change's HEARTBEAT, made as it comes (it shows the state then).
        batch: list[OnboardFact | TlogFrame] = []
        latest = float("-inf")
        for said in facts:
            fact = said
            if said.t_unix_s < latest:
                self.timestamps_backwards += 1  # kept at the latest time, as a tlog's
                fact = said._replace(t_unix_s=latest)
            latest = fact.t_unix_s
            if fact.kind == "sysid":
                if self.sysid is None:
                    self.sysid = int(fact.values[0])
                    batch.append(self._heartbeat(fact.t_unix_s))
                    for held in pending:
                        self._take(held._replace(t_unix_s=fact.t_unix_s), batch)
                    pending.clear()
            elif self.sysid is None:
                if len(pending) < _PENDING_KEPT:
                    pending.append(fact)
            else:
                self._take(fact, batch)
            if len(batch) >= _BATCH:
                yield from self._packed(batch)
        yield from self._packed(batch)

    def _take(self, fact: OnboardFact, batch: list[OnboardFact | TlogFrame]) -> None:
        if fact.kind in _PACKED:
            batch.append(fact)
        elif fact.kind == "mode":
            self._mode = int(fact.values[0])
            batch.append(self._heartbeat(fact.t_unix_s))
        elif fact.kind == "armed":
            self._armed = bool(fact.values[0])
            batch.append(self._heartbeat(fact.t_unix_s))

    def _packed(self, batch: list[OnboardFact | TlogFrame]) -> Iterator[TlogFrame]:
        if not batch:
            return
        sysid = present(self.sysid, "the log's sysid")
        compid = codec.MAV_COMP_ID_AUTOPILOT1
        facts = [f for f in batch if isinstance(f, OnboardFact)]
        positions = [f.values for f in facts if f.kind == "position"]
        batteries = [f.values[0] for f in facts if f.kind == "battery"]
        raws = iter(
            codec.frames_bytes(sysid, compid, "GLOBAL_POSITION_INT", _position_columns(positions))
            if positions
            else ()
        )
        battery_raws = iter(
            codec.frames_bytes(sysid, compid, "BATTERY_STATUS", _battery_columns(batteries))
            if batteries
            else ()
        )
        for item in batch:
            if isinstance(item, TlogFrame):
                yield item
            elif item.kind == "position":
                raw = next(raws)
                yield TlogFrame(item.t_unix_s, sysid, compid, _POSITION, raw[10:-2], raw)
            else:
                raw = next(battery_raws)
                yield TlogFrame(item.t_unix_s, sysid, compid, _BATTERY, raw[10:-2], raw)
        batch.clear()

    def _heartbeat(self, t_unix_s: float) -> TlogFrame:
        base = codec.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if self._armed:
            base |= codec.MAV_MODE_FLAG_SAFETY_ARMED
        autopilot = codec.MAV_AUTOPILOT_PX4 if self.px4 else codec.MAV_AUTOPILOT_ARDUPILOTMEGA
        return self._frame(
            t_unix_s, _HEARTBEAT, "HEARTBEAT",
            custom_mode=self._mode, type=_MAV_TYPE_QUADROTOR, autopilot=autopilot,
            base_mode=base, system_status=_MAV_STATE_ACTIVE, mavlink_version=3,
        )  # fmt: skip

    def _frame(self, t_unix_s: float, msgid: int, name: str, **fields: object) -> TlogFrame:
        sysid = present(self.sysid, "the log's sysid")
        raw = codec.frame_bytes(sysid, codec.MAV_COMP_ID_AUTOPILOT1, name, **fields)
        return TlogFrame(t_unix_s, sysid, codec.MAV_COMP_ID_AUTOPILOT1, msgid, raw[10:-2], raw)


def _position_columns(values: list[tuple[Any, ...]]) -> dict[str, list[int]]:
    """GLOBAL_POSITION_INT's fields of (lat_deg, lon_deg, rel_alt_m, heading_deg or None)
    facts, each rounded by round() on the value's own type (a float32 altitude too)."""
    lat, lon, rel, heading = zip(*values, strict=True)
    return {
        "lat": [round(x * 1e7) for x in lat],
        "lon": [round(x * 1e7) for x in lon],
        "relative_alt": [round(x * 1000.0) for x in rel],
        "hdg": [_UNKNOWN_HEADING if h is None else int(h * 100) % 36000 for h in heading],
    }


def _battery_columns(pct: list[float]) -> dict[str, np.ndarray]:
    return {"battery_remaining": np.clip(np.rint(np.asarray(pct, np.float64)), 0, 100)}
