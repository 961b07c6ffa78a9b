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
                    yield self._heartbeat(fact.t_unix_s)
                    for held in pending:
                        yield from self._fact_frames(held._replace(t_unix_s=fact.t_unix_s))
                    pending.clear()
            elif self.sysid is None:
                if len(pending) < _PENDING_KEPT:
                    pending.append(fact)
            else:
                yield from self._fact_frames(fact)

    def _fact_frames(self, fact: OnboardFact) -> Iterator[TlogFrame]:
        t, kind, values = fact
        if kind == "position":
            lat, lon, rel_alt_m, heading = values
            yield self._frame(
                t, _POSITION, "GLOBAL_POSITION_INT",
                lat=round(lat * 1e7), lon=round(lon * 1e7),
                relative_alt=round(rel_alt_m * 1000.0),
                hdg=_UNKNOWN_HEADING if heading is None else int(heading * 100) % 36000,
            )  # fmt: skip
        elif kind == "mode":
            self._mode = int(values[0])
            yield self._heartbeat(t)
        elif kind == "armed":
            self._armed = bool(values[0])
            yield self._heartbeat(t)
        elif kind == "battery":
            pct = max(0, min(100, round(values[0])))
            yield self._frame(t, _BATTERY, "BATTERY_STATUS", battery_remaining=pct)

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
