"""The flight's clock tick: every tick, for every vehicle, who flies it now.

From the end of the connect phase to the end of the flight, `watch` judges
each vehicle (failsafes.judge) on a clock tick, so a silent vehicle is
declared lost within a tick of `safety.link_lost_s` in any phase, frames or
none. It reads the two records the judgement needs from our own side:

- how long the GCS itself stalled (its tick came late): silence is measured
  less those stalls, so a slow machine at a high --speedup is warned about
  instead of losing the whole swarm to one scheduling hiccup;
- gaps in our own setpoint stream to each vehicle (the link records each send):
  the only evidence that lets PX4 dropping into its offboard-loss fallback be
  our fault (and so mended automatically).

From the vehicles' side it follows how far behind their own clock their telemetry
arrives (lag.py) and warns when that grows past a second: at a --speedup the
vehicles' host cannot hold, or a link that holds telemetry back. That changes no
judgement: a vehicle whose frames keep coming is not silent.

`until` is the wait every phase uses: a condition on one vehicle's state,
re-checked on each of its frames and on every tick, that gives up as soon as
the vehicle is out of our command.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import time
from collections.abc import Callable

from bee_gcs.flight import actions, lag, separation
from bee_gcs.flight.context import Flight, Member
from bee_gcs.flight.failsafes import LAPSE_WINDOW_S, commanded, judge
from bee_gcs.model import VehicleState

log = logging.getLogger(__name__)

# A tick later than this (mission seconds) is the GCS stalling, not jitter.
_STALL_S = 0.25
# Stalls, and telemetry lag, are warned about at most this often (mission seconds).
_STALL_WARN_EVERY_S = 60.0
_NAMED = 10  # vehicles named in a warning; the rest are counted
# Setpoint-stream gaps ending within this many mission seconds of the last are one pause.
_PAUSE_QUIET_S = 5.0
# A lag is warned about once it has lasted this long (mission seconds), so that vehicles
# falling behind together (one host) are named in one warning.
_LAG_SETTLE_S = 1.0


def tick_s(f: Flight) -> float:
    """The clock tick, mission seconds: the telemetry period."""
    return 1.0 / f.mission.rates.telemetry_hz


async def watch(f: Flight) -> None:
    """Judge every vehicle every tick until cancelled (a background task of the flight)."""
    period_s = tick_s(f)
    try:
        await _watch(f, period_s)
    finally:
        tell_pause(f)  # a pause the flight ended in is told too


async def _watch(f: Flight, period_s: float) -> None:
    async with asyncio.TaskGroup() as tg:
        due_wall_s = time.monotonic()
        warned_s, unwarned = -_STALL_WARN_EVERY_S, 0
        lag_warned_s = -_STALL_WARN_EVERY_S
        behind_since_s: float | None = None  # when a vehicle not yet warned about fell behind
        while True:
            due_wall_s += f.clock.wall_s(period_s)
            await asyncio.sleep(max(0.0, due_wall_s - time.monotonic()))
            now_s = f.clock.now_s()
            late_s = (time.monotonic() - due_wall_s) * f.clock.speedup
            if late_s > _STALL_S:
                f.stalls.append((now_s, late_s))
                due_wall_s = time.monotonic()  # no burst of catch-up ticks
                unwarned += 1
            if unwarned and now_s - warned_s >= _STALL_WARN_EVERY_S:
                worst_s = max(late for at_s, late in f.stalls if at_s > warned_s)
                warned_s, unwarned = now_s, 0
                log.warning(
                    "the GCS fell behind its clock at --speedup %g (%d times, %d in all; "
                    "worst %.1f s of mission time): silence is counted without it, but the "
                    "vehicles' own timeouts are not; lower --speedup if this repeats",
                    f.clock.speedup,
                    sum(1 for at_s, _ in f.stalls if at_s > now_s - _STALL_WARN_EVERY_S),
                    len(f.stalls),
                    worst_s,
                )
            behind = _step_lags(f)
            if not behind:
                behind_since_s = None
            elif behind_since_s is None:
                behind_since_s = now_s
            if (
                behind_since_s is not None
                and now_s - behind_since_s >= _LAG_SETTLE_S
                and now_s - lag_warned_s >= _STALL_WARN_EVERY_S
            ):
                lag_warned_s, behind_since_s = now_s, None
                _warn_lag(f, behind)
            grace_s = _swarm_silence_grace(f, now_s)
            gaps = [(m, judge_one(f, m, now_s, tg, grace_s=grace_s)) for m in f.members]
            _tell_stream_gaps(f, [(m, gap_s) for m, gap_s in gaps if gap_s is not None], now_s)
            separation.check(f, now_s)


def judge_one(
    f: Flight, m: Member, now_s: float, tg: asyncio.TaskGroup, *, grace_s: float = 0.0
) -> float | None:
    """One vehicle, one tick: judge, act; the longest gap in our setpoint stream to it
    that ended since the last tick, if one did."""
    gap_s = _new_gap(m)
    state = m.link.state
    verdict = judge(
        m.role,
        state,
        f.mission.safety,
        orders=m.orders(now_s),
        silent_s=f.silence_s(state, now_s) - grace_s,
        # As the stream stood when its mode was first heard: a pilot's switch a while
        # after one of our gaps is not the gap's doing, however late the tick judging it.
        lapse_s=m.link.setpoint_lapse_s(
            now_s if state.mode_since_s is None else state.mode_since_s,
            window_s=LAPSE_WINDOW_S,
        ),
        role_mode=m.role_mode,
        offboard_loss=m.offboard_loss,
    )
    if verdict is not None:
        actions.apply(f, m, verdict, now_s, tg)
    return gap_s


def _tell_stream_gaps(f: Flight, gaps: list[tuple[Member, float]], now_s: float) -> None:
    """One line per pause of the swarm's setpoint stream, not one per vehicle per gap.

    A GCS that falls behind its clock (a slow machine at a --speedup) stops every
    vehicle's stream at once, again and again: gaps ending within `_PAUSE_QUIET_S` of
    the last one are the same pause. The line is told once the pause is over, since
    the vehicles' gaps end on different ticks; each gap is logged at DEBUG.
    """
    if not gaps:
        if f.pause_gaps and now_s - f.setpoint_gap_last_s > _PAUSE_QUIET_S:
            tell_pause(f)
        return
    for m, gap_s in gaps:
        log.debug("vehicle %d: no setpoint sent for %.1f s", m.sysid, gap_s)
        f.pause_gaps[m.sysid] = max(gap_s, f.pause_gaps.get(m.sysid, 0.0))
    f.setpoint_gaps += len(gaps)
    f.setpoint_gap_max_s = max(f.setpoint_gap_max_s, *(gap_s for _, gap_s in gaps))
    if now_s - f.setpoint_gap_last_s > _PAUSE_QUIET_S:
        f.setpoint_pauses += 1
    f.setpoint_gap_last_s = now_s


def tell_pause(f: Flight) -> None:
    """The line of the pause under way, naming every vehicle whose stream it stopped."""
    if not f.pause_gaps:
        return
    sysids = sorted(f.pause_gaps)
    named = ", ".join(str(s) for s in sysids[:_NAMED])
    if len(sysids) > _NAMED:
        named += f" and {len(sysids) - _NAMED} more"
    log.info(
        "setpoint stream paused (pause %d): no setpoint sent for up to %.1f s to %d of %d "
        "vehicles (%s); gaps within %g s of each other are one pause (each at -v)",
        f.setpoint_pauses,
        max(f.pause_gaps.values()),
        len(sysids),
        len(f.members),
        named,
        _PAUSE_QUIET_S,
    )
    f.pause_gaps.clear()


def _swarm_silence_grace(f: Flight, now_s: float) -> float:
    """Extra seconds of silence allowed when the whole swarm fell silent at once, sped up.

    At --speedup K one stall of the process that hosts the vehicles (the stub) or of our
    receive path silences every vehicle at the same moment; on a loaded machine that is
    far likelier than every link failing together. Then the swarm is given one more
    `link_lost_s` (and a warning) before it is declared lost. In real time (K = 1) there
    is no grace: a radio that dies takes every vehicle with it, and that is a link loss.
    """
    ours = [m for m in f.members if commanded(m.role)]
    link_lost_s = f.mission.safety.link_lost_s
    together_s = link_lost_s - 2.0 * tick_s(f)
    quiet = len(ours) >= 2 and all(f.silence_s(m.link.state, now_s) > together_s for m in ours)
    if f.clock.speedup <= 1.0 or not quiet:
        f.swarm_silent = False
        return 0.0
    if not f.swarm_silent:
        f.swarm_silent = True
        log.warning(
            "every vehicle fell silent at once: at --speedup %g the vehicles' host or this "
            "GCS is falling behind the clock; %g s more before they count as lost",
            f.clock.speedup,
            link_lost_s,
        )
    return link_lost_s


def _step_lags(f: Flight) -> list[Member]:
    """Step each vehicle's telemetry lag on its latest position; those newly behind."""
    behind = []
    for m in f.members:
        s = m.link.state
        if s.position_t_s is not None and s.vehicle_clock_s is not None:
            m.telemetry_lag = lag.step(
                m.telemetry_lag,
                arrived_s=s.position_t_s,
                vehicle_clock_s=s.vehicle_clock_s,
                stalled_since=f.stalled_since,
            )
        lag_s = m.telemetry_lag.lag_s
        if lag_s < lag.WARN_S:
            m.lag_warned_s = 0.0  # caught up: falling behind again is news again
        elif lag_s > m.lag_warned_s + lag.WARN_S:
            behind.append(m)
    return behind


