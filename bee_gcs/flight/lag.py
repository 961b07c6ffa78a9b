"""How far behind its own clock a vehicle's telemetry arrives. PURE: no clock, no network.

Each position a vehicle sends carries its own clock (`VehicleState.vehicle_clock_s`, from
time_boot_ms), and the link notes our mission time when it arrived. The offset, arrival
less vehicle clock, holds still while both clocks run at the same rate (ours is sped up
with --speedup as the stub's is; a real autopilot's crystal drifts by tens of ppm, under
0.2 s over an hour's flight), but for the link's delay. Its lowest value since the vehicle
booted is the quickest sample, the baseline; lag = offset - baseline is how much later
than that one a sample came. A lag that stays is the vehicles' host falling behind its
own clock (a simulator that cannot hold --speedup, and does not catch up) or a link that
holds telemetry back (a buffering radio: the planner then flies on stale positions).
A vehicle clock that goes backwards is a reboot or its 32-bit wrap (49.7 days): the
baseline starts again. A clock that does not move (the same sample, or a sender that
never advances it) is no new sample.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace

# A lag beyond this (mission seconds) is warned about: well above a link's jitter (tens
# of ms on a radio, a few ms on loopback) and a clock's drift over any flight.
WARN_S = 1.0
# The lag is the lowest of this many samples: behind on each, not one late packet.
_SAMPLES = 3


@dataclass(frozen=True)
class LagState:
    """One vehicle's telemetry lag so far."""

    clock_s: float | None = None  # the vehicle clock of the last sample (None: none yet)
    baseline_s: float = math.inf  # the lowest offset since it booted
    recent: tuple[float, ...] = ()  # the lags of the last few samples
    max_s: float = 0.0  # the largest `lag_s` seen

    @property
    def lag_s(self) -> float:
        """Mission seconds behind now: the lowest lag of the last few samples."""
        return min(self.recent) if len(self.recent) == _SAMPLES else 0.0


def initial() -> LagState:
    """Before the first sample."""
    return LagState()


def step(
    state: LagState,
    *,
    arrived_s: float,
    vehicle_clock_s: float,
    stalled_since: Callable[[float], float] = lambda _t_s: 0.0,
) -> LagState:
    """One more sample: `vehicle_clock_s` read from a message that arrived at `arrived_s`
    (mission time). `stalled_since(t_s)`: mission seconds our own GCS stalled since t_s;
    that much of a sample's delay is ours, not the vehicle's or the link's."""
    if state.clock_s is not None and vehicle_clock_s == state.clock_s:
        return state
    offset_s = arrived_s - vehicle_clock_s
    rebooted = state.clock_s is not None and vehicle_clock_s < state.clock_s
    baseline_s = offset_s if rebooted else min(state.baseline_s, offset_s)
    late_s = offset_s - baseline_s
    lag_s = max(0.0, late_s - stalled_since(arrived_s - late_s)) if late_s > 0.0 else 0.0
    recent = (*(() if rebooted else state.recent), lag_s)[-_SAMPLES:]
    new = LagState(clock_s=vehicle_clock_s, baseline_s=baseline_s, recent=recent)
    return replace(new, max_s=max(state.max_s, new.lag_s))
