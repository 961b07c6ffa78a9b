"""The watch's own records, over a real `Flight` and real links, no network: silence
less our own stalls, a whole swarm falling silent at once at a speedup, our own
setpoint gaps; and what the outcome makes of a vehicle silent at the end."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

from bee_gcs.flight.context import Member
from bee_gcs.flight.outputs import outcome
from bee_gcs.flight.watch import _record_stream, _swarm_silence_grace
from bee_gcs.model import GlobalSetpoint
from tests.flight.helpers import a_flight, small_mission


def heard_at(m: Member, t_s: float) -> None:
    link = m.link
    link._state = replace(link.state, last_heard_s=t_s)


def test_silence_is_counted_without_our_own_stalls(tmp_path: Path) -> None:
    f = a_flight(tmp_path, speedup=1.0)
    state = replace(f.members[0].link.state, last_heard_s=10.0)
    assert f.silence_s(state, 16.0) == 6.0
    f.stalls.extend([(9.0, 2.0), (12.0, 4.0)])  # the first was before it was last heard
    assert f.silence_s(state, 16.0) == 2.0
    assert not f.silent(state, 16.0)  # link_lost_s 3


def test_a_whole_swarm_silent_at_once_gets_a_grace_only_at_a_speedup(tmp_path: Path) -> None:
    link_lost_s = small_mission().safety.link_lost_s
    for speedup, grace_s in ((10.0, link_lost_s), (1.0, 0.0)):
        f = a_flight(tmp_path, speedup=speedup)
        for m in f.members:
            heard_at(m, 0.0)
        assert _swarm_silence_grace(f, link_lost_s + 0.5) == grace_s
    # One still heard: the others' silence is their own.
    f = a_flight(tmp_path, speedup=10.0)
    heard_at(f.members[0], 0.0)
    heard_at(f.members[1], link_lost_s)
    assert _swarm_silence_grace(f, link_lost_s + 0.5) == 0.0


def test_gaps_in_our_setpoint_stream_are_ours_only_while_we_mean_to_stream(
    tmp_path: Path,
) -> None:
    f = a_flight(tmp_path, speedup=1.0, vehicles=1)
    m = f.members[0]
    _record_stream(m, 1.0)  # no setpoint: nothing meant to stream
    _record_stream(m, 30.0)
    m.link.setpoint = GlobalSetpoint(0.0, 0.0, 30.0)
    m.link.setpoints_sent += 1
    _record_stream(m, 30.2)
    assert m.lapse_s(30.2, window_s=5.0) < 0.5  # no gap from before it streamed
    m.link.setpoints_sent += 1
    _record_stream(m, 32.0)  # 1.8 s without a send
    assert m.lapse_s(32.0, window_s=5.0) >= 1.7
    assert m.lapse_s(40.0, window_s=5.0) >= 8.0  # still none sent since: going on
    m.link.setpoints_sent += 1
    _record_stream(m, 40.1)  # that gap ended: 8.1 s long
    assert m.lapse_s(40.1, window_s=5.0) >= 8.0
    m.link.setpoint = None  # no longer meant to stream
    _record_stream(m, 50.0)
    assert m.lapse_s(50.0, window_s=5.0) == 0.0  # it ended 9.9 s ago, and none goes on


def test_a_vehicle_seen_down_stays_down_when_its_link_goes_after(tmp_path: Path) -> None:
    """The closing line's `N/N vehicles down`: the stub stopping before the outputs are
    written is no vehicle of unknown whereabouts; a silent one still in the air is."""
    f = a_flight(tmp_path, speedup=10.0)
    for m in f.members:
        heard_at(m, -60.0)  # silent for a minute
    f.members[0].role, f.members[1].role = "down", "lost"
    vehicles = outcome(f).vehicles
    assert [v.landed for v in vehicles] == ["on_ground", "unknown"], vehicles