def _warn_lag(f: Flight, behind: list[Member]) -> None:
    """One warning for every vehicle newly behind its own clock, worded for the speedup."""
    for m in behind:
        m.lag_warned_s = m.telemetry_lag.lag_s
    f.lag_warnings += 1
    named = ", ".join(str(m.sysid) for m in behind[:_NAMED])
    if len(behind) > _NAMED:
        named += f" and {len(behind) - _NAMED} more"
    if f.clock.speedup > 1.0:
        why = (
            f"at --speedup {f.clock.speedup:g} the vehicles' host cannot keep up (or the "
            "link delays it); lower --speedup"
        )
    else:
        why = (
            "the link is delaying it (a radio buffering?), so the plan uses positions that "
            "old; or the simulated vehicles' host runs slower than real time"
        )
    log.warning(
        "%d of %d vehicles (%s): telemetry up to %.1f s (mission) behind their own clock: %s",
        len(behind),
        len(f.members),
        named,
        max(m.telemetry_lag.lag_s for m in behind),
        why,
    )


def _new_gap(m: Member) -> float | None:
    """The longest gap in our setpoint stream to `m` its link recorded since the last tick."""
    link = m.link
    new = link.setpoint_gap_count - m.gaps_told
    m.gaps_told = link.setpoint_gap_count
    recent = list(link.setpoint_gaps)[-new:] if new else []
    return max((gap_s for _, gap_s in recent), default=None)


async def until(f: Flight, m: Member, predicate: Callable[[VehicleState], bool]) -> bool:
    """Until `predicate` holds for `m` (True) or `m` is out of our command (False).

    Re-checked on each of its frames and on every tick: a silent vehicle is given
    up within a tick of being declared lost, not when its next frame comes.
    """
    period_s = tick_s(f)
    while commanded(m.role):
        if predicate(m.link.state):
            return True
        with contextlib.suppress(TimeoutError):
            await m.link.wait_for(predicate, timeout_s=period_s)
    return False
