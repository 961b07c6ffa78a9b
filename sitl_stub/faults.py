"""Faults a test can inject: radio loss, latency, corruption, silence, crashes, GPS
glitches, fast battery drain; an RC pilot taking over, silence on the way home, a
MAVLink 1-only radio, a second vehicle claiming the same sysid, parameters that cannot
be set (every PARAM_SET answered with the value kept), plan items lost or a fence
stored wrong (mission_protocol.py), and the whole stub
stalling (a descheduled process). Seeded, so a run with the same seed fails the same way.

Faults are given on the command line (schedule) or at run time through the control
channel; both end up as `Fault` values applied to one vehicle's `FaultState`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

KINDS = (
    "loss",
    "latency",
    "corrupt",
    "silence",
    "crash",
    "gps_glitch",
    "battery_drain",
    "pilot",
    "silence_on_return",
    "mavlink1",
    "duplicate",
    "params_locked",
    "mission_drop",
    "mission_corrupt",
    "stall",  # the whole stub process, not one vehicle: fleet.py
)


@dataclass(frozen=True)
class Fault:
    """One fault for one vehicle (sysid 0: every vehicle), starting at sim time `at_s`."""

    kind: str
    sysid: int = 0
    at_s: float = 0.0
    duration_s: float = math.inf
    in_pct: float = 0.0  # loss: share of packets dropped towards the vehicle
    out_pct: float = 0.0  # loss: share of packets dropped from the vehicle
    latency_ms: float = 0.0
    jitter_ms: float = 0.0
    pct: float = 0.0  # corrupt: share of outgoing packets with a flipped byte
    offset_m: float = 0.0  # gps_glitch: how far the reported position jumps (north)
    factor: float = 1.0  # battery_drain: multiplier on the drain rate
    mode: str = ""  # pilot: the mode the pilot selects ("": LOITER or POSCTL)

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"unknown fault {self.kind!r}; known: {', '.join(KINDS)}")


@dataclass
class FaultState:
    """The faults currently acting on one vehicle."""

    rng: np.random.Generator
    loss_in_pct: float = 0.0
    loss_out_pct: float = 0.0
    latency_s: float = 0.0
    jitter_s: float = 0.0
    corrupt_pct: float = 0.0
    silent_until_s: float = -math.inf
    silent_from_s: float = math.inf
    crashed: bool = False
    gps_offset_north_m: float = 0.0
    gps_glitch_until_s: float = -math.inf
    battery_drain_factor: float = 1.0
    # pilot: the mode asked for and until when (the vehicle acts on it in its tick)
    pilot_request: tuple[str, float] | None = None
    pilot_until_s: float = math.inf
    silence_on_return_s: float | None = None  # armed: silent this long once it returns
    mavlink1: bool = False
    params_locked: bool = False  # every PARAM_SET answered with the value kept
    mission_drop: bool = False  # the first arrival of every plan item is lost
    mission_dropped: set[int] = field(default_factory=set)
    mission_corrupt: bool = False  # a fence is stored with one vertex moved
    dropped_in: int = 0
    dropped_out: int = 0
    corrupted: int = 0
    _last_release_s: float = field(default=-math.inf)

    def apply(self, fault: Fault, now_s: float) -> None:
        end_s = now_s + fault.duration_s
        if fault.kind == "loss":
            self.loss_in_pct, self.loss_out_pct = fault.in_pct, fault.out_pct
        elif fault.kind == "latency":
            self.latency_s, self.jitter_s = fault.latency_ms / 1000.0, fault.jitter_ms / 1000.0
        elif fault.kind == "corrupt":
            self.corrupt_pct = fault.pct
        elif fault.kind == "silence":
            self.silent_from_s, self.silent_until_s = now_s, end_s
        elif fault.kind == "crash":
            self.crashed = True
        elif fault.kind == "gps_glitch":
            self.gps_offset_north_m, self.gps_glitch_until_s = fault.offset_m, end_s
        elif fault.kind == "battery_drain":
            self.battery_drain_factor = fault.factor
        elif fault.kind == "pilot":
            self.pilot_request = (fault.mode, end_s)
        elif fault.kind == "silence_on_return":
            self.silence_on_return_s = fault.duration_s
        elif fault.kind == "mavlink1":
            self.mavlink1 = True
        elif fault.kind == "params_locked":
            self.params_locked = True
        elif fault.kind == "mission_drop":
            self.mission_drop = True
        elif fault.kind == "mission_corrupt":
            self.mission_corrupt = True

    def silence_now(self, now_s: float) -> None:
        """Start an armed `silence_on_return` (the vehicle calls this as it turns home)."""
        if self.silence_on_return_s is not None:
            self.silent_from_s, self.silent_until_s = now_s, now_s + self.silence_on_return_s
            self.silence_on_return_s = None

    def silent(self, now_s: float) -> bool:
        return self.crashed or self.silent_from_s <= now_s < self.silent_until_s

    def gps_offset_m(self, now_s: float) -> float:
        return self.gps_offset_north_m if now_s < self.gps_glitch_until_s else 0.0

    def drop_in(self) -> bool:
        if self.loss_in_pct > 0.0 and self.rng.random() * 100.0 < self.loss_in_pct:
            self.dropped_in += 1
            return True
        return False

    def drop_out(self) -> bool:
        if self.loss_out_pct > 0.0 and self.rng.random() * 100.0 < self.loss_out_pct:
            self.dropped_out += 1
            return True
        return False

    def release_s(self, now_s: float) -> float:
        """When a packet sent now arrives; packets are never reordered."""
        if self.latency_s <= 0.0 and self.jitter_s <= 0.0:
            return now_s
        delay = self.latency_s + self.jitter_s * float(self.rng.random())
        self._last_release_s = max(self._last_release_s, now_s + delay)
        return self._last_release_s

    def corrupt(self, frame: bytes) -> bytes:
        if self.corrupt_pct <= 0.0 or self.rng.random() * 100.0 >= self.corrupt_pct:
            return frame
        self.corrupted += 1
        data = bytearray(frame)
        i = int(self.rng.integers(1, len(data)))
        data[i] ^= 1 << int(self.rng.integers(0, 8))
        return bytes(data)


def parse_scheduled(kind: str, text: str) -> Fault:
    """A fault from a command-line flag: `SYSID:T[:D[:X]]` (see docs/STUB.md).

    Raises ValueError naming what is wrong (the CLI adds the flag).
    """
    fields = text.split(":")
    if kind == "pilot" and len(fields) == 4:
        mode = fields.pop()
        return replace(parse_scheduled("pilot", ":".join(fields)), mode=mode.upper())
    counts = _FIELD_COUNTS[kind]
    if len(fields) not in counts:
        raise ValueError(f"wants {_FORMS[kind]}, got {text!r}")
    try:
        parts = [float(p) for p in fields]
    except ValueError:
        raise ValueError(f"wants numbers in {_FORMS[kind]}, got {text!r}") from None
    if not parts[0].is_integer() or not 0 <= parts[0] <= 255:
        raise ValueError(f"SYSID must be 0..255, got {fields[0]!r}")
    if any(math.isnan(p) or p < 0 for p in parts[1:]):
        raise ValueError(f"times and values must be >= 0, got {text!r}")
    sysid = int(parts[0])
    at_s = parts[1] if len(parts) > 1 else 0.0
    if kind == "pilot":
        return Fault("pilot", sysid=sysid, at_s=at_s, duration_s=_opt(parts, 2))
    if kind == "silence_on_return":
        return Fault("silence_on_return", sysid=sysid, duration_s=_opt(parts, 1))
    if kind in ("mavlink1", "duplicate", "params_locked", "mission_drop", "mission_corrupt"):
        return Fault(kind, sysid=sysid, at_s=at_s)
    if kind in ("silence", "stall"):
        return Fault(kind, sysid=sysid, at_s=at_s, duration_s=parts[2])
    if kind == "crash":
        return Fault("crash", sysid=sysid, at_s=at_s)
    if kind == "gps_glitch":
        return Fault("gps_glitch", sysid=sysid, at_s=at_s, duration_s=parts[2], offset_m=parts[3])
    if kind == "battery_drain":
        return Fault("battery_drain", sysid=sysid, at_s=at_s, factor=parts[2])
    raise ValueError(kind)


def _opt(parts: list[float], i: int) -> float:
    return parts[i] if len(parts) > i else math.inf


_FORMS = {
    "silence": "SYSID:T:D",
    "crash": "SYSID:T",
    "gps_glitch": "SYSID:T:D:OFFSET_M",
    "battery_drain": "SYSID:T:FACTOR",
    "pilot": "SYSID:T[:D[:MODE]]",
    "silence_on_return": "SYSID[:D]",
    "mavlink1": "SYSID[:T]",
    "duplicate": "SYSID[:T]",
    "params_locked": "SYSID[:T]",
    "mission_drop": "SYSID[:T]",
    "mission_corrupt": "SYSID[:T]",
    "stall": "0:T:D",
}
_FIELD_COUNTS = {
    "silence": (3,),
    "crash": (2,),
    "gps_glitch": (4,),
    "battery_drain": (3,),
    "pilot": (2, 3),
    "silence_on_return": (1, 2),
    "mavlink1": (1, 2),
    "duplicate": (1, 2),
    "params_locked": (1, 2),
    "mission_drop": (1, 2),
    "mission_corrupt": (1, 2),
    "stall": (3,),
}
